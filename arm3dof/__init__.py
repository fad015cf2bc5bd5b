"""arm3dof: simulation, tuning and learning control of a 3-DOF articulated robot arm.

Reproduces and extends *Model Predictive Control of 3-DOF Articulated Robotic
Manipulator* (2022). Importing the package registers the Gymnasium environment
``Arm3DOF-v0``.

The names below are imported on first use (``from arm3dof import simulate`` or
``arm3dof.simulate``), as :mod:`arm3dof.envs` does with its classes: ``import arm3dof``
loads neither numba nor the kernels, so that a command can start its helper process (the
``tune-pid`` report worker, :mod:`arm3dof._figure_process`) before it loads them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

# isort: off
# First: a Ctrl-C while an arm3dof program imports is one line, not a traceback (arm3dof._startup).
from arm3dof import _startup  # noqa: F401

# Before numba is imported: a read-only install caches its kernels under ~/.cache/arm3dof.
from arm3dof import _jit  # noqa: F401  (runs arm3dof._jit.configure_cache())
# isort: on

__version__ = "0.1.0"

#: public name -> the module that defines it
_LAZY = {
    "MPCController": "arm3dof.control",
    "OpenLoop": "arm3dof.control",
    "PIDController": "arm3dof.control",
    "mpc_parameters": "arm3dof.control",
    "ArmParams": "arm3dof.model",
    "BandLimitedWhiteNoise": "arm3dof.model",
    "Disturbance": "arm3dof.model",
    "PayloadPulse": "arm3dof.model",
    "RigidBodyModel": "arm3dof.model",
    "ThesisModel": "arm3dof.model",
    "fk": "arm3dof.model",
    "ik": "arm3dof.model",
    "jacobian": "arm3dof.model",
    "make_disturbance": "arm3dof.model",
    "make_model": "arm3dof.model",
    "BatchResult": "arm3dof.simulation",
    "SimulationResult": "arm3dof.simulation",
    "simulate": "arm3dof.simulation",
    "simulate_batch": "arm3dof.simulation",
}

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

if TYPE_CHECKING:  # what the names are, for type checkers and IDEs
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


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once loaded, an ordinary attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_LAZY})


try:  # registration is cheap: string entry points only
    from arm3dof.envs import register_envs as _register_envs

    _register_envs()
except ImportError:  # pragma: no cover - gymnasium missing
    pass
