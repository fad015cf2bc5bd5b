"""The thesis's controllers: feedback linearization with the "MPC" law or with PID.

Feedback linearization (eq. 4.2) computes tau = M_nom(q) chi + h_nom(q, qd) with a
*nominal* model, which leaves three double integrators qdd_i = chi_i (eq. 4.5) when the
nominal model equals the plant. The plant saturates tau at its torque limit.

Each controller here is a small frozen description; :meth:`kernel_law` gives the compiled law
(:class:`~arm3dof.model.loop.CompiledLaw`) and its parameter vector, which the closed-loop driver
(:func:`arm3dof.model.loop.run_closed_loop`) evaluates inside the integrator's right-hand side, as
the thesis's continuous-time Simulink diagram does. MPC and PID are one compiled law,
chi = Kp e + Ki int(e) + Kd (derr rd - qd): the MPC law is its Ki = 0, derr = 0 case.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TypedDict

import numpy as np
from numba import njit

from arm3dof.model.dynamics import ArmModel
from arm3dof.model.loop import R_REF, R_U, R_X, CompiledLaw

__all__ = [
    "LINEAR_LAW",
    "OPEN_LOOP_LAW",
    "SAMPLED_LINEAR_LAW",
    "THESIS_PID_GAINS",
    "XI_MIN",
    "MPCController",
    "MPCParameters",
    "OpenLoop",
    "PIDController",
    "PIDGains",
    "mpc_parameters",
    "mpc_parameters_from_horizon",
]

#: The smallest damping ratio for which c = omega0 p = 2 xi - sqrt(4 xi^2 - 2) is real.
XI_MIN = 1.0 / math.sqrt(2.0)


class PIDGains(TypedDict):
    """PID gains, three per gain (one per joint): the keyword arguments of :class:`PIDController`."""

    kp: tuple[float, float, float]
    ki: tuple[float, float, float]
    kd: tuple[float, float, float]


#: Thesis Table 5.1 (PIDGA gains).
THESIS_PID_GAINS: PIDGains = {
    "kp": (59.8715, 57.1300, 59.8410),
    "ki": (0.0023, 0.2977, 0.1017),
    "kd": (9.7203, 8.8529, 9.6193),
}


#: [rad/s] omega0 range for which p, w, alpha = omega0^2 and beta stay finite and positive.
OMEGA0_RANGE = (1e-60, 1e60)
#: largest damping ratio: c = omega0 p ~ 1 / (2 xi) and w ~ p^3 / 2 must stay representable.
XI_MAX = 1e12


@dataclass(frozen=True)
class MPCParameters:
    """The MPC law's parameters (eqs. 4.17-4.30)."""

    omega0: float  #: [rad/s] natural frequency of the closed loop
    xi: float  #: damping ratio
    c: float  #: omega0 p
    p: float  #: [s] prediction horizon
    w: float  #: weight of the terminal velocity-error term
    alpha: float  #: [1/s^2] position gain, = omega0^2
    beta: float  #: [1/s] velocity gain, = 2 xi omega0


def mpc_parameters(omega0: float, xi: float = 0.74) -> MPCParameters:
    """MPC parameters that match alpha / (s^2 + beta s + alpha) to (omega0, xi).

    c = omega0 p = 2 xi - sqrt(4 xi^2 - 2) (eq. 4.29, needs xi >= 1/sqrt(2)),
    w = (2 p - p^3 omega0^2) / (4 omega0^2) (eq. 4.27), and then
    alpha = 2p / (p^3 + 4w), beta = (2p^3 + 4w) / (p^4 + 4pw) (eq. 4.21), which equal
    omega0^2 and 2 xi omega0.
    """
    omega0 = float(omega0)
    xi = float(xi)
    if not math.isfinite(omega0) or omega0 <= 0:
        raise ValueError(f"omega0 must be a positive finite number, got {omega0!r}")
    if not math.isfinite(xi) or xi < XI_MIN:
        raise ValueError(f"xi must be >= 1/sqrt(2) = {XI_MIN:.6f} for a real horizon (eq. 4.29), got {xi!r}")
    if not OMEGA0_RANGE[0] <= omega0 <= OMEGA0_RANGE[1]:
        raise ValueError(
            f"omega0 must be within [{OMEGA0_RANGE[0]:g}, {OMEGA0_RANGE[1]:g}] rad/s (its powers up to the 4th "
            f"stay finite), got {omega0!r}"
        )
    if xi > XI_MAX:
        raise ValueError(f"xi must be <= {XI_MAX:g} (the horizon c = omega0 p underflows beyond), got {xi!r}")
    # max(): at xi = 1/sqrt(2) the radicand rounds to about -4e-16. Beyond xi = 10 the
    # difference cancels, and c = 2 / (2 xi + sqrt(4 xi^2 - 2)) (the same number) keeps its digits.
    root = math.sqrt(max(4.0 * xi * xi - 2.0, 0.0))
    c = 2.0 * xi - root if xi <= 10.0 else 2.0 / (2.0 * xi + root)
    p = c / omega0
    w = (2.0 * p - p**3 * omega0**2) / (4.0 * omega0**2)
    params = _from_pw(p, w, omega0=omega0, xi=xi)
    if not all(math.isfinite(v) and v > 0 for v in (params.p, params.alpha, params.beta)) or params.w < 0:
        raise ValueError(f"omega0 = {omega0!r}, xi = {xi!r} give non-finite MPC parameters ({params})")
    return params


def _from_pw(p: float, w: float, omega0: float | None = None, xi: float | None = None) -> MPCParameters:
    alpha = 2.0 * p / (p**3 + 4.0 * w)
    beta = (2.0 * p**3 + 4.0 * w) / (p**4 + 4.0 * p * w)
    if omega0 is None:
        omega0 = math.sqrt(alpha)
    if xi is None:
        xi = beta / (2.0 * math.sqrt(alpha))
    return MPCParameters(omega0=omega0, xi=xi, c=omega0 * p, p=p, w=w, alpha=alpha, beta=beta)


def mpc_parameters_from_horizon(p: float, w: float) -> MPCParameters:
    """MPC parameters from the horizon p [s] and weight w directly (eq. 4.21)."""
    p = float(p)
    w = float(w)
    if not math.isfinite(p) or p <= 0:
        raise ValueError(f"p must be a positive finite number, got {p!r}")
    if not math.isfinite(w) or w < 0:
        raise ValueError(f"w must be a non-negative finite number, got {w!r}")
    return _from_pw(p, w)


# The linear law under feedback linearization: its parameter vector.
LIN_KP, LIN_KI, LIN_KD, LIN_DERR, LIN_ZMAX = 0, 3, 6, 9, 10
LIN_SIZE = 11


@njit(cache=True, inline="always")
def _linear_rate(W, rp, lane, x, r):
    """Evaluate the linear law chi_i = kp_i e_i + ki_i z_i + kd_i (derr rd_i - qd_i).

    Here e = r - q and z = int e: eq. 4.32 for derr = 1; the MPC law of eq. 4.22 for
    kp = alpha, ki = 0, kd = beta, derr = 0.
    """
    derr = W[rp + LIN_DERR, lane]
    chi1 = W[rp, lane] * (r[0] - x[0]) + W[rp + 3, lane] * x[6] + W[rp + 6, lane] * (derr * r[3] - x[3])
    chi2 = W[rp + 1, lane] * (r[1] - x[1]) + W[rp + 4, lane] * x[7] + W[rp + 7, lane] * (derr * r[4] - x[4])
    chi3 = W[rp + 2, lane] * (r[2] - x[2]) + W[rp + 5, lane] * x[8] + W[rp + 8, lane] * (derr * r[5] - x[5])
    return chi1, chi2, chi3


@njit(cache=True, inline="always")
def _clamped(z, e, zmax):
    """Return the integrator's rate with clamping (conditional integration): no outward integration at +-zmax."""
    blocked = (z >= zmax and e > 0.0) or (z <= -zmax and e < 0.0)
    return 0.0 if blocked else e


@njit(cache=True, inline="always")
def _linear_zdot(W, rp, lane, x, r):
    zmax = W[rp + LIN_ZMAX, lane]
    return _clamped(x[6], r[0] - x[0], zmax), _clamped(x[7], r[1] - x[1], zmax), _clamped(x[8], r[2] - x[2], zmax)


@njit(cache=True, inline="always")
def _open_rate(W, rp, lane, x, r):
    return W[rp, lane], W[rp + 1, lane], W[rp + 2, lane]


@njit(cache=True, inline="always")
def _no_integrator(W, rp, lane, x, r):
    return 0.0, 0.0, 0.0


#: MPC and PID: feedback linearization + the linear law, evaluated at every RK4 stage
LINEAR_LAW = CompiledLaw("fl_linear", LIN_SIZE, "chi", rate=_linear_rate, zdot=_linear_zdot)
#: a constant torque
OPEN_LOOP_LAW = CompiledLaw("open_loop", 3, "torque", rate=_open_rate, zdot=_no_integrator)


# The linear law sampled every control period (SampledLaw): its parameter vector is LINEAR_LAW's
# and the period; its memory the integral z (3), the previous sample's error (3) and a flag.
SAMPLED_LIN_PERIOD = LIN_SIZE
SAMPLED_LIN_SIZE = LIN_SIZE + 1


@njit(cache=True)
def _sampled_linear_init(S, CP, MEM, W, i0, m):
    for lane in range(m):
        for j in range(7):
            MEM[i0 + lane, j] = 0.0


@njit(cache=True)
def _sampled_linear_sample(S, CP, MEM, W, i0, m, k, t):
    """Evaluate chi = kp e + ki z + kd (derr rd - qd) at the sample.

    The integral z of e = r - q advances by the rectangle rule from the previous sample's
    error and is clamped at zmax as the continuous law clamps it.
    """
    for lane in range(m):
        i = i0 + lane
        zmax = CP[i, LIN_ZMAX]
        period = CP[i, SAMPLED_LIN_PERIOD]
        if MEM[i, 6] != 0.0:
            for j in range(3):
                last = MEM[i, 3 + j]
                z = MEM[i, j]
                blocked = (z >= zmax and last > 0) or (z <= -zmax and last < 0)
                MEM[i, j] = z + (0.0 if blocked else last * period)
        MEM[i, 6] = 1.0
        derr = CP[i, LIN_DERR]
        for j in range(3):
            e = W[R_REF + j, lane] - W[R_X + j, lane]
            MEM[i, 3 + j] = e
            W[R_U + j, lane] = (
                CP[i, LIN_KP + j] * e
                + CP[i, LIN_KI + j] * MEM[i, j]
                + CP[i, LIN_KD + j] * (derr * W[R_REF + 3 + j, lane] - W[R_X + 3 + j, lane])
            )


#: the linear law run digitally (:class:`~arm3dof.control.SampledLaw`): chi held over each period
SAMPLED_LINEAR_LAW = CompiledLaw(
    "fl_linear_sampled", SAMPLED_LIN_SIZE, "chi", init=_sampled_linear_init, sample=_sampled_linear_sample, n_memory=7
)


def linear_law_vector(kp, ki, kd, derr: float, zmax: float) -> np.ndarray:
    """Build the parameter vector of :data:`LINEAR_LAW`."""
    v = np.empty(LIN_SIZE)
    v[LIN_KP : LIN_KP + 3] = kp
    v[LIN_KI : LIN_KI + 3] = ki
    v[LIN_KD : LIN_KD + 3] = kd
    v[LIN_DERR] = derr
    v[LIN_ZMAX] = zmax
    return v


class _FLController:
    model: ArmModel | None

    def kernel_law(self) -> tuple[CompiledLaw, np.ndarray, tuple]:
        """``(law, parameter vector, shared data)`` for the compiled closed-loop driver."""
        raise NotImplementedError


@dataclass(frozen=True)
class MPCController(_FLController):
    """Feedback linearization + the thesis's analytic "MPC" law (eqs. 4.17-4.22).

    chi_i = alpha (r_i - q_i) - beta qd_i: the minimiser of
    J = w e_d(t+p)^2 + int_t^{t+p} e^2 for a synthetic control held constant over the
    horizon p. The law is a fixed linear state feedback: it has **no online constraint
    handling**; the torque limit is met only by the choice of omega0 (see ``tune-mpc``),
    and beyond it the plant simply saturates.

    Construct with (omega0, xi) or with ``MPCController.from_horizon(p, w)``. ``omega0`` is one
    value for every joint or three, one per joint (the joints' torque needs differ: the
    robust tuner, ``tune-mpc --plants``, gives each its own), with one ``xi``.
    ``model`` is the nominal model of the feedback linearization (None: the plant's).
    """

    omega0: float | tuple[float, float, float] = 7.5
    xi: float = 0.74
    model: ArmModel | None = None
    #: the law's parameters (one omega0); None with three omega0, whose parameters are :attr:`joint_parameters`
    parameters: MPCParameters | None = field(init=False, repr=False)
    #: the parameters of each joint (three times :attr:`parameters` with one omega0)
    joint_parameters: tuple[MPCParameters, MPCParameters, MPCParameters] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        omega0 = self.omega0
        # a tuple is never one number (ndim >= 1, or a ragged one makes np.ndim raise): testing it first
        # narrows omega0 to a float for mypy and sends a ragged tuple to the per-joint path's error
        if not isinstance(omega0, tuple) and (isinstance(omega0, str) or np.ndim(omega0) == 0):
            par = mpc_parameters(omega0, self.xi)
            object.__setattr__(self, "parameters", par)
            object.__setattr__(self, "joint_parameters", (par, par, par))
            return
        try:
            values = tuple(float(v) for v in self.omega0)  # type: ignore[union-attr]
        except (TypeError, ValueError):
            raise ValueError(f"omega0 must be one number or three (one per joint), got {self.omega0!r}") from None
        if len(values) != 3:
            raise ValueError(f"omega0 takes one value or three (one per joint), got {list(values)!r}")
        object.__setattr__(self, "omega0", values)
        object.__setattr__(self, "parameters", None)
        object.__setattr__(self, "joint_parameters", tuple(mpc_parameters(o, self.xi) for o in values))

    @classmethod
    def from_horizon(cls, p: float, w: float, model: ArmModel | None = None) -> MPCController:
        """Build the law from the thesis's horizon ``p`` [s] and terminal weight ``w`` (eqs. 4.11, 4.21).

        Raises ValueError when (p, w) give xi < 1/sqrt(2) beyond round-off.
        """
        par = mpc_parameters_from_horizon(p, w)
        # Every w >= 0 gives xi >= 1/sqrt(2) (xi = (2 + u) / (2 sqrt(2 (1 + u))), u = 4w/p^3),
        # with equality at w = 0, so only round-off can push xi below the limit here.
        if par.xi < XI_MIN * (1.0 - 1e-9):
            raise ValueError(f"(p, w) = ({p}, {w}) give xi = {par.xi:.4f} < 1/sqrt(2)")
        return cls(omega0=par.omega0, xi=max(par.xi, XI_MIN), model=model)

    @property
    def alpha(self) -> float | np.ndarray:
        """omega0^2: a number with one omega0, three (an array) with one per joint."""
        if self.parameters is not None:
            return self.parameters.alpha
        return np.array([p.alpha for p in self.joint_parameters])

    @property
    def beta(self) -> float | np.ndarray:
        """2 xi omega0, as :attr:`alpha`."""
        if self.parameters is not None:
            return self.parameters.beta
        return np.array([p.beta for p in self.joint_parameters])

    def kernel_law(self) -> tuple[CompiledLaw, np.ndarray, tuple]:
        """Return :data:`LINEAR_LAW` with kp = alpha, ki = 0, kd = beta on the measured rate (eq. 4.22)."""
        # derivative on the measurement: chi = alpha e - beta qd
        return LINEAR_LAW, linear_law_vector(self.alpha, 0.0, self.beta, 0.0, np.inf), ()


def _gains(name: str, value) -> tuple[float, float, float]:
    if type(value) is tuple and len(value) == 3 and all(type(v) is float for v in value):
        # Three Python floats (what the GA builds, 38 controllers a generation): the same checks
        # without numpy's per-call overhead, and the same tuple back.
        if not all(math.isfinite(v) for v in value):
            raise ValueError(f"{name} must be finite, got {list(value)}")
        if any(v < 0 for v in value):
            raise ValueError(f"{name} must be non-negative, got {list(value)}")
        return value
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers, got {value!r}") from None
    if arr.shape not in ((), (3,)):
        raise ValueError(f"{name} takes one value or three (one per joint), got {arr.tolist()!r}")
    arr = np.broadcast_to(arr, (3,))
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {np.asarray(value).tolist()}")
    if np.any(arr < 0):
        raise ValueError(f"{name} must be non-negative, got {arr.tolist()}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class PIDController(_FLController):
    """Feedback linearization + PID on the synthetic control (eq. 4.32, Fig. 4.3).

    chi_i = Kp_i e_i + Ki_i int(e_i) + Kd_i de_i/dt with e = r - q, the derivative taken
    on the error (so chi(0) = Kp e(0) for a step from rest, as the thesis's Table 5.6-5.8
    values imply). ``integrator_limit`` clamps |int e| (conditional integration).
    """

    kp: tuple[float, float, float] = THESIS_PID_GAINS["kp"]
    ki: tuple[float, float, float] = THESIS_PID_GAINS["ki"]
    kd: tuple[float, float, float] = THESIS_PID_GAINS["kd"]
    model: ArmModel | None = None
    integrator_limit: float = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp", _gains("kp", self.kp))
        object.__setattr__(self, "ki", _gains("ki", self.ki))
        object.__setattr__(self, "kd", _gains("kd", self.kd))
        lim = float(self.integrator_limit)
        if math.isnan(lim) or lim <= 0:
            raise ValueError(f"integrator_limit must be positive, got {self.integrator_limit!r}")
        object.__setattr__(self, "integrator_limit", lim)

    def kernel_law(self) -> tuple[CompiledLaw, np.ndarray, tuple]:
        """Return :data:`LINEAR_LAW` with these gains, the derivative on the error (eq. 4.32)."""
        return LINEAR_LAW, linear_law_vector(self.kp, self.ki, self.kd, 1.0, self.integrator_limit), ()


@dataclass(frozen=True)
class OpenLoop(_FLController):
    """No feedback: a constant torque on each joint (thesis Fig. 5.2 uses 5 N m)."""

    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)
    model: ArmModel | None = None

    def __post_init__(self) -> None:
        arr = np.broadcast_to(np.asarray(self.torque, dtype=np.float64), (3,))
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"torque must be finite, got {self.torque!r}")
        object.__setattr__(self, "torque", tuple(float(v) for v in arr))

    def kernel_law(self) -> tuple[CompiledLaw, np.ndarray, tuple]:
        """Return :data:`OPEN_LOOP_LAW` with the constant torque as its parameters."""
        return OPEN_LOOP_LAW, np.array(self.torque, dtype=np.float64), ()
