"""The arm: parameters, kinematics, the two dynamics models, disturbances, references."""

from arm3dof._jit import install_compile_notice
from arm3dof.model.disturbance import (
    DISTURBANCE_NAMES,
    BandLimitedWhiteNoise,
    Disturbance,
    PayloadPulse,
    make_disturbance,
)
from arm3dof.model.dynamics import MODEL_NAMES, ArmModel, RigidBodyModel, ThesisModel, make_model
from arm3dof.model.kinematics import UnreachableError, fk, ik, jacobian, position
from arm3dof.model.params import PARAM_FIELDS, ArmParams
from arm3dof.model.reference import (
    REFERENCE_NAMES,
    THESIS_TARGET,
    CallableReference,
    RampReference,
    Reference,
    SineReference,
    StepReference,
    make_reference,
)

__all__ = [
    "DISTURBANCE_NAMES",
    "MODEL_NAMES",
    "PARAM_FIELDS",
    "REFERENCE_NAMES",
    "THESIS_TARGET",
    "ArmModel",
    "ArmParams",
    "BandLimitedWhiteNoise",
    "CallableReference",
    "Disturbance",
    "PayloadPulse",
    "RampReference",
    "Reference",
    "RigidBodyModel",
    "SineReference",
    "StepReference",
    "ThesisModel",
    "UnreachableError",
    "fk",
    "ik",
    "jacobian",
    "make_disturbance",
    "make_model",
    "make_reference",
    "position",
]

install_compile_notice()  # numba is loaded now (dynamics imports the kernels): see arm3dof._jit
