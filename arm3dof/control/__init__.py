"""Controllers: feedback linearization with the thesis's MPC law or with PID, and the registry.

:mod:`arm3dof.control.laws` holds the laws and their compiled forms
(:class:`~arm3dof.model.loop.CompiledLaw`), :mod:`arm3dof.control.base` the interface that
they share with sampled controllers (RL policies), :mod:`arm3dof.control.registry` every
controller by name (:func:`make_controller`, :func:`register_controller`);
:mod:`arm3dof.control.cmpc` a constrained receding-horizon MPC (its QP compiled, or OSQP), a sampled controller.
"""

from arm3dof.control.base import (
    Controller,
    KernelController,
    SampledController,
    SampledLaw,
    check_controller,
    describe_controller,
    load_pid_design,
    load_pid_gains,
    pid_from_design,
)
from arm3dof.control.laws import (
    THESIS_PID_GAINS,
    XI_MIN,
    MPCController,
    MPCParameters,
    OpenLoop,
    PIDController,
    mpc_parameters,
    mpc_parameters_from_horizon,
)
from arm3dof.control.linear import linear_loop
from arm3dof.control.registry import (
    ControllerSpec,
    controller_names,
    controller_spec,
    make_controller,
    register_controller,
)
from arm3dof.model.loop import CompiledLaw

__all__ = [
    "THESIS_PID_GAINS",
    "XI_MIN",
    "CompiledLaw",
    "ConstrainedMPC",
    "Controller",
    "ControllerSpec",
    "KernelController",
    "MPCController",
    "MPCParameters",
    "OpenLoop",
    "PIDController",
    "SampledController",
    "SampledLaw",
    "check_controller",
    "controller_names",
    "controller_spec",
    "describe_controller",
    "linear_loop",
    "load_pid_design",
    "load_pid_gains",
    "make_controller",
    "mpc_parameters",
    "mpc_parameters_from_horizon",
    "pid_from_design",
    "register_controller",
]


def __getattr__(name: str):
    # ConstrainedMPC on first use: its module imports scipy.sparse and osqp (slow to import), which
    # nothing else that imports arm3dof (the environment, tune-pid's GA) needs.
    if name == "ConstrainedMPC":
        # lazy: imports scipy.sparse and osqp, needed by a constrained-MPC run only
        from arm3dof.control.cmpc import ConstrainedMPC

        return ConstrainedMPC
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
