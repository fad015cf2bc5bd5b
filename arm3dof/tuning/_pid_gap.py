"""Why the thesis's PIDGA fitness 0.5607 (section 4.4) is not reached on its own equations.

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
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from arm3dof.control import THESIS_PID_GAINS, PIDController
from arm3dof.model.dynamics import ThesisModel
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.simulation import simulate, simulate_batch

__all__ = ["PRINTED_FITNESS", "thesis_gap"]

#: Section 4.4: "Fitness value 0.5607"
PRINTED_FITNESS = 0.5607

_TARGET = np.asarray(THESIS_TARGET)


def _iae(kp, ki, kd, seconds: float = 5.0, dt: float = 1e-3) -> float:
    return float(simulate_batch([PIDController(kp, ki, kd)], seconds=seconds, dt=dt).iae[0])


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _linear_rhs(kp, ki, kd):
    # Exact feedback linearization: qdd = chi = Kp e + Ki int(e) - Kd qd for a step.
    def rhs(t, x):
        e = _TARGET - x[:3]
        return np.concatenate([x[3:6], kp * e + ki * x[6:] - kd * x[3:6], e])

    return rhs


def _ode45_like(kp, ki, kd, seconds: float) -> tuple[float, int]:
    """IAE by the trapezoid rule over the steps of a Simulink-default ode45 run."""
    from scipy.integrate import solve_ivp

    sol = solve_ivp(
        _linear_rhs(kp, ki, kd), (0.0, seconds), np.zeros(9), method="RK45", rtol=1e-3, atol=1e-6, max_step=seconds / 50
    )
    ae = np.abs(_TARGET[:, None] - sol.y[:3]).sum(axis=0)
    return _trapezoid(ae, sol.t), int(sol.t.size)


def _linear_reference(kp, ki, kd, seconds: float = 5.0, dt: float = 1e-3) -> float:
    """IAE of the linear closed loop by a tight DOP853 run, sampled every dt."""
    from scipy.integrate import solve_ivp

    n = int(round(seconds / dt))
    t = np.arange(n + 1) * dt
    t[-1] = seconds
    sol = solve_ivp(
        _linear_rhs(kp, ki, kd), (0.0, seconds), np.zeros(9), method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t
    )
    return _trapezoid(np.abs(_TARGET[:, None] - sol.y[:3]).sum(axis=0), sol.t)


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

    With ``lagged=False`` the derivative term is the exact -Kd qd_k (Euler alone).
    """
    kp, ki, kd = (np.asarray(v, dtype=np.float64) for v in (kp, ki, kd))
    n = int(round(seconds / h))
    q = np.zeros(3)
    qd = np.zeros(3)
    z = np.zeros(3)
    e_prev = _TARGET.copy()
    ae = np.empty(n + 1)
    states = []
    for k in range(n + 1):
        e = _TARGET - q
        ae[k] = np.abs(e).sum()
        chi = kp * e + ki * z + (kd * (e - e_prev) / h if lagged else -kd * qd)
        e_prev = e
        if torque:
            states.append((q, qd, chi))
        q, qd, z = q + h * qd, qd + h * chi, z + h * e
    iae = h * float(ae.sum() - 0.5 * (ae[0] + ae[-1]))
    if not torque:
        return iae
    qs, qds, chis = (np.array(v) for v in zip(*states))
    return iae, _torques(qs, qds, chis)


def _filtered_derivative(kp, ki, kd, n_filter: float, seconds: float = 5.0, dt: float = 1e-3, torque: bool = False):
    """IAE of the exact linear loop with the derivative Kd N s / (s + N) of e (trapezoid on a dt grid).

    The filter state starts at e(0), so the derivative term is 0 at t = 0 (no derivative
    kick) and chi(0) = Kp e(0), as the printed chi(0) requires.
    """
    from scipy.integrate import solve_ivp

    kp, ki, kd = (np.asarray(v, dtype=np.float64) for v in (kp, ki, kd))

    def rhs(t, x):
        e = _TARGET - x[:3]
        d = n_filter * (e - x[9:])
        return np.concatenate([x[3:6], kp * e + ki * x[6:9] + kd * d, e, d])

    n = int(round(seconds / dt))
    t = np.arange(n + 1) * dt
    x0 = np.concatenate([np.zeros(9), _TARGET])
    sol = solve_ivp(rhs, (0.0, t[-1]), x0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=t)
    iae = _trapezoid(np.abs(_TARGET[:, None] - sol.y[:3]).sum(axis=0), sol.t)
    if not torque:
        return iae
    x = np.ascontiguousarray(sol.y.T)
    e = _TARGET - x[:, :3]
    chi = kp * e + ki * x[:, 6:9] + kd * n_filter * (e - x[:, 9:])  # elementwise: the same numbers as row by row
    return iae, _torques(x[:, :3], x[:, 3:6], chi)


def thesis_gap(tuned: dict[str, Any] | None = None) -> dict[str, Any]:
    """The numbers behind the report's "why not 0.5607" section (see the module doc).

    Parameters
    ----------
    tuned
        Optional ``{"kp", "ki", "kd"}`` of a tuned controller, evaluated on the thesis step
        for comparison.
    """
    from scipy.optimize import brentq, minimize_scalar

    kp, ki, kd = (np.asarray(THESIS_PID_GAINS[k]) for k in ("kp", "ki", "kd"))
    out: dict[str, Any] = {"printed": PRINTED_FITNESS}
    horizons = (0.5, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0)
    out["horizon"] = {f"{T:g}": _iae(kp, ki, kd, seconds=T) for T in horizons}
    out["horizon_for_printed"] = float(
        brentq(lambda T: _iae(kp, ki, kd, seconds=T) - PRINTED_FITNESS, 0.3, 1.0, xtol=1e-4)
    )
    out["dt"] = {f"{dt:g}": _iae(kp, ki, kd, dt=dt) for dt in (1e-2, 1e-3, 1e-4)}
    out["linear_reference"] = _linear_reference(kp, ki, kd)

    run = simulate(PIDController(kp, ki, kd), seconds=5.0, dt=1e-3)
    ae = np.abs(run.error).sum(axis=1)
    out["logging"] = {}
    for h in (0.001, 0.01, 0.05, 0.1, 0.2):
        every = int(round(h / 1e-3))
        out["logging"][f"{h:g}"] = _trapezoid(ae[::every], run.t[::every])
    out["saturated_fraction"] = float(np.mean(np.any(np.abs(run.tau_command) > run.torque_limit, axis=1)))
    out["ode45"] = {}
    for T in (5.0, 10.0):
        value, steps = _ode45_like(kp, ki, kd, T)
        out["ode45"][f"{T:g}"] = {"iae": value, "steps": steps}

    res = minimize_scalar(
        lambda d: _iae((60.0,) * 3, (0.0,) * 3, (d,) * 3), bounds=(5.0, 15.0), method="bounded", options={"xatol": 1e-4}
    )
    best = {"kp": 60.0, "ki": 0.0, "kd": float(res.x), "iae": float(res.fun)}
    out["bound_optimum"] = best
    kp_needed = 60.0 * (best["iae"] / PRINTED_FITNESS) ** 2
    kd_needed = best["kd"] * math.sqrt(kp_needed / 60.0)
    out["kp_needed"] = {"kp": kp_needed, "kd": kd_needed, "iae": _iae((kp_needed,) * 3, (0.0,) * 3, (kd_needed,) * 3)}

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
    n_match = float(brentq(lambda nf: _filtered_derivative(kp, ki, kd, nf) - PRINTED_FITNESS, 20.0, 500.0, xtol=1e-4))
    iae_n, taus_n = _filtered_derivative(kp, ki, kd, n_match, torque=True)
    out["filtered_derivative"] = {
        "n_default": 100.0,
        "iae_default": _filtered_derivative(kp, ki, kd, 100.0),
        "n_match": n_match,
        "tau_match": 1.0 / n_match,
        "iae_match": iae_n,
        "torque_peak": [float(taus_n[np.argmax(np.abs(taus_n[:, j])), j]) for j in range(3)],
    }
    out["ours_torque_peak"] = [float(run.tau[np.argmax(np.abs(run.tau[:, j])), j]) for j in range(3)]
    out["ours_torque_amplitude"] = (run.tau.max(axis=0) - run.tau.min(axis=0)).tolist()
    if tuned is not None:
        out["tuned"] = {f"{T:g}": _iae(tuned["kp"], tuned["ki"], tuned["kd"], seconds=T) for T in (1.0, 5.0, 10.0)}
    return out


def derivative_lag_peaks() -> dict[str, Any]:
    """The filtered-derivative N at which the Table 5.1 gains reach the printed 0.5607, and its torque peaks."""
    from scipy.optimize import brentq

    kp, ki, kd = (np.asarray(THESIS_PID_GAINS[k]) for k in ("kp", "ki", "kd"))
    n_match = float(brentq(lambda nf: _filtered_derivative(kp, ki, kd, nf) - PRINTED_FITNESS, 20.0, 500.0, xtol=1e-4))
    iae, taus = _filtered_derivative(kp, ki, kd, n_match, torque=True)
    return {
        "n_match": n_match,
        "iae": iae,
        "torque_peak": [float(taus[np.argmax(np.abs(taus[:, j])), j]) for j in range(3)],
    }
