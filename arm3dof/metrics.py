"""Performance metrics of one simulated run, as the thesis reports them (chapter 5).

:func:`compute_metrics` returns the document that ``arm3dof simulate --json`` prints::

    {
      "joints": [{"rise_time", "settling_time", "overshoot", "peak", "steady_state_error",
                  "peak_time", "undershoot"} x 3],
      "iae", "ise", "itae",
      "torque": {"start", "min", "max", "peak", "amplitude", "rms"}   (each a list of 3),
      "chi_start", "final_error", "max_abs_error"                    (each a list of 3),
      "saturated_fraction", "time_at_limit_fraction", "diverged",
      "qp_failures"                       (only for a controller that reports them, e.g. cmpc)
    }

Step metrics follow MATLAB ``stepinfo`` (which the thesis used), computed by
:func:`control.step_info` of python-control on the response relative to its initial value:

* rise time: from 10 % to 90 % of the step (first samples at or beyond each level) [s];
* settling time: first sample after the last one outside a band of 2 % of the step around
  the final value [s];
* overshoot: peak excursion beyond the final value, in % of the step;
* peak: the joint angle farthest from the initial angle, signed [rad] (MATLAB's ``Peak``
  is its absolute value; the two agree for a positive step from 0);
* steady-state error: r(T) - q(T) [rad].

The final value is the *commanded* one, r(T), not the last sample (MATLAB's default when
no ``yfinal`` is given): a response that ends outside the 2 % band, or never reaches 90 %
of the step, has NaN settling (and rise) time, and a run whose reference is not a constant
step (ramp, sine) has NaN rise time, settling time and overshoot. The JSON writer turns
NaN into ``null``.

IAE, ISE, ITAE are trapezoid integrals over the run of sum_j |e_j|, sum_j e_j^2 and
t sum_j |e_j| (eq. 4.31; the thesis's GA fitness is the IAE), with e = r - q; they equal
:class:`arm3dof.simulation.BatchResult`'s ``iae``, ``ise``, ``itae`` of the same run.
Torque statistics are of the *applied* (saturated) torque. Two shares of the samples
measure the limit, as fractions in [0, 1] (commands print them as percentages):

* ``saturated_fraction``: any *commanded* |tau_i| exceeds the limit (the plant clips it);
* ``time_at_limit_fraction``: any *applied* |tau_i| is at the limit, i.e.
  ``|tau_i| >= limit * (1 - AT_LIMIT_RTOL)`` with ``AT_LIMIT_RTOL = 1e-6`` (40 uN m at
  40 N m). A bang-bang law commanding exactly +-limit is at the limit all the time while
  its commanded excess is 0; a law that saturates is at the limit whenever it exceeds it.
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from arm3dof.simulation import SimulationResult

__all__ = [
    "AT_LIMIT_RTOL",
    "JOINT_KEYS",
    "TORQUE_KEYS",
    "compute_metrics",
    "is_step",
    "step_metrics",
    "torque_metrics",
]

#: per-joint keys of the ``joints`` entries that ``simulate --json`` promises
JOINT_KEYS = ("rise_time", "settling_time", "overshoot", "peak", "steady_state_error")
#: keys of the ``torque`` entry (each a list of three values, one per joint)
TORQUE_KEYS = ("start", "min", "max", "peak", "amplitude", "rms")

#: relative tolerance of ``time_at_limit_fraction``: |tau_i| >= limit * (1 - AT_LIMIT_RTOL) is at the limit
AT_LIMIT_RTOL = 1e-6

_NAN = float("nan")


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def step_metrics(
    t: np.ndarray,
    y: np.ndarray,
    final: float,
    *,
    initial: float | None = None,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> dict[str, float]:
    """MATLAB ``stepinfo`` metrics of one response ``y(t)`` stepping to ``final``.

    Parameters
    ----------
    t, y
        Sample times [s] and response, 1-D arrays of equal length.
    final
        The commanded final value (``yfinal``).
    initial
        The value the step starts from (``yinit``); default ``y[0]``.
    settling_threshold, rise_limits
        As ``SettlingTimeThreshold`` and ``RiseTimeLimits`` of :func:`control.step_info`.

    Returns
    -------
    dict
        ``rise_time``, ``settling_time`` [s], ``overshoot``, ``undershoot`` [% of the
        step], ``peak`` (signed value of y farthest from ``initial``), ``peak_time`` [s]
        and ``steady_state_error`` (final - y[-1]). NaN where undefined: a zero step, a
        non-finite response, a response that never reaches the upper rise limit (rise
        time) or that ends outside the settling band (settling time).
    """
    import control

    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.ndim != 1 or y.shape != t.shape or t.size < 2:
        raise ValueError(f"t and y must be 1-D arrays of the same length >= 2, got {t.shape} and {y.shape}")
    y0 = float(y[0]) if initial is None else float(initial)
    final = float(final)
    out = {
        "rise_time": _NAN,
        "settling_time": _NAN,
        "overshoot": _NAN,
        "undershoot": _NAN,
        "peak": _NAN,
        "peak_time": _NAN,
        "steady_state_error": final - float(y[-1]),
    }
    if not np.all(np.isfinite(y)):
        return out
    dev = y - y0
    k_peak = int(np.argmax(np.abs(dev)))
    out["peak"] = float(y[k_peak])
    out["peak_time"] = float(t[k_peak])
    step = final - y0
    if not math.isfinite(step) or step == 0.0:
        return out
    reaches = np.sign(step) * (dev - rise_limits[1] * step) >= 0
    if not reaches.any():
        # control.step_info indexes the first sample beyond the upper rise limit and fails
        # when there is none. Such a response has no rise time, has not settled, and cannot
        # have overshot.
        low = float(np.min(np.sign(step) * dev))
        out["overshoot"] = 0.0
        out["undershoot"] = -100.0 * low / abs(step) if low < 0 else 0.0
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        info = control.step_info(
            dev, t, yfinal=step, SettlingTimeThreshold=settling_threshold, RiseTimeLimits=rise_limits
        )
    for key, name in (
        ("rise_time", "RiseTime"),
        ("settling_time", "SettlingTime"),
        ("overshoot", "Overshoot"),
        ("undershoot", "Undershoot"),
    ):
        out[key] = float(info[name])
    return out


def is_step(reference: np.ndarray) -> bool:
    """Tell whether every joint's reference is constant over the run (a step at t = 0)."""
    reference = np.asarray(reference)
    return bool(np.all(reference == reference[0]))


def torque_metrics(tau: np.ndarray) -> dict[str, list[float]]:
    """Per-joint statistics of a torque history ``tau`` (n + 1, 3) [N m].

    ``start`` tau(0); ``min``, ``max``; ``peak`` the signed value of largest magnitude;
    ``amplitude`` max - min (the thesis's Tables 5.6-5.8); ``rms``.
    """
    tau = np.asarray(tau, dtype=np.float64)
    finite = np.all(np.isfinite(tau), axis=1)
    good = tau[finite] if finite.any() else np.full((1, 3), np.nan)
    k = np.argmax(np.abs(good), axis=0)
    tmin, tmax = good.min(axis=0), good.max(axis=0)
    return {
        "start": tau[0].tolist(),
        "min": tmin.tolist(),
        "max": tmax.tolist(),
        "peak": good[k, np.arange(3)].tolist(),
        "amplitude": (tmax - tmin).tolist(),
        "rms": np.sqrt(np.mean(good**2, axis=0)).tolist(),
    }


def compute_metrics(result: SimulationResult) -> dict[str, Any]:
    """Compute the metrics of one run, as ``arm3dof simulate --json`` prints them (see module doc).

    Parameters
    ----------
    result
        A :class:`~arm3dof.simulation.SimulationResult` (from :func:`arm3dof.simulate` or
        :func:`arm3dof.experiments.run_experiment`).

    Returns
    -------
    dict
        Plain Python floats and lists (NaN where undefined; ``inf`` integrals for a
        diverged run).

    Examples
    --------
    >>> from arm3dof.control import MPCController
    >>> from arm3dof.experiments import run_experiment
    >>> m = compute_metrics(run_experiment(MPCController(7.5, 0.74), "step"))
    >>> round(m["torque"]["start"][0], 4)
    22.3378
    """
    t = np.asarray(result.t, dtype=np.float64)
    q = np.asarray(result.q, dtype=np.float64)
    ref = np.asarray(result.reference, dtype=np.float64)
    e = ref - q
    step = is_step(ref[np.all(np.isfinite(ref), axis=1)]) if np.isfinite(ref[0]).all() else False
    joints = []
    for j in range(3):
        m = step_metrics(t, q[:, j], ref[-1, j], initial=q[0, j])
        if not step:
            m["rise_time"] = m["settling_time"] = m["overshoot"] = m["undershoot"] = _NAN
        joints.append({key: m[key] for key in (*JOINT_KEYS, "peak_time", "undershoot")})

    if result.diverged or not np.all(np.isfinite(e)):
        iae = ise = itae = math.inf
    else:
        ae = np.abs(e).sum(axis=1)
        iae = _trapezoid(ae, t)
        ise = _trapezoid((e**2).sum(axis=1), t)
        itae = _trapezoid(t * ae, t)

    limit = float(result.torque_limit)
    cmd = np.asarray(result.tau_command, dtype=np.float64)
    saturated = np.any(np.abs(cmd) > limit, axis=1)
    at_limit = np.any(np.abs(np.asarray(result.tau, dtype=np.float64)) >= limit * (1 - AT_LIMIT_RTOL), axis=1)
    doc = {
        "joints": joints,
        "iae": iae,
        "ise": ise,
        "itae": itae,
        "torque": torque_metrics(result.tau),
        "chi_start": np.asarray(result.chi[0], dtype=np.float64).tolist(),
        "saturated_fraction": float(np.count_nonzero(saturated)) / len(t),
        "time_at_limit_fraction": float(np.count_nonzero(at_limit)) / len(t),
        "final_error": e[-1].tolist(),
        "max_abs_error": np.nanmax(np.abs(e), axis=0).tolist() if np.isfinite(e).any() else [_NAN] * 3,
        "torque_limit": limit,
        "diverged": bool(result.diverged),
    }
    if "qp_failures" in result.info:  # an online-optimising controller (ConstrainedMPC): unsolved QPs
        doc["qp_failures"] = int(result.info["qp_failures"])
    return doc
