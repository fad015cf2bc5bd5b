"""Why the thesis's PIDGA fitness 0.5607 and printed step figures do not follow from its equations.

:func:`thesis_gap` measures, on the thesis experiment (thesis model, feedback linearization
+ PID, step (0, 0, 0) -> (pi/2, -pi/6, -pi/4) rad from rest), the candidate explanations:

* the horizon: with Ki > 0 the closed loop has a slow mode (a real pole near -Ki/Kp) that
  unwinds the integral, so the IAE of the Table 5.1 gains *grows* with the horizon; only a
  horizon of about 0.55 s gives 0.5607;
* the solver: fixed-step RK4 is converged at 1 ms (1e-2 .. 1e-4 s agree to 1e-5), and a
  Simulink-like variable-step Dormand-Prince (``ode45`` defaults: rtol 1e-3, max step
  T/50) logged at its own steps gives a *larger* trapezoid IAE;
* the logging step: a coarser grid for the trapezoid rule of ``EvalObj`` also gives a
  larger value (the error is convex over most of the response);
* the bounds: under exact feedback linearization (no saturation occurs in these runs) each
  joint is the linear loop e''' + Kd e'' + Kp e' + Ki e = 0, the same for all joints up to
  the size of the step, so the best IAE inside the bounds is at Kp = 60, Ki = 0 and one Kd;
  for Ki = 0 and a fixed damping ratio the response is a time-scaled copy, IAE ~ 1/sqrt(Kp),
  which gives the Kp that 0.5607 would need;
* the derivative: one mechanism that *does* lower the IAE is a derivative taken as a
  backward difference over a step h (as Simulink's Derivative block does at the solver's
  step), here with explicit Euler at step h; it reduces the damping early in the response,
  leaves chi(0) = Kp e(0) and tau(0) unchanged (which we reproduce exactly), and raises the
  torque peaks;
* the same lag of the other kind: Simulink's PID block with a filtered derivative
  Kd N s / (s + N) (here on the exact linear loop, filter state started at e(0) so that
  chi(0) = Kp e(0) is kept). Its default N = 100 and the N that reaches 0.5607 (time
  constant 1/N) show that a derivative lag of about 15 ms of either kind lowers the IAE
  to the printed value: the mechanism is the lag, not specifically a backward difference.

How the numbers are computed:

1. **The arm, RK4 at 1 ms (the kernel).** The horizon sweep, the horizon that gives 0.5607 and
   the 5 s run's logging, saturation and torques all come from *one* recorded 20 s run of the
   Table 5.1 gains. The kernel's trajectory up to step n does not depend on the horizon, and
   :func:`_cumulative_iae` sums the recording with the kernel's own float operations in the
   kernel's order, so each horizon's IAE is, bit for bit, what a run of that horizon returns
   (tested). The bounded optimum's Kd is a scalar search over runs of their own; every run here
   is a batch of one, so it runs on the calling thread (:func:`_one_thread`).
2. **The linear loops, exactly.** Under exact feedback linearization each joint's error obeys a
   linear time-invariant equation y' = A y in (e, qd, int e) or, with the filtered derivative,
   (e, qd, int e, filter state). Its samples are therefore y_k = Phi^k y_0 with
   Phi = expm(A dt). :func:`_orbit` takes these powers in blocks (about 2 sqrt(n) small
   products, rounding near 1e-13) instead of integrating the ODE: this is the exact solution,
   sampled, to which a DOP853 integration at rtol 1e-10 converges (tested). The explicit-Euler
   loops are recurrences of the same kind, y_(k+1) = M_h y_k, with M_h the Euler step's matrix.
3. **The ode45 emulation** is the one ODE integration left (``solve_ivp`` RK45 at Simulink's
   default tolerances): what it measures is the steps that solver takes.

Printed step figures
--------------------
The same question for the thesis's printed step figures (Tables 5.3-5.5), checked against
the closed loops its equations give. Under exact feedback linearization each joint of the
MPC law is the second-order loop alpha / (s^2 + beta s + alpha), alpha = omega0^2,
beta = 2 xi omega0, whose unit step response is known in closed form,

    y(t) = 1 - exp(-xi omega0 t) (cos(wd t) + xi / sqrt(1 - xi^2) sin(wd t)),
    wd = omega0 sqrt(1 - xi^2),

and each PIDGA joint the third-order loop (Kp s + Ki) / (s^3 + Kd s^2 + Kp s + Ki).
The functions here compute, from those loops, the numbers that decide whether a printed
value can come from the printed configuration:

1. :func:`mpc_printed_check`: the time the exact xi = 0.74 response spends above the
   printed overshoot (so which logging step could hide the peak), the damping ratio the
   printed 0.275 % needs, and the rise and settling times such a loop has;
2. :func:`pid_settling_without_integral`: the PIDGA settling times with Ki = 0 beside those
   with the Table 5.1 Ki, so whether the slow integral mode or the overshoot decides them.

Every number is computed (root finding on the closed-form response, or the compiled
simulator for the PID); none is typed in.
"""

from __future__ import annotations

import math
from contextlib import contextmanager
from typing import Any

import numpy as np

from arm3dof.control import THESIS_PID_GAINS, PIDController
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.model.dynamics import ThesisModel
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.simulation import SimulationResult, simulate, simulate_batch

__all__ = [
    "HORIZONS",
    "PRINTED_FITNESS",
    "derivative_lag_peaks",
    "mpc_printed_check",
    "pid_settling_without_integral",
    "second_order_step",
    "thesis_gap",
]


#: Section 4.4: "Fitness value 0.5607"
PRINTED_FITNESS = 0.5607

#: [s] the horizons of the sweep; the longest is the one recorded run
HORIZONS = (0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0)

_TARGET = np.asarray(THESIS_TARGET)


@contextmanager
def _one_thread():
    """Run the batch kernel on the calling thread alone.

    A batch of one cannot be shared by a second thread, and waking that thread costs a fork-join
    per run, dearest when the other cores are busy; the results do not depend on it.
    """
    import numba

    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def _iae(kp, ki, kd, seconds: float = 5.0, dt: float = 1e-3) -> float:
    return float(simulate_batch([PIDController(kp, ki, kd)], seconds=seconds, dt=dt).iae[0])


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _cumulative_iae(run: SimulationResult) -> np.ndarray:
    """``c[n - 1]``: the IAE over the first n steps of ``run``, summed as the kernel sums it.

    The kernel's running metric adds ``0.5 * dt * (|e|_(k-1) + |e|_k)`` per step, with
    |e|_k = |e1| + |e2| + |e3|, from the start; these are the same float operations in the same
    order (``np.cumsum`` adds sequentially), so ``c[n - 1]`` equals
    ``simulate_batch(..., seconds=n * dt).iae`` bit for bit.
    """
    e = run.reference - run.q
    ae = np.abs(e[:, 0]) + np.abs(e[:, 1]) + np.abs(e[:, 2])
    return np.cumsum(0.5 * run.dt * (ae[:-1] + ae[1:]))


def _iae_at(cumulative: np.ndarray, seconds: float, dt: float = 1e-3) -> float:
    """Return the IAE over ``seconds``, rounded to whole steps as :func:`arm3dof.simulate_batch` rounds it."""
    return float(cumulative[int(round(seconds / dt)) - 1])


def _orbit(step: np.ndarray, y0: np.ndarray, n: int) -> np.ndarray:
    """``y_k = step^k y0`` for k = 0..n, one matrix per joint: step (3, d, d), y0 (3, d) -> (n + 1, 3, d).

    In blocks of b ~ sqrt(n + 1) samples, y_(jb + i) = (step^b)^j y_i: the first block takes
    b - 1 products, ``step^b`` comes from repeated squaring, and each further block is one
    batched product. The rounding grows with the number of products, about 1e-13 relative for
    n = 5000.
    """
    b = max(1, math.isqrt(n + 1))
    blocks = -(-(n + 1) // b)
    out = np.empty((blocks * b, *y0.shape))
    out[0] = y0
    for i in range(1, b):
        out[i] = np.einsum("jab,jb->ja", step, out[i - 1])
    jump = np.linalg.matrix_power(step, b)
    for j in range(1, blocks):
        out[j * b : (j + 1) * b] = np.einsum("jab,ijb->ija", jump, out[(j - 1) * b : j * b])
    return out[: n + 1]


def _exact_orbit(a: np.ndarray, y0: np.ndarray, seconds: float, dt: float) -> np.ndarray:
    """Return the exact solution of y' = A y (one A (d, d) per joint) sampled at t_k = k dt, k = 0..n."""
    from scipy.linalg import expm

    # one expm per joint: scipy's expm of a stack of 4 x 4 matrices is far slower than one per matrix
    return _orbit(np.stack([expm(m * dt) for m in a]), y0, int(round(seconds / dt)))


def _per_joint(kp, ki, kd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    kp, ki, kd = (np.broadcast_to(np.asarray(v, dtype=np.float64), (3,)) for v in (kp, ki, kd))
    return kp, ki, kd


def _error_start(d: int, lagged_state: bool = False) -> np.ndarray:
    """Return y_0 (3, d) in the error coordinates for the step from rest.

    e = r - q0, qd = int e = 0, and the derivative's memory (filter state or previous error)
    at e(0), so no derivative kick.
    """
    y0 = np.zeros((3, d))
    y0[:, 0] = _TARGET
    if lagged_state:
        y0[:, 3] = _TARGET
    return y0


def _ode45_like(kp, ki, kd, seconds: float) -> tuple[float, int]:
    """IAE by the trapezoid rule over the steps of a Simulink-default ode45 run."""
    from scipy.integrate import solve_ivp

    kp, ki, kd = _per_joint(kp, ki, kd)

    def rhs(t, x):
        # Exact feedback linearization: qdd = chi = Kp e + Ki int(e) - Kd qd for a step.
        e = _TARGET - x[:3]
        return np.concatenate([x[3:6], kp * e + ki * x[6:] - kd * x[3:6], e])

    sol = solve_ivp(rhs, (0.0, seconds), np.zeros(9), method="RK45", rtol=1e-3, atol=1e-6, max_step=seconds / 50)
    ae = np.abs(_TARGET[:, None] - sol.y[:3]).sum(axis=0)
    return _trapezoid(ae, sol.t), int(sol.t.size)


def _linear_reference(kp, ki, kd, seconds: float = 5.0, dt: float = 1e-3) -> float:
    """IAE of the linear closed loop from its exact solution, sampled every dt (trapezoid rule).

    Per joint, in (e, qd, int e): e' = -qd, qd' = chi = Kp e + Ki int e - Kd qd, (int e)' = e.
    """
    kp, ki, kd = _per_joint(kp, ki, kd)
    a = np.zeros((3, 3, 3))
    a[:, 0, 1] = -1.0
    a[:, 1, 0], a[:, 1, 1], a[:, 1, 2] = kp, -kd, ki
    a[:, 2, 0] = 1.0
    y = _exact_orbit(a, _error_start(3), seconds, dt)
    t = np.arange(y.shape[0]) * dt
    t[-1] = seconds
    return _trapezoid(np.abs(y[:, :, 0]).sum(axis=1), t)


def _torques(q: np.ndarray, qd: np.ndarray, chi: np.ndarray) -> np.ndarray:
    """tau_k = M(q_k) chi_k + h(q_k, qd_k) of the thesis model for rows k (n, 3).

    M and h come from one batched model call; each product is the same 2-D @ 1-D
    ``M_k @ chi_k`` as a per-sample loop would take, so the numbers are the same bit for bit.
    """
    model = ThesisModel()
    M = model.inertia(q)
    return np.stack([M[k] @ chi[k] for k in range(len(chi))]) + model.bias(q, qd)


def _backward_difference(kp, ki, kd, h: float, seconds: float = 5.0, torque: bool = False, lagged: bool = True):
    """Explicit Euler at step h with chi's derivative term Kd (e_k - e_{k-1}) / h.

    With ``lagged=False`` the derivative term is the exact -Kd qd_k (Euler alone). Per joint the
    step is linear, y_(k+1) = M_h y_k in (e, qd, int e, e_(k-1)): e_(k+1) = e_k - h qd_k,
    qd_(k+1) = qd_k + h chi_k, (int e)_(k+1) = (int e)_k + h e_k, starting from e_(-1) = e_0;
    the samples are powers of M_h (:func:`_orbit`).
    """
    kp, ki, kd = _per_joint(kp, ki, kd)
    n = int(round(seconds / h))
    d = 4 if lagged else 3
    m = np.zeros((3, d, d))
    m[:, 0, 0], m[:, 0, 1] = 1.0, -h
    m[:, 1, 1], m[:, 1, 2] = 1.0, h * ki
    m[:, 2, 0], m[:, 2, 2] = h, 1.0
    if lagged:  # h chi = h Kp e + h Ki int e + Kd (e - e_prev)
        m[:, 1, 0], m[:, 1, 3] = h * kp + kd, -kd
        m[:, 3, 0] = 1.0
    else:  # h chi = h Kp e + h Ki int e - h Kd qd
        m[:, 1, 0], m[:, 1, 1] = h * kp, 1.0 - h * kd
    y = _orbit(m, _error_start(d, lagged), n)
    e = y[:, :, 0]
    ae = np.abs(e).sum(axis=1)
    iae = h * float(ae.sum() - 0.5 * (ae[0] + ae[-1]))
    if not torque:
        return iae
    chi = kp * e + ki * y[:, :, 2] + (kd * (e - y[:, :, 3]) / h if lagged else -kd * y[:, :, 1])
    return iae, _torques(_TARGET - e, y[:, :, 1], chi)


def _filtered_derivative(kp, ki, kd, n_filter: float, seconds: float = 5.0, dt: float = 1e-3, torque: bool = False):
    """IAE of the exact linear loop with the derivative Kd N s / (s + N) of e (trapezoid on a dt grid).

    The filter state starts at e(0), so the derivative term is 0 at t = 0 (no derivative
    kick) and chi(0) = Kp e(0), as the printed chi(0) requires. Per joint, in
    (e, qd, int e, x_f) with the derivative d = N (e - x_f): e' = -qd,
    qd' = chi = Kp e + Ki int e + Kd d, (int e)' = e, x_f' = d; the exact solution, sampled.
    """
    kp, ki, kd = _per_joint(kp, ki, kd)
    a = np.zeros((3, 4, 4))
    a[:, 0, 1] = -1.0
    a[:, 1, 0], a[:, 1, 2], a[:, 1, 3] = kp + kd * n_filter, ki, -kd * n_filter
    a[:, 2, 0] = 1.0
    a[:, 3, 0], a[:, 3, 3] = n_filter, -n_filter
    y = _exact_orbit(a, _error_start(4, True), seconds, dt)
    t = np.arange(y.shape[0]) * dt
    e = y[:, :, 0]
    iae = _trapezoid(np.abs(e).sum(axis=1), t)
    if not torque:
        return iae
    chi = kp * e + ki * y[:, :, 2] + kd * n_filter * (e - y[:, :, 3])
    return iae, _torques(_TARGET - e, y[:, :, 1], chi)


def thesis_gap(tuned: dict[str, Any] | None = None) -> dict[str, Any]:
    """Compute the numbers behind the report's "why not 0.5607" section (see the module doc).

    Parameters
    ----------
    tuned
        Optional ``{"kp", "ki", "kd"}`` of a tuned controller, evaluated on the thesis step
        for comparison.
    """
    from scipy.optimize import brentq, minimize_scalar

    kp, ki, kd = THESIS_PID_GAINS["kp"], THESIS_PID_GAINS["ki"], THESIS_PID_GAINS["kd"]
    out: dict[str, Any] = {"printed": PRINTED_FITNESS}
    with _one_thread():
        long_run = simulate(PIDController(kp, ki, kd), seconds=max(HORIZONS), dt=1e-3)
        cumulative = _cumulative_iae(long_run)
        out["horizon"] = {f"{T:g}": _iae_at(cumulative, T) for T in HORIZONS}
        out["horizon_for_printed"] = float(
            brentq(lambda T: _iae_at(cumulative, T) - PRINTED_FITNESS, 0.3, 1.0, xtol=1e-4)
        )
        # The same run over 5 s; dt = 1 ms is that run, 10 ms and 0.1 ms are runs of their own.
        out["dt"] = {
            "0.01": _iae(kp, ki, kd, dt=1e-2),
            "0.001": out["horizon"]["5"],
            "0.0001": _iae(kp, ki, kd, dt=1e-4),
        }
        res = minimize_scalar(
            lambda d: _iae((60.0,) * 3, (0.0,) * 3, (d,) * 3),
            bounds=(5.0, 15.0),
            method="bounded",
            options={"xatol": 1e-4},
        )
        best = {"kp": 60.0, "ki": 0.0, "kd": float(res.x), "iae": float(res.fun)}
        kp_needed = 60.0 * (best["iae"] / PRINTED_FITNESS) ** 2
        kd_needed = best["kd"] * math.sqrt(kp_needed / 60.0)
        iae_needed = _iae((kp_needed,) * 3, (0.0,) * 3, (kd_needed,) * 3)
        if tuned is not None:
            tuned_run = simulate(PIDController(tuned["kp"], tuned["ki"], tuned["kd"]), seconds=10.0, dt=1e-3)
            tuned_cumulative = _cumulative_iae(tuned_run)
            out_tuned = {f"{T:g}": _iae_at(tuned_cumulative, T) for T in (1.0, 5.0, 10.0)}
    out["linear_reference"] = _linear_reference(kp, ki, kd)

    n5 = int(round(5.0 / 1e-3)) + 1  # the samples of the 5 s run
    t, tau = long_run.t[:n5], long_run.tau[:n5]
    ae = np.abs(long_run.error[:n5]).sum(axis=1)
    out["logging"] = {}
    for h in (0.001, 0.01, 0.05, 0.1, 0.2):
        every = int(round(h / 1e-3))
        out["logging"][f"{h:g}"] = _trapezoid(ae[::every], t[::every])
    out["saturated_fraction"] = float(
        np.mean(np.any(np.abs(long_run.tau_command[:n5]) > long_run.torque_limit, axis=1))
    )
    out["ode45"] = {}
    for T in (5.0, 10.0):
        value, steps = _ode45_like(kp, ki, kd, T)
        out["ode45"][f"{T:g}"] = {"iae": value, "steps": steps}

    out["bound_optimum"] = best
    out["kp_needed"] = {"kp": kp_needed, "kd": kd_needed, "iae": iae_needed}

    out["euler_only"] = {f"{h:g}": _backward_difference(kp, ki, kd, h, lagged=False) for h in (0.01, 0.02)}
    out["backward_difference"] = {f"{h:g}": _backward_difference(kp, ki, kd, h) for h in (0.001, 0.005, 0.01, 0.02)}
    h_match = float(brentq(lambda h: _backward_difference(kp, ki, kd, h) - PRINTED_FITNESS, 0.002, 0.03, xtol=1e-5))
    iae_match, taus = _backward_difference(kp, ki, kd, h_match, torque=True)
    out["backward_difference_match"] = {
        "h": h_match,
        "iae": iae_match,
        "torque_peak": [float(taus[np.argmax(np.abs(taus[:, j])), j]) for j in range(3)],
        "torque_amplitude": (taus.max(axis=0) - taus.min(axis=0)).tolist(),
    }
    lag = derivative_lag_peaks()
    out["filtered_derivative"] = {
        "n_default": 100.0,
        "iae_default": _filtered_derivative(kp, ki, kd, 100.0),
        "n_match": lag["n_match"],
        "tau_match": 1.0 / lag["n_match"],
        "iae_match": lag["iae"],
        "torque_peak": lag["torque_peak"],
    }
    out["ours_torque_peak"] = [float(tau[np.argmax(np.abs(tau[:, j])), j]) for j in range(3)]
    out["ours_torque_amplitude"] = (tau.max(axis=0) - tau.min(axis=0)).tolist()
    if tuned is not None:
        out["tuned"] = out_tuned
    return out


def derivative_lag_peaks() -> dict[str, Any]:
    """Find the filtered-derivative N at which the Table 5.1 gains reach the printed 0.5607, and its torque peaks."""
    from scipy.optimize import brentq

    kp, ki, kd = (np.asarray(THESIS_PID_GAINS[k]) for k in ("kp", "ki", "kd"))
    n_match = float(brentq(lambda nf: _filtered_derivative(kp, ki, kd, nf) - PRINTED_FITNESS, 20.0, 500.0, xtol=1e-4))
    iae, taus = _filtered_derivative(kp, ki, kd, n_match, torque=True)
    return {
        "n_match": n_match,
        "iae": iae,
        "torque_peak": [float(taus[np.argmax(np.abs(taus[:, j])), j]) for j in range(3)],
    }


def second_order_step(t, xi: float, omega0: float) -> np.ndarray:
    """Return the unit step response of omega0^2 / (s^2 + 2 xi omega0 s + omega0^2), 0 < xi < 1."""
    t = np.asarray(t, dtype=np.float64)
    s = math.sqrt(1.0 - xi * xi)
    wd = omega0 * s
    return 1.0 - np.exp(-xi * omega0 * t) * (np.cos(wd * t) + xi / s * np.sin(wd * t))


def _rise(xi: float, omega0: float) -> float:
    from scipy.optimize import brentq

    f = lambda t, lvl: float(second_order_step(t, xi, omega0)) - lvl  # noqa: E731
    t_hi = 10.0 / omega0
    return brentq(f, 1e-9, t_hi, args=(0.9,), xtol=1e-12) - brentq(f, 1e-9, t_hi, args=(0.1,), xtol=1e-12)


def _settling(xi: float, omega0: float, band: float = 0.02) -> float:
    """Last time |y - 1| = band (the 2 % settling time of the continuous response)."""
    from scipy.optimize import brentq

    t = np.linspace(0.0, 20.0 / (xi * omega0), 200001)
    out = np.nonzero(np.abs(second_order_step(t, xi, omega0) - 1.0) > band)[0]
    k = int(out[-1])
    g = lambda s: abs(float(second_order_step(s, xi, omega0)) - 1.0) - band  # noqa: E731
    return float(brentq(g, t[k], t[k + 1], xtol=1e-12))


def xi_for_overshoot(overshoot_percent: float) -> float:
    """Return the damping ratio whose second-order step overshoots by ``overshoot_percent``."""
    lg = math.log(overshoot_percent / 100.0)
    return -lg / math.sqrt(math.pi**2 + lg * lg)


def mpc_printed_check(
    omega0: float = 7.5,
    xi: float = 0.74,
    printed_overshoot: float = 0.275,
    printed_rise: float = 0.3168,
    printed_settling: float = 0.5161,
) -> dict[str, Any]:
    """Test whether Tables 5.3-5.5's MPC figures can come from the xi = 0.74, omega0 = 7.5 loop.

    Returns the exact loop's overshoot, rise and settling times; the interval over which
    its response exceeds ``1 + printed_overshoot / 100`` (a logging grid finer than that
    interval cannot miss the excess); the damping ratio the printed overshoot needs and
    that loop's rise and settling times at the same omega0; and the omega0 at which that
    damping ratio gives the printed rise time, with its settling time.
    """
    from scipy.optimize import brentq

    level = 1.0 + printed_overshoot / 100.0
    t_peak = math.pi / (omega0 * math.sqrt(1.0 - xi * xi))
    f = lambda t: float(second_order_step(t, xi, omega0)) - level  # noqa: E731
    above = (brentq(f, 1e-6, t_peak, xtol=1e-12), brentq(f, t_peak, 10.0 * t_peak, xtol=1e-12))
    xi_p = xi_for_overshoot(printed_overshoot)
    rise_p = _rise(xi_p, omega0)
    omega_match = omega0 * rise_p / printed_rise  # rise time scales as 1/omega0 at fixed xi
    return {
        "omega0": omega0,
        "xi": xi,
        "overshoot": 100.0 * math.exp(-math.pi * xi / math.sqrt(1.0 - xi * xi)),
        "rise_time": _rise(xi, omega0),
        "settling_time": _settling(xi, omega0),
        "peak_time": t_peak,
        "above_printed_level": [float(above[0]), float(above[1])],
        "xi_for_printed_overshoot": xi_p,
        "rise_time_at_that_xi": rise_p,
        "settling_time_at_that_xi": _settling(xi_p, omega0),
        "omega0_matching_printed_rise": omega_match,
        "settling_time_at_matching_omega0": _settling(xi_p, omega_match),
        "printed": {"overshoot": printed_overshoot, "rise_time": printed_rise, "settling_time": printed_settling},
    }


def pid_settling_without_integral() -> dict[str, Any]:
    """PIDGA step metrics (thesis model, thesis step) with the Table 5.1 Ki and with Ki = 0."""
    kp, ki, kd = THESIS_PID_GAINS["kp"], THESIS_PID_GAINS["ki"], THESIS_PID_GAINS["kd"]
    documents = {
        label: compute_metrics(run_experiment(PIDController(kp, gains_ki, kd), "step"))
        for label, gains_ki in (("with_ki", ki), ("ki_zero", (0.0, 0.0, 0.0)))
    }
    return {
        label: {k: [j[k] for j in documents[label]["joints"]] for k in ("settling_time", "overshoot", "rise_time")}
        for label in ("with_ki", "ki_zero")
    }
