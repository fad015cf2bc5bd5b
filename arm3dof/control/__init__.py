"""Controllers: feedback linearization with the thesis's MPC law or with PID."""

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

__all__ = [
    "THESIS_PID_GAINS",
    "XI_MIN",
    "MPCController",
    "MPCParameters",
    "OpenLoop",
    "PIDController",
    "mpc_parameters",
    "mpc_parameters_from_horizon",
]
