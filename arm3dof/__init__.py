"""arm3dof: simulation, tuning and learning control of a 3-DOF articulated robot arm.

Reproduces and extends *Model Predictive Control of 3-DOF Articulated Robotic
Manipulator* (2022). Importing the package registers the Gymnasium environment
``Arm3DOF-v0``.

The names of ``__all__`` are imported on first use (``from arm3dof import simulate`` or
``arm3dof.simulate``), as :mod:`arm3dof.envs` does with its classes: ``import arm3dof``
(which registers the environment) and the ``arm3dof`` command's help and argument errors
load neither numba nor the kernels.
"""

from __future__ import annotations

import importlib
from typing import Any

# isort: off
# First: a Ctrl-C while an arm3dof program imports is one line, not a traceback (arm3dof._startup).
from arm3dof import _startup  # noqa: F401

# Before numba is imported: a read-only install caches its kernels under ~/.cache/arm3dof.
from arm3dof import _jit  # noqa: F401  (runs arm3dof._jit.configure_cache())
# isort: on

__version__ = "0.1.0"

#: the module that defines them -> public names, each loaded on first use
_LAZY_MODULES = {
    "arm3dof.control": ("MPCController", "OpenLoop", "PIDController", "mpc_parameters"),
    "arm3dof.model": (
        "ArmParams",
        "BandLimitedWhiteNoise",
        "Disturbance",
        "PayloadPulse",
        "RigidBodyModel",
        "ThesisModel",
        "fk",
        "ik",
        "jacobian",
        "make_disturbance",
        "make_model",
    ),
    "arm3dof.simulation": ("BatchResult", "SimulationResult", "simulate", "simulate_batch"),
}
#: public name -> the module that defines it
_LAZY = {name: module for module, names in _LAZY_MODULES.items() for name in names}

__all__ = ["__version__", *sorted(_LAZY)]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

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
