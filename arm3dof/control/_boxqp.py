"""Dense box-constrained QPs in compiled float64 code, and the Cholesky factor they use.

``min x^T H x / 2 + g^T x`` over ``lo <= x <= hi`` (H symmetric positive definite, row-major
n x n), for :mod:`arm3dof.control._cmpc_qp` (its fallback, the torque-space QPs, and its
inverse Hessians):

1. **Primal-dual active set** (Hintermueller, Ito and Kunisch 2002): for a guessed set of
   variables held at a bound, the free ones solve their system (Cholesky of H on them);
   then every free variable outside its bound is held, every held one whose multiplier (its
   gradient) has the wrong sign is freed, all at once. When nothing changes the KKT
   conditions hold: the exact solution to rounding, no tolerance. The rule can cycle on a
   general H, so it gets at most ``ACTIVE_SET_ITERS`` iterations.
2. **Projected Newton** (Bertsekas 1982; the box QP of Tassa, Mansard and Todorov 2014's
   control-limited DDP), which converges from any point: the clamped set (at a bound,
   gradient pushing out), a Cholesky factor on the free variables, the Newton step with the
   clamped held, a backtracking search (factor 0.6, Armijo 0.1) along its projection onto
   the box, the decrease computed from the step (``grad . dx + dx . H dx / 2``, not a
   difference of two objective values) so that rounding cannot stall it near the optimum.
   It stops, exactly again, when a full unclipped Newton step leaves the clamped set as it
   was (or every variable is clamped, or the step is no descent: the free variables already
   solve their system). A line-search step below 1e-12 is a failure.

Plain float64 loops in a fixed order (products column by column where the compiler may
use vector lanes without reordering a sum), ``math.sqrt``: the same bits on every CPU.
Workspaces are passed in; nothing is allocated.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["ACTIVE_SET_ITERS", "box_qp", "cholesky", "cholesky_solve", "factor", "spd_inverse"]

#: line search: Armijo fraction, backtracking factor, smallest step before it counts as failed
ARMIJO, BACKTRACK, MIN_STEP = 0.1, 0.6, 1e-12
#: active-set iterations before projected Newton takes over: a cold start of the MPC (a
#: bang-bang plan whose switch moves about one period per iteration) takes up to about the
#: horizon, 25 periods by default
ACTIVE_SET_ITERS = 30


@njit(cache=True)
def cholesky(nf, H, n, fidx, L):
    """L L^T = H[F, F] (F = fidx[:nf], H row-major n x n), L row-major nf x nf; False if not SPD."""
    for a in range(nf):
        ia = int(fidx[a])
        for b in range(a + 1):
            L[a * nf + b] = H[ia * n + int(fidx[b])]
    return factor(nf, L)


@njit(cache=True)
def factor(nf, L):
    """Cholesky factor in place: the lower triangle of row-major ``L`` (nf x nf) becomes L."""
    for a in range(nf):
        for b in range(a + 1):
            acc = L[a * nf + b]
            for c in range(b):
                acc -= L[a * nf + c] * L[b * nf + c]
            if a == b:
                if not acc > 0.0:
                    return False
                L[a * nf + a] = math.sqrt(acc)
            else:
                L[a * nf + b] = acc / L[b * nf + b]
    return True


@njit(cache=True)
def cholesky_solve(nf, L, y):
    """Overwrite y with (L L^T)^-1 y by forward and back substitution."""
    for a in range(nf):
        acc = y[a]
        for c in range(a):
            acc -= L[a * nf + c] * y[c]
        y[a] = acc / L[a * nf + a]
    for a in range(nf - 1, -1, -1):
        acc = y[a]
        for c in range(a + 1, nf):
            acc -= L[c * nf + a] * y[c]
        y[a] = acc / L[a * nf + a]


@njit(cache=True)
def spd_inverse(n, H, out, w):
    """Write out = H^-1 (row-major n x n) by Cholesky, symmetrised exactly; return False if H is not SPD."""
    L = w[0 : n * n]
    y = w[n * n : n * n + n]
    for i in range(n * n):
        L[i] = H[i]
    if not factor(n, L):
        return False
    for i in range(n):
        for k in range(n):
            y[k] = 1.0 if k == i else 0.0
        cholesky_solve(n, L, y)
        for k in range(n):
            out[i * n + k] = y[k]
    for i in range(n):
        for k in range(i):
            v = 0.5 * (out[i * n + k] + out[k * n + i])
            out[i * n + k] = v
            out[k * n + i] = v
    return True


@njit(cache=True)
def _gradient(n, H, g, x, grad):
    """Compute grad = g + H x column by column (H symmetric), so that each entry sums in index order."""
    for i in range(n):
        grad[i] = g[i]
    for j in range(n):
        xj = x[j]
        hj = j * n
        for i in range(n):
            grad[i] += H[hj + i] * xj


@njit(cache=True)
def _held_terms(n, H, g, x, held, out):
    """Compute out = g + H[:, A] x[A] column by column, A the variables with ``held != 0``."""
    for i in range(n):
        out[i] = g[i]
    for j in range(n):
        if held[j] != 0.0:
            xj = x[j]
            hj = j * n
            for i in range(n):
                out[i] += H[hj + i] * xj


@njit(cache=True)
def _projected_newton(n, H, g, lo, hi, x, w, max_iter):  # noqa: C901  one compiled solver loop over one workspace
    """Minimise x^T H x / 2 + g^T x over lo <= x <= hi by projected Newton (module docstring).

    ``x`` holds the warm start on entry and the solution on exit; ``w`` is the workspace
    (``2 n^2 + 7 n`` floats: factor, gradient, step, trial point, clamped flags, free
    indices, right-hand side). Returns the number of iterations, negated on failure.
    """
    L = w[0 : n * n]
    grad = w[n * n : n * n + n]
    search = w[n * n + n : n * n + 2 * n]
    xc = w[n * n + 2 * n : n * n + 3 * n]
    clamped = w[n * n + 3 * n : n * n + 4 * n]
    fidx = w[n * n + 4 * n : n * n + 5 * n]
    rhs = w[n * n + 5 * n : n * n + 6 * n]
    hd = w[n * n + 6 * n : n * n + 7 * n]
    for i in range(n):
        x[i] = min(max(x[i], lo[i]), hi[i])
    full = False
    for it in range(max_iter):
        _gradient(n, H, g, x, grad)
        changed = it == 0
        nf = 0
        for i in range(n):
            c = 1.0 if ((x[i] == lo[i] and grad[i] > 0.0) or (x[i] == hi[i] and grad[i] < 0.0)) else 0.0
            if c != clamped[i]:
                changed = True
            clamped[i] = c
            if c == 0.0:
                fidx[nf] = i
                nf += 1
        if full and not changed:
            return it  # KKT: the free variables solve their system, the clamped are held
        if nf == 0:
            return it + 1  # every variable held at a bound by its multiplier
        if changed and not cholesky(nf, H, n, fidx, L):
            return -(it + 1)
        _held_terms(n, H, g, x, clamped, hd)
        for a in range(nf):
            rhs[a] = -hd[int(fidx[a])]
        cholesky_solve(nf, L, rhs)
        for i in range(n):
            search[i] = 0.0
        sdotg = 0.0
        for a in range(nf):
            i = int(fidx[a])
            search[i] = rhs[a] - x[i]
            sdotg += search[i] * grad[i]
        if not sdotg < 0.0:
            return it + 1  # x_F already minimises over the free variables (to rounding)
        step = 1.0
        while True:
            clipped = False
            for i in range(n):
                v = x[i] + step * search[i]
                if v < lo[i]:
                    v = lo[i]
                    clipped = True
                elif v > hi[i]:
                    v = hi[i]
                    clipped = True
                xc[i] = v
            # decrease f(xc) - f(x) = grad . dx + dx . H dx / 2, dx = xc - x
            lin = 0.0
            for i in range(n):
                hd[i] = xc[i] - x[i]
                lin += grad[i] * hd[i]
            quad = 0.0
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += H[i * n + j] * hd[j]
                quad += hd[i] * acc
            if (lin + 0.5 * quad) <= ARMIJO * step * sdotg:
                break
            step *= BACKTRACK
            if step < MIN_STEP:
                return -(it + 1)
        full = step == 1.0 and not clipped
        for i in range(n):
            x[i] = xc[i]
    return -max_iter


@njit(cache=True)
def _active_set(n, H, g, lo, hi, x, act, w, max_iter):
    """Primal-dual active-set iterations on the box QP (module docstring, 1); ``act`` in/out.

    ``act[i]`` is -1 (held at lo), +1 (held at hi) or 0 (free). Returns the iterations,
    negated if the set still changed after ``max_iter`` or a pivot was not positive.
    """
    L = w[0 : n * n]
    grad = w[n * n : n * n + n]
    fidx = w[n * n + 4 * n : n * n + 5 * n]
    rhs = w[n * n + 5 * n : n * n + 6 * n]
    tmp = w[n * n + 6 * n : n * n + 7 * n]
    for it in range(max_iter):
        nf = 0
        for i in range(n):
            if act[i] < 0.0:
                x[i] = lo[i]
            elif act[i] > 0.0:
                x[i] = hi[i]
            else:
                fidx[nf] = i
                nf += 1
        if nf > 0:
            if not cholesky(nf, H, n, fidx, L):
                return -(it + 1)
            _held_terms(n, H, g, x, act, tmp)
            for a in range(nf):
                rhs[a] = -tmp[int(fidx[a])]
            cholesky_solve(nf, L, rhs)
            for a in range(nf):
                x[int(fidx[a])] = rhs[a]
        _gradient(n, H, g, x, grad)
        changed = False
        for i in range(n):
            a = act[i]
            if a == 0.0:
                na = -1.0 if x[i] < lo[i] else (1.0 if x[i] > hi[i] else 0.0)
            elif a < 0.0:
                na = 0.0 if grad[i] < 0.0 else -1.0  # released when its multiplier changes sign
            else:
                na = 0.0 if grad[i] > 0.0 else 1.0
            if na != a:
                changed = True
                act[i] = na
        if not changed:
            return it + 1  # KKT: free within bounds, every held variable's multiplier of the right sign
    return -max_iter


@njit(cache=True)
def box_qp(n, H, g, lo, hi, x, act, w, max_iter):
    """Minimise x^T H x / 2 + g^T x over lo <= x <= hi: active-set, then projected Newton.

    ``act`` holds the warm-start active set on entry and the solution's on exit; ``w`` is
    the workspace (``n^2 + 7 n`` floats). Returns the iterations of both methods, negated on
    failure (``max_iter`` in all, the active-set method taking at most ``ACTIVE_SET_ITERS``).
    """
    k = min(ACTIVE_SET_ITERS, max_iter)
    it = _active_set(n, H, g, lo, hi, x, act, w, k)
    if it > 0:
        return it
    it = -it
    if max_iter - it <= 0:
        return -it
    it2 = _projected_newton(n, H, g, lo, hi, x, w, max_iter - it)
    for i in range(n):
        act[i] = -1.0 if x[i] == lo[i] else (1.0 if x[i] == hi[i] else 0.0)
    return it + it2 if it2 > 0 else -(it - it2)
