"""The kernels' own sin and cos (``arm3dof.model._kernels.sincos``): accuracy and special values.

The kernels compute the sines and cosines of the joint angles in plain float64 operations
(fdlibm's polynomial kernels and argument reduction) instead of calling libm, which made
them spill their state around every call; the results must stay as accurate as libm's.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from arm3dof.model._kernels import sincos

mpmath = pytest.importorskip("mpmath")


@njit(cache=True)
def _table(x):
    c = np.empty_like(x)
    s = np.empty_like(x)
    for i in range(x.size):
        c[i], s[i] = sincos(x[i])
    return c, s


def _angles():
    rng = np.random.default_rng(7)
    k = np.arange(-400, 401, dtype=np.float64)
    return np.concatenate(
        [
            rng.uniform(-1.0, 1.0, 1500),  # the arm's working range
            rng.uniform(-30.0, 30.0, 1500),
            rng.uniform(-1e5, 1e5, 500),  # up to the libm fallback
            k * (np.pi / 4),  # the branch boundaries of the reduction
            np.nextafter(k * (np.pi / 2), np.inf),
            np.nextafter(k * (np.pi / 2), -np.inf),
            [0.0, -0.0, 5e-324, 1e-300, -1e-20, np.pi / 4, -np.pi / 4, 99999.9, 1e5, 3e7],
        ]
    )


def test_within_one_ulp_of_the_exact_value():
    x = _angles()
    c, s = _table(x)
    mpmath.mp.prec = 160
    worst = 0.0
    for xi, ci, si in zip(x, c, s):
        for got, exact in ((ci, mpmath.cos(mpmath.mpf(float(xi)))), (si, mpmath.sin(mpmath.mpf(float(xi))))):
            ulp = math.ulp(float(exact)) if exact != 0 else 5e-324
            worst = max(worst, float(abs(mpmath.mpf(float(got)) - exact) / ulp))
    assert worst < 1.0, f"largest error {worst:.3f} ulp"


def test_agrees_with_libm_and_keeps_signs_and_special_values():
    x = _angles()
    c, s = _table(x)
    np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=2.3e-16)
    np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=2.3e-16)
    assert np.all(np.abs(c) <= 1.0) and np.all(np.abs(s) <= 1.0)
    c0, s0 = _table(np.array([-0.0, 0.0]))
    assert c0.tolist() == [1.0, 1.0] and math.copysign(1.0, s0[0]) == -1.0 and s0[1] == 0.0
    cn, sn = _table(np.array([np.nan, np.inf, -np.inf]))
    assert np.isnan(cn).all() and np.isnan(sn).all()
