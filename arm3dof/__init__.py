"""arm3dof: simulation, tuning and learning control of a 3-DOF articulated robot arm.

Reproduces and extends *Model Predictive Control of 3-DOF Articulated Robotic
Manipulator* (2022). Importing the package registers the Gymnasium environment
``Arm3DOF-v0``.
"""

# First, before numba is imported: a read-only install caches its kernels under ~/.cache/arm3dof.
from arm3dof import _jit  # noqa: F401  (runs arm3dof._jit.configure_cache())
from arm3dof.control import MPCController, OpenLoop, PIDController, mpc_parameters
from arm3dof.model import (
    ArmParams,
    BandLimitedWhiteNoise,
    Disturbance,
    PayloadPulse,
    RigidBodyModel,
    ThesisModel,
    fk,
    ik,
    jacobian,
    make_disturbance,
    make_model,
)
from arm3dof.simulation import BatchResult, SimulationResult, simulate, simulate_batch

__version__ = "0.1.0"

__all__ = [
    "ArmParams",
    "BandLimitedWhiteNoise",
    "BatchResult",
    "Disturbance",
    "MPCController",
    "OpenLoop",
    "PIDController",
    "PayloadPulse",
    "RigidBodyModel",
    "SimulationResult",
    "ThesisModel",
    "__version__",
    "fk",
    "ik",
    "jacobian",
    "make_disturbance",
    "make_model",
    "mpc_parameters",
    "simulate",
    "simulate_batch",
]

try:  # registration is cheap: string entry points only
    from arm3dof.envs import register_envs as _register_envs

    _register_envs()
except ImportError:  # pragma: no cover - gymnasium missing
    pass
