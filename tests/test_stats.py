"""arm3dof.robust.stats: Clopper-Pearson intervals, spread across seeds, the IQM and its bootstrap interval."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm3dof.robust.stats import (
    interquartile_mean,
    iqm_interval,
    pass_rate_interval,
    seed_spread,
    with_pass_rate_intervals,
)


def _tail_at_least(k: int, n: int, p: float) -> float:
    """P(X >= k) for X ~ Binomial(n, p), summed term by term (independent of SciPy)."""
    return math.fsum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(k, n + 1))


def _tail_at_most(k: int, n: int, p: float) -> float:
    return math.fsum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(0, k + 1))


def test_clopper_pearson_closed_forms_at_zero_and_all():
    # k = 0: (0, 1 - (alpha/2)^(1/n)); k = n: ((alpha/2)^(1/n), 1)
    low, high = pass_rate_interval(0, 10)
    assert low == 0.0 and high == pytest.approx(1 - 0.025 ** (1 / 10), rel=1e-12)
    low, high = pass_rate_interval(10, 10)
    assert high == 1.0 and low == pytest.approx(0.025 ** (1 / 10), rel=1e-12)
    assert pass_rate_interval(1000, 1000)[0] == pytest.approx(0.025 ** (1 / 1000), rel=1e-12)


@pytest.mark.parametrize(("k", "n"), [(998, 1000), (3, 10), (180, 200)])
def test_clopper_pearson_bounds_solve_their_tail_equations(k, n):
    """The bounds are where the binomial tails beyond k carry alpha / 2 = 0.025 each."""
    low, high = pass_rate_interval(k, n)
    assert 0 < low < k / n < high < 1
    assert _tail_at_least(k, n, low) == pytest.approx(0.025, rel=1e-8)
    assert _tail_at_most(k, n, high) == pytest.approx(0.025, rel=1e-8)


def test_the_998_of_1000_interval():
    """The robust PID's 99.8 % on 1000 plants: its lower bound is about 99.28 %, above 99 %."""
    low, high = pass_rate_interval(998, 1000)
    assert low == pytest.approx(0.99279, abs=1e-5) and high == pytest.approx(0.99976, abs=1e-5)
    # a normal approximation would put the upper bound above 1; the exact one stays inside
    wald = 0.998 + 1.96 * math.sqrt(0.998 * 0.002 / 1000)
    assert wald > high


def test_a_wider_confidence_gives_a_wider_interval():
    a, b = pass_rate_interval(45, 50, 0.9), pass_rate_interval(45, 50, 0.99)
    assert b[0] < a[0] < a[1] < b[1]


@pytest.mark.parametrize(
    ("args", "match"),
    [((11, 10), "passed <= n"), ((0, 0), "n >= 1"), ((-1, 10), "passed"), ((0.5, 10), "integer"),
     ((True, 10), "integer"), ((3, 10, 1.0), "confidence")],
)  # fmt: skip
def test_pass_rate_interval_rejects_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        pass_rate_interval(*args)


def test_intervals_follow_their_rates_in_the_document():
    meets = np.array([True] * 9 + [False])
    track = np.ones(10, dtype=bool)
    doc = {"n_plants": 10, "pass_rate": 0.9, "tracking_pass_rate": 1.0, "iae": {}}
    out = with_pass_rate_intervals(doc, {"pass_rate": meets, "tracking_pass_rate": track})
    assert list(out) == ["n_plants", "pass_rate", "pass_rate_ci", "tracking_pass_rate", "tracking_pass_rate_ci", "iae"]
    assert out["pass_rate_ci"] == list(pass_rate_interval(9, 10))
    assert out["tracking_pass_rate_ci"][1] == 1.0
    with pytest.raises(ValueError, match="not the mean"):
        with_pass_rate_intervals({"pass_rate": 0.8}, {"pass_rate": meets})
    with pytest.raises(ValueError, match="no 'rejection_pass_rate'"):
        with_pass_rate_intervals(doc, {"rejection_pass_rate": meets})
    with pytest.raises(ValueError, match="booleans"):
        with_pass_rate_intervals(doc, {"pass_rate": meets.astype(float)})


def test_seed_spread_and_interquartile_mean():
    assert seed_spread([0.97, 0.99, 0.5]) == {"n": 3, "median": 0.97, "min": 0.5, "max": 0.99}
    # 8 values: the 2 lowest and the 2 highest are cut, the mean of 3, 4, 5, 6 is left
    assert interquartile_mean([8, 1, 7, 2, 6, 3, 5, 4]) == 4.5
    assert interquartile_mean([1.0, 2.0, 3.0, 100.0, 4.0, 5.0, 6.0, -50.0]) == 3.5  # outliers do not move it
    with pytest.raises(ValueError, match="finite"):
        seed_spread([1.0, math.nan])
    with pytest.raises(ValueError, match="at least 1"):
        interquartile_mean([])


def test_iqm_bootstrap_interval_is_seeded_and_brackets_the_iqm():
    x = [0.62, 0.91, 0.95, 0.97, 0.99, 0.84, 0.88, 0.93]
    a, b = iqm_interval(x, seed=3), iqm_interval(x, seed=3)
    assert a == b
    assert a["iqm"] == interquartile_mean(x) and a["n"] == 8 and a["seed"] == 3
    low, high = a["ci"]
    assert min(x) <= low < a["iqm"] < high <= max(x)
    y = np.random.default_rng(0).normal(0.9, 0.05, size=20)  # values spread enough for the resamples to show
    assert iqm_interval(y, seed=4)["ci"] != iqm_interval(y, seed=5)["ci"]  # another seed, other resamples
    assert iqm_interval([0.9, 0.9, 0.9], seed=0)["ci"] == [0.9, 0.9]  # nothing to resample


@pytest.mark.parametrize(
    ("kw", "match"),
    [({"values": [1.0]}, "at least 2"), ({"seed": -1}, "seed"), ({"seed": None}, "seed"),
     ({"n_resamples": 10}, "n_resamples"), ({"confidence": 0.0}, "confidence")],
)  # fmt: skip
def test_iqm_interval_rejects_bad_input(kw, match):
    args = {"values": [0.1, 0.2, 0.3], "seed": 0, **kw}
    with pytest.raises(ValueError, match=match):
        iqm_interval(**args)
