"""The compiled core's interface for the kernels of other packages.

The environment's step (:mod:`arm3dof.envs`), a policy's compiled law (:mod:`arm3dof.agents`)
and the constrained MPC's QP (:mod:`arm3dof.control.cmpc`) evaluate the equations of motion in
their own ``@njit`` code, exactly as the closed-loop driver does. They call these functions of
:mod:`arm3dof.model._kernels` through this module, which names what the core promises to keep;
the rest of ``_kernels`` may change with the driver.
"""

from __future__ import annotations

from arm3dof.model._kernels import (
    DIVERGENCE_RATE,
    KERNEL_PARAM_SIZE,
    as_kernel_array,
    clip,
    model_terms,
    sgn,
    solve_block,
)

__all__ = [
    "DIVERGENCE_RATE",
    "KERNEL_PARAM_SIZE",
    "as_kernel_array",
    "clip",
    "model_terms",
    "sgn",
    "solve_block",
]
