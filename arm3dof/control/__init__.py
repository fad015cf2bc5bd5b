"""Controllers: feedback linearization with the thesis's MPC law or with PID.

:mod:`arm3dof.control.laws` holds the laws, :mod:`arm3dof.control.base` the interface that
they share with sampled controllers (RL policies) and a factory by name;
:mod:`arm3dof.control.cmpc` a constrained receding-horizon MPC (its QP compiled, or OSQP), a sampled controller.
"""

from arm3dof.control.base import (
    CONTROLLER_NAMES,
    Controller,
    KernelController,
    SampledController,
    SampledLaw,
    check_controller,
    describe_controller,
    load_pid_design,
    load_pid_gains,
    make_controller,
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

__all__ = [
    "CONTROLLER_NAMES",
    "THESIS_PID_GAINS",
    "XI_MIN",
    "ConstrainedMPC",
    "Controller",
    "KernelController",
    "MPCController",
    "MPCParameters",
    "OpenLoop",
    "PIDController",
    "SampledController",
    "SampledLaw",
    "check_controller",
    "describe_controller",
    "linear_loop",
    "load_pid_design",
    "load_pid_gains",
    "make_controller",
    "mpc_parameters",
    "mpc_parameters_from_horizon",
    "pid_from_design",
]


def __getattr__(name: str):
    # ConstrainedMPC on first use: its module imports scipy.sparse and osqp (0.2 s), which
    # nothing else that imports arm3dof (the environment, tune-pid's GA) needs.
    if name == "ConstrainedMPC":
        from arm3dof.control.cmpc import ConstrainedMPC

        return ConstrainedMPC
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
