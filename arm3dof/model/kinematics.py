"""Forward and inverse kinematics of the arm (thesis eqs. 3.29-3.43).

Standard Denavit-Hartenberg convention, as Peter Corke's ``Link([theta d a alpha])``
(thesis Table 3.1): link 1 (d1, a=0, alpha=90 deg), link 2 (a2), link 3 (a3). Every
function takes a single vector of shape (3,) or a batch of shape (..., 3).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from arm3dof.model.params import ArmParams

__all__ = ["UnreachableError", "fk", "ik", "jacobian", "position"]

_DEFAULT = ArmParams()


#: [rad] largest |q| accepted (beyond, q2 + q3 and the trigonometry lose every digit)
MAX_ANGLE = 1e6


class UnreachableError(ValueError):
    """Raised by :func:`ik` for a point outside the workspace."""


def _joints(q) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 0 or q.shape[-1] != 3:
        raise ValueError(f"q must have shape (..., 3), got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"q must be finite, got {q.tolist() if q.size <= 9 else 'non-finite entries'}")
    if q.size and np.max(np.abs(q)) > MAX_ANGLE:
        raise ValueError(f"q must be within +-{MAX_ANGLE:g} rad, got {q.tolist() if q.size <= 9 else 'larger entries'}")
    return q


def _params(params) -> ArmParams:
    if not isinstance(params, ArmParams):
        raise TypeError(f"params must be an ArmParams, got {params!r}")
    return params


def fk(q, params: ArmParams = _DEFAULT) -> np.ndarray:
    """Homogeneous transform H_3^0 of the end-effector frame (eq. 3.29), shape (..., 4, 4)."""
    q = _joints(q)
    params = _params(params)
    c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    c2, s2 = np.cos(q[..., 1]), np.sin(q[..., 1])
    c23, s23 = np.cos(q[..., 1] + q[..., 2]), np.sin(q[..., 1] + q[..., 2])
    reach = params.a2 * c2 + params.a3 * c23
    H = np.zeros(q.shape[:-1] + (4, 4))
    H[..., 0, 0] = c1 * c23
    H[..., 0, 1] = -c1 * s23
    H[..., 0, 2] = s1
    H[..., 0, 3] = c1 * reach
    H[..., 1, 0] = s1 * c23
    H[..., 1, 1] = -s1 * s23
    H[..., 1, 2] = -c1
    H[..., 1, 3] = s1 * reach
    H[..., 2, 0] = s23
    H[..., 2, 1] = c23
    H[..., 2, 3] = params.d1 + params.a2 * s2 + params.a3 * s23
    H[..., 3, 3] = 1.0
    return H


def position(q, params: ArmParams = _DEFAULT) -> np.ndarray:
    """End-effector position (x, y, z) (eq. 3.31), shape (..., 3)."""
    return fk(q, params)[..., :3, 3]


def ik(position, elbow: Literal["up", "down"] = "up", params: ArmParams = _DEFAULT) -> np.ndarray:
    """Joint angles that put the end effector at ``position`` (algebraic, eqs. 3.35-3.43).

    theta1 = atan2(y, x); with r1 = sqrt(x^2 + y^2), r2 = z - d1, the law of cosines gives
    cos(theta3) = (r1^2 + r2^2 - a2^2 - a3^2) / (2 a2 a3). ``elbow="up"`` takes
    theta3 <= 0 (the elbow above the shoulder-wrist line), ``"down"`` theta3 >= 0; then
    theta2 = atan2(r2, r1) - atan2(a3 sin theta3, a2 + a3 cos theta3).

    Raises
    ------
    UnreachableError
        If a point lies outside the annulus a2 - a3 <= |p - shoulder| <= a2 + a3.
    """
    p = np.asarray(position, dtype=np.float64)
    if p.ndim == 0 or p.shape[-1] != 3:
        raise ValueError(f"position must have shape (..., 3), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"position must be finite, got {p.tolist() if p.size <= 9 else 'non-finite entries'}")
    if elbow not in ("up", "down"):
        raise ValueError(f"elbow must be 'up' or 'down', got {elbow!r}")
    a2, a3 = params.a2, params.a3
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    theta1 = np.arctan2(y, x)
    r1 = np.hypot(x, y)
    r2 = z - params.d1
    D = (r1**2 + r2**2 - a2**2 - a3**2) / (2.0 * a2 * a3)
    tol = 1e-12
    bad = np.abs(D) > 1.0 + tol
    if np.any(bad):
        first = p[bad][0] if p.ndim > 1 else p
        raise UnreachableError(
            f"position {np.round(first, 6).tolist()} is unreachable: its distance from the shoulder "
            f"must lie in [{abs(a2 - a3)}, {a2 + a3}] m"
        )
    D = np.clip(D, -1.0, 1.0)
    s3 = np.sqrt(1.0 - D**2)
    if elbow == "up":
        s3 = -s3
    theta3 = np.arctan2(s3, D)
    theta2 = np.arctan2(r2, r1) - np.arctan2(a3 * s3, a2 + a3 * D)
    return np.stack([theta1, theta2, theta3], axis=-1)


def jacobian(q, params: ArmParams = _DEFAULT) -> np.ndarray:
    """Linear-velocity Jacobian d(x, y, z)/dq, shape (..., 3, 3)."""
    q = _joints(q)
    params = _params(params)
    a2, a3 = params.a2, params.a3
    c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
    c2, s2 = np.cos(q[..., 1]), np.sin(q[..., 1])
    c23, s23 = np.cos(q[..., 1] + q[..., 2]), np.sin(q[..., 1] + q[..., 2])
    reach = a2 * c2 + a3 * c23
    dreach2 = -a2 * s2 - a3 * s23
    dreach3 = -a3 * s23
    J = np.empty(q.shape[:-1] + (3, 3))
    J[..., 0, 0] = -s1 * reach
    J[..., 0, 1] = c1 * dreach2
    J[..., 0, 2] = c1 * dreach3
    J[..., 1, 0] = c1 * reach
    J[..., 1, 1] = s1 * dreach2
    J[..., 1, 2] = s1 * dreach3
    J[..., 2, 0] = 0.0
    J[..., 2, 1] = a2 * c2 + a3 * c23
    J[..., 2, 2] = a3 * c23
    return J
