r"""The two dynamics models of the arm, with one interface.

Both write the equations of motion as (thesis eq. 3.73)

.. math::

    \tau = M(q)\,\ddot q + h(q, \dot q), \qquad
    h = B(q)[\dot q \dot q] + C(q)[\dot q^2] + G(q) + F(\dot q),

with the friction of eq. 3.74, :math:`F(\dot q) = F_v \dot q + F_s\,\mathrm{sgn}(\dot q)`.
The numbers are computed by the compiled kernels in :mod:`arm3dof.model._kernels`,
which the simulators call too, so the Python API and the simulations cannot drift apart.
All methods take single vectors of shape (3,) or batches of shape (..., 3).
"""

from __future__ import annotations

import numpy as np

from arm3dof.model import _kernels as K
from arm3dof.model._rigid_body_terms import rb_coriolis
from arm3dof.model.params import ArmParams

__all__ = ["MODEL_NAMES", "ArmModel", "RigidBodyModel", "ThesisModel", "make_model"]


#: Largest |value| accepted per input: angles [rad], rates [rad/s], accelerations [rad/s^2],
#: torques [N m]. Beyond, squares of rates and products with M overflow to inf or NaN.
JOINT_LIMITS = {"q": 1e6, "qd": 1e6, "qdd": 1e12, "tau": 1e12}


def _as_joint_array(name: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {value!r}") from None
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist() if arr.size <= 9 else 'non-finite entries'}")
    limit = JOINT_LIMITS[name]
    if arr.size and np.max(np.abs(arr)) > limit:
        shown = arr.tolist() if arr.size <= 9 else f"max |{name}| = {np.max(np.abs(arr)):g}"
        raise ValueError(f"{name} must be within +-{limit:g}, got {shown}")
    return arr


def _finite(name: str, value: np.ndarray) -> np.ndarray:
    if not np.all(np.isfinite(value)):
        raise ValueError(f"{name} is not finite for these inputs and parameters (outside the model's range)")
    return value


class ArmModel:
    """Common interface of :class:`ThesisModel` and :class:`RigidBodyModel`."""

    #: Kernel id of the model (see :mod:`arm3dof.model._kernels`).
    kernel_id: int = -1
    #: Short name used by the command line and the environment.
    name: str = ""

    def __init__(self, params: ArmParams | None = None) -> None:
        if params is None:
            params = ArmParams()
        if not isinstance(params, ArmParams):
            raise TypeError(f"params must be an ArmParams, got {type(params).__name__}")
        self.params = params
        self._P = params.kernel_array()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and self.params == other.params

    def __hash__(self) -> int:
        return hash((type(self).__name__, self.params))

    def _terms(self, q, qd, sign=None) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
        q = _as_joint_array("q", q)
        qd = _as_joint_array("qd", qd)
        shape = np.broadcast_shapes(q.shape, qd.shape)
        Q = np.ascontiguousarray(np.broadcast_to(q, shape).reshape(-1, 3))
        QD = np.ascontiguousarray(np.broadcast_to(qd, shape).reshape(-1, 3))
        SG = np.sign(QD) if sign is None else np.ascontiguousarray(np.broadcast_to(sign, shape).reshape(-1, 3))
        M = np.empty((Q.shape[0], 3, 3))
        h = np.empty((Q.shape[0], 3))
        K.batch_terms(self.kernel_id, Q, QD, SG, self._P, M, h)
        return _finite("M(q)", M), _finite("h(q, qd)", h), shape[:-1]

    def inertia(self, q) -> np.ndarray:
        """Joint-space inertia matrix M(q), shape (..., 3, 3)."""
        q = _as_joint_array("q", q)
        M, _, lead = self._terms(q, np.zeros_like(q))
        return M.reshape(*lead, 3, 3)

    def gravload(self, q) -> np.ndarray:
        """Gravity torque G(q), shape (..., 3)."""
        q = _as_joint_array("q", q)
        _, h, lead = self._terms(q, np.zeros_like(q))
        return h.reshape(*lead, 3)

    def friction(self, qd) -> np.ndarray:
        """Joint friction F(qd) = Fv qd + Fs sgn(qd) (eq. 3.74), shape (..., 3)."""
        qd = _as_joint_array("qd", qd)
        return self.params.viscous * qd + self.params.coulomb * np.sign(qd)

    def velocity_terms(self, q, qd) -> np.ndarray:
        """Velocity-product terms B[qd qd] + C[qd^2] without gravity and friction."""
        return self.bias(q, qd) - self.gravload(q) - self.friction(qd)

    def bias(self, q, qd) -> np.ndarray:
        """h(q, qd): everything but M qdd (velocity products, gravity, friction)."""
        _, h, lead = self._terms(q, qd)
        return h.reshape(*lead, 3)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """Joint torque tau = M(q) qdd + h(q, qd) (eq. 3.73, no disturbance)."""
        qdd = _as_joint_array("qdd", qdd)
        M, h, lead = self._terms(q, qd)
        lead = np.broadcast_shapes(lead, qdd.shape[:-1])
        Qdd = np.broadcast_to(qdd, (*lead, 3)).reshape(-1, 3)
        tau = _finite("tau", np.einsum("nij,nj->ni", M, Qdd) + h)
        return tau.reshape(*lead, 3)

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """Joint acceleration qdd = M(q)^-1 (tau - h(q, qd))."""
        tau = _as_joint_array("tau", tau)
        M, h, lead = self._terms(q, qd)
        lead = np.broadcast_shapes(lead, tau.shape[:-1])
        T = np.broadcast_to(tau, (*lead, 3)).reshape(-1, 3)
        qdd = _finite("qdd", np.linalg.solve(M, (T - h)[..., None])[..., 0])
        return qdd.reshape(*lead, 3)


class ThesisModel(ArmModel):
    """The thesis's equations of motion (eqs. 3.73-3.76) exactly as its appendix code has them.

    ``fcn1`` (plant) and ``fcn2`` (feedback linearization) of Appendix B, term by term,
    including what makes them physically inconsistent (see thesis-notes section 3):
    M is not symmetric (m32 = -m23), m11's cross term carries m2 and 1/2, links 2 and 3
    are half point-mass and half rod, and c21 has a term linear in qd3. With no friction
    and no torque this model does not conserve energy. It is kept because it is what
    produced the thesis's figures.
    """

    kernel_id = K.THESIS
    name = "thesis"


class RigidBodyModel(ArmModel):
    """A physically consistent rigid-body model of the same arm.

    Derived by Euler-Lagrange in ``tools/derive_rigid_body.py`` (links 2 and 3 uniform
    slender rods, link 1 contributing m1 r1^2 about the base axis): M is symmetric
    positive definite, the Coriolis matrix comes from the Christoffel symbols so that
    dM/dt - 2C is skew-symmetric, and with no friction and no torque the total energy
    :meth:`energy` is conserved.
    """

    kernel_id = K.RIGID_BODY
    name = "rigid_body"

    def coriolis(self, q, qd) -> np.ndarray:
        """Coriolis matrix C(q, qd) with C qd the velocity-product torque, (..., 3, 3)."""
        q = _as_joint_array("q", q)
        qd = _as_joint_array("qd", qd)
        shape = np.broadcast_shapes(q.shape, qd.shape)
        Q = np.broadcast_to(q, shape).reshape(-1, 3)
        QD = np.broadcast_to(qd, shape).reshape(-1, 3)
        out = np.empty((Q.shape[0], 3, 3))
        for i in range(Q.shape[0]):
            c2, s2, c3, s3 = np.cos(Q[i, 1]), np.sin(Q[i, 1]), np.cos(Q[i, 2]), np.sin(Q[i, 2])
            rb_coriolis(c2, s2, c3, s3, QD[i, 0], QD[i, 1], QD[i, 2], self._P, out[i])
        return out.reshape(*shape[:-1], 3, 3)

    def energy(self, q, qd) -> np.ndarray:
        """Total mechanical energy 1/2 qd^T M qd + V(q) [J], V = 0 at the shoulder height."""
        q = _as_joint_array("q", q)
        qd = _as_joint_array("qd", qd)
        p = self.params
        M = self.inertia(q)
        kinetic = 0.5 * np.einsum("...i,...ij,...j->...", qd, M, qd)
        s2 = np.sin(q[..., 1])
        s23 = np.sin(q[..., 1] + q[..., 2])
        potential = p.g * (p.m2 * p.a2 / 2 * s2 + p.m3 * (p.a2 * s2 + p.a3 / 2 * s23))
        return kinetic + potential


MODEL_NAMES: dict[str, type[ArmModel]] = {"thesis": ThesisModel, "rigid_body": RigidBodyModel}


def make_model(name: str | ArmModel, params: ArmParams | None = None) -> ArmModel:
    """Return a model from its name (``"thesis"`` or ``"rigid_body"``); an existing model passes through."""
    if isinstance(name, ArmModel):
        return name
    try:
        cls = MODEL_NAMES[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown model {name!r}; expected one of {sorted(MODEL_NAMES)}") from None
    return cls(params)
