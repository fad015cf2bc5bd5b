"""Checks of the thesis's printed step figures against the closed loops its equations give.

Under exact feedback linearization each joint of the MPC law is the second-order loop
alpha / (s^2 + beta s + alpha), alpha = omega0^2, beta = 2 xi omega0, whose unit step
response is known in closed form,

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
from typing import Any

import numpy as np

__all__ = ["mpc_printed_check", "pid_settling_without_integral", "second_order_step"]


def second_order_step(t, xi: float, omega0: float) -> np.ndarray:
    """Unit step response of omega0^2 / (s^2 + 2 xi omega0 s + omega0^2), 0 < xi < 1."""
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
    """The damping ratio whose second-order step overshoots by ``overshoot_percent``."""
    lg = math.log(overshoot_percent / 100.0)
    return -lg / math.sqrt(math.pi**2 + lg * lg)


def mpc_printed_check(
    omega0: float = 7.5,
    xi: float = 0.74,
    printed_overshoot: float = 0.275,
    printed_rise: float = 0.3168,
    printed_settling: float = 0.5161,
) -> dict[str, Any]:
    """Can Tables 5.3-5.5's MPC figures come from the xi = 0.74, omega0 = 7.5 loop?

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
    from arm3dof.control import THESIS_PID_GAINS, PIDController
    from arm3dof.experiments import run_experiment
    from arm3dof.metrics import compute_metrics

    kp, ki, kd = (tuple(THESIS_PID_GAINS[k]) for k in ("kp", "ki", "kd"))
    documents = {
        label: compute_metrics(run_experiment(PIDController(kp, gains_ki, kd), "step"))
        for label, gains_ki in (("with_ki", ki), ("ki_zero", (0.0, 0.0, 0.0)))
    }
    return {
        label: {k: [j[k] for j in documents[label]["joints"]] for k in ("settling_time", "overshoot", "rise_time")}
        for label in ("with_ki", "ki_zero")
    }
