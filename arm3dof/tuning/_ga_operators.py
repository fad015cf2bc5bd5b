"""Bounded real-coded GA operators, vectorised over the population: SBX and polynomial mutation.

Simulated binary crossover (Deb and Agrawal 1995) and polynomial mutation (Deb and Goyal
1996) with pygad's formulas (``sbx_crossover``, ``polynomial_mutation``), written over whole
arrays: pygad's own versions loop over genes in Python, about 25 ms per generation, as long
as simulating the generation. Both keep every gene inside its bounds, like the feasible
mutation of MATLAB's ``ga``; every draw comes from the ``numpy.random.Generator`` passed in.

Powers go through :func:`_power` (the C library's ``pow``, element by element), not numpy's
``**``: on AVX-512 CPUs numpy evaluates float64 powers with its own vectorised routine,
whose last bits differ from ``pow``'s, and the GA's gains then differed between CPUs.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["polynomial_mutation", "sbx_crossover"]


def _power(base: np.ndarray, exponent: float) -> np.ndarray:
    """``base ** exponent`` element by element with ``math.pow`` (the same bits on every CPU)."""
    b = np.asarray(base, dtype=np.float64)
    e = float(exponent)
    return np.fromiter((math.pow(v, e) for v in b.ravel().tolist()), dtype=np.float64, count=b.size).reshape(b.shape)


def sbx_crossover(
    parents: np.ndarray, n_offspring: int, rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray, eta: float
) -> np.ndarray:
    """Bounded simulated binary crossover (Deb and Agrawal 1995), as pygad's ``sbx_crossover``.

    Offspring k mates parents k and k + 1 (cyclically); on every gene the child is one of
    the two SBX children (chosen at random) of spread factor beta_q, clipped to the bounds.
    """
    n_par, n_genes = parents.shape
    k = np.arange(n_offspring)
    p1 = np.clip(parents[k % n_par], lower, upper)
    p2 = np.clip(parents[(k + 1) % n_par], lower, upper)
    y1, y2 = np.minimum(p1, p2), np.maximum(p1, p2)
    span = y2 - y1
    same = span < 1e-14
    span_safe = np.where(same, 1.0, span)
    beta = 1.0 + 2.0 * np.minimum(y1 - lower, upper - y2) / span_safe
    alpha = 2.0 - _power(beta, -(eta + 1.0))
    u = rng.random((n_offspring, n_genes))
    inner = u <= 1.0 / alpha
    # u < 1 and alpha <= 2, so 2 - u alpha > 0
    beta_q = _power(np.where(inner, u * alpha, 1.0 / (2.0 - u * alpha)), 1.0 / (eta + 1.0))
    side = np.where(rng.random((n_offspring, n_genes)) < 0.5, -1.0, 1.0)
    child = np.clip(0.5 * ((y1 + y2) + side * beta_q * span), lower, upper)
    return np.where(same, p1, child)


def polynomial_mutation(
    offspring: np.ndarray,
    rng: np.random.Generator,
    lower: np.ndarray,
    upper: np.ndarray,
    eta: float,
    probability: float,
) -> np.ndarray:
    """Bounded polynomial mutation (Deb and Goyal 1996), as pygad's ``polynomial_mutation``.

    Each gene mutates with ``probability``; the step is drawn so that the value stays in
    [lower, upper]. Genes with lower == upper are set to the bound.
    """
    x = np.clip(np.array(offspring, dtype=np.float64), lower, upper)
    width = upper - lower
    fixed = width < 1e-14
    w = np.where(fixed, 1.0, width)
    mutate = rng.random(x.shape) < probability
    u = rng.random(x.shape)
    low_side = u <= 0.5
    dist = np.where(low_side, 1.0 - (x - lower) / w, 1.0 - (upper - x) / w)
    e1 = eta + 1.0
    dist_e1 = _power(dist, e1)
    spread = np.where(low_side, 2.0 * u + (1.0 - 2.0 * u) * dist_e1, 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * dist_e1)
    root = _power(spread, 1.0 / e1)
    change = np.where(low_side, root - 1.0, 1.0 - root)
    mutated = np.clip(x + change * w, lower, upper)
    out = np.where(mutate, mutated, x)
    return np.where(fixed, lower, out)
