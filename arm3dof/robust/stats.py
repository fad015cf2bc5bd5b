"""Uncertainty of the robustness figures, computed by SciPy: pass-rate intervals, spread across seeds, IQM.

Method
------
1. **A pass rate** k / n over n independent plants is a binomial proportion. Its interval is
   the exact Clopper-Pearson one (Clopper & Pearson 1934), from
   ``scipy.stats.binomtest(k, n).proportion_ci(method="exact")``: the set of p for which
   neither tail of Binomial(n, p) beyond k has probability below (1 - confidence) / 2. It
   never undercovers, and it is the interval to quote for rates near 0 or 1 (a normal
   approximation gives a bound above 100 % for 998/1000).
2. **Across seeds** (GA runs, RL trainings) there are too few values for an interval on a
   mean: :func:`seed_spread` gives the median and the range, which say what a rerun with
   another seed may give.
3. **RL's interquartile mean** (IQM, the mean of the middle 50 %, Agarwal et al. 2021,
   *Deep RL at the edge of the statistical precipice*): ``scipy.stats.trim_mean(x, 0.25)``,
   with a percentile bootstrap interval (``scipy.stats.bootstrap``) drawn from an explicit
   seed. The percentile method is used rather than BCa because BCa's jackknife is
   degenerate for the 3-10 values a seed study has (it returns NaN when the values agree).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = [
    "CONFIDENCE",
    "IQM_RESAMPLES",
    "interquartile_mean",
    "iqm_interval",
    "pass_rate_interval",
    "seed_spread",
    "with_pass_rate_intervals",
]

CONFIDENCE = 0.95  #: confidence level of every interval
IQM_RESAMPLES = 10_000  #: bootstrap resamples of :func:`iqm_interval`


def _check_confidence(confidence: float) -> float:
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float, np.floating)):
        raise ValueError(f"confidence must be a number in (0, 1), got {confidence!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return float(confidence)


def pass_rate_interval(passed: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Return the exact (Clopper-Pearson) interval of a pass rate of ``passed`` out of ``n``.

    Parameters
    ----------
    passed
        Plants that met the specification, 0 <= passed <= n.
    n
        Plants evaluated, >= 1.
    confidence
        Two-sided confidence level, in (0, 1).

    Returns
    -------
    tuple of float
        ``(low, high)``, with low = 0 when passed = 0 and high = 1 when passed = n.
    """
    from scipy.stats import binomtest

    for name, value in (("passed", passed), ("n", n)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{name} must be an integer, got {value!r}")
    if n < 1 or not 0 <= passed <= n:
        raise ValueError(f"need 0 <= passed <= n and n >= 1, got passed={passed!r}, n={n!r}")
    ci = binomtest(int(passed), int(n)).proportion_ci(confidence_level=_check_confidence(confidence), method="exact")
    return float(ci.low), float(ci.high)


def _outcomes(values: Any, name: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 1 or arr.size == 0 or arr.dtype != np.bool_:
        raise ValueError(f"{name} must be a non-empty 1-D array of booleans (one per plant), got {values!r}")
    return arr


def with_pass_rate_intervals(
    doc: Mapping[str, Any], outcomes: Mapping[str, Any], confidence: float = CONFIDENCE
) -> dict[str, Any]:
    """``doc`` with ``KEY_ci: [low, high]`` after each pass rate ``KEY`` of ``outcomes``.

    ``outcomes`` maps a key of ``doc`` (``"pass_rate"``, ``"tracking_pass_rate"``, ...) to
    the per-plant booleans it was computed from; each rate in ``doc`` must be their mean
    (so that an interval cannot be attached to another rate than its own). The new keys
    follow their rate, the rest of the document keeps its order.
    """
    arrays = {key: _outcomes(v, f"outcomes[{key!r}]") for key, v in outcomes.items()}
    for key, arr in arrays.items():
        if key not in doc:
            raise ValueError(f"the document has no {key!r} to attach an interval to")
        if doc[key] != float(np.mean(arr)):
            raise ValueError(f"{key} = {doc[key]!r} is not the mean of its outcomes ({np.mean(arr)!r})")
    out: dict[str, Any] = {}
    for key, value in doc.items():
        out[key] = value
        if key in arrays:
            arr = arrays[key]
            out[f"{key}_ci"] = list(pass_rate_interval(int(arr.sum()), arr.size, confidence))
    return out


def _finite_values(values: Sequence[float] | np.ndarray, name: str, minimum: int) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or arr.size < minimum or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be at least {minimum} finite numbers, got {values!r}")
    return arr


def seed_spread(values: Sequence[float] | np.ndarray) -> dict[str, float | int]:
    """Median and range of one figure across seeds: ``{"n", "median", "min", "max"}``."""
    x = _finite_values(values, "values", 1)
    return {"n": int(x.size), "median": float(np.median(x)), "min": float(x.min()), "max": float(x.max())}


def interquartile_mean(values: Sequence[float] | np.ndarray) -> float:
    """Return the mean of the middle 50 % of ``values`` (25 % cut from each end, as rliable's IQM)."""
    from scipy.stats import trim_mean

    return float(trim_mean(_finite_values(values, "values", 1), 0.25))


def iqm_interval(
    values: Sequence[float] | np.ndarray,
    seed: int,
    confidence: float = CONFIDENCE,
    n_resamples: int = IQM_RESAMPLES,
) -> dict[str, Any]:
    """Return the interquartile mean of ``values`` with its percentile bootstrap interval.

    Parameters
    ----------
    values
        One figure per seed (e.g. a policy's held-out pass rate per training seed), >= 2.
    seed
        Seed of the bootstrap's generator (the interval is a pure function of it).
    confidence
        Two-sided confidence level, in (0, 1).
    n_resamples
        Bootstrap resamples, >= 100.

    Returns
    -------
    dict
        ``{"n", "iqm", "ci": [low, high], "confidence", "method", "n_resamples", "seed"}``.
    """
    from scipy.stats import bootstrap, trim_mean

    x = _finite_values(values, "values", 2)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, (int, np.integer)) or n_resamples < 100:
        raise ValueError(f"n_resamples must be an integer >= 100, got {n_resamples!r}")
    level = _check_confidence(confidence)

    def iqm(sample: np.ndarray, axis: int) -> np.ndarray:
        return trim_mean(sample, 0.25, axis=axis)

    res = bootstrap(
        (x,),
        iqm,
        n_resamples=int(n_resamples),
        confidence_level=level,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(int(seed)),
    )
    low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"the bootstrap interval of {values!r} is not finite")
    return {
        "n": int(x.size),
        "iqm": interquartile_mean(x),
        "ci": [low, high],
        "confidence": level,
        "method": "percentile bootstrap",
        "n_resamples": int(n_resamples),
        "seed": int(seed),
    }
