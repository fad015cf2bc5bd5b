"""The constrained MPC's control period in compiled float64 code: observer, QP, plan shift.

:class:`~arm3dof.control.ConstrainedMPC` poses one QP per control period (its module
docstring: prediction, cost, observer, torque constraint). This module solves that QP
without a general sparse solver, by its structure:

1. **Structure.** The cost is separable by joint, ``c_j^T H_j c_j / 2 + g_j^T c_j`` with
   the N x N Hessians H_j fixed for the run (only g changes with the state), and the
   torque constraint ``tau_min <= M chi[k] + h <= tau_max`` uses the same M and h (nominal
   model, measured state) for every k, with M block diagonal (``M[0, 1] = M[0, 2] = 0``,
   both models). So the 3 N constraint rows are "torque j at step k" rows, each touching
   at most two variables of step k; in the torques ``v[k] = M chi[k]`` they are a box.
   Every point of the box is feasible: the QP is never infeasible, an unsolved QP can
   only be an iteration limit reached.
2. **Fast path: primal-dual active set on the torque rows, in chi** (the range-space form
   of an active-set method; Hintermueller, Ito and Kunisch 2002 for the update rule). The
   inverses H_j^-1 are computed once (:func:`cmpc_params`). For a guessed active set A
   (rows held at a bound b), the equality-constrained minimiser is
   ``c = c0 + H^-1 A^T lam`` with ``c0 = -H^-1 g`` and ``(A H^-1 A^T) lam = b - A c0``, a
   system of the size of A only: with no row active (most periods once the arm is near
   its target) the QP costs one product by H^-1. Then every free row that violates its
   bound enters A, every held row whose multiplier has the wrong sign leaves it, all at
   once; when nothing changes, the KKT conditions hold (feasible, the free rows within
   their bounds, ``H c + g = A^T lam`` with the right signs), so the result is the QP's
   exact solution to rounding, with no tolerance (OSQP's ADMM stops at ``eps``). The
   active set starts from the previous plan's, shifted by one period: when it carries
   over, one iteration solves the QP (nearly every period). A cold start (t = 0, a
   bang-bang plan whose switch moves about one period per iteration) takes up to about N
   iterations, hence ``ACTIVE_SET_ITERS = 30`` at the default N = 25.
3. **Fallback: the torque-space box QPs.** The active-set rule can cycle on a general
   Hessian; after ``ACTIVE_SET_ITERS`` iterations the QP is solved again in the torques,
   where it splits into two independent box-constrained QPs: joint 1 alone (in chi, its box
   ``[(tau_min - h1) / m11, (tau_max - h1) / m11]``) and joints 2 and 3 together (2 N
   torques; ``chi = B v`` with B the inverse of M's lower 2 x 2 block, so the Hessian
   ``B^T diag(H_2, H_3) B`` is dense, rebuilt from the two fixed blocks). Each is solved by
   :func:`arm3dof.control._boxqp.box_qp`: the same active-set rule on the variables, then
   projected Newton, which converges from any point and stops exactly too.
4. **Failure.** ``max_iter`` iterations in all, or a non-positive Cholesky pivot, or a
   line-search step below 1e-12: the caller applies the previous plan shifted (its active
   set too) and counts the failure.

Why not accelerated projected gradient: the Hessian's condition number is about 1e6 (the
move weight 1e-7 against positions over 25 periods), so a first-order method needs
thousands of iterations for a solution comparable with OSQP's, where an active-set step
is exact. Why not OSQP's ADMM in compiled code: it stops at a tolerance and adapts rho by a
heuristic; the structure gives the exact answer for less. No move blocking: the full
horizon's QP is solved.

Everything is plain float64 loops (sums in a fixed index order, ``math.sqrt``), no BLAS,
no numpy maths, no fused multiply-add: the same bits on every CPU. Nothing is allocated
per period: the workspace lives in the state array.

Parameter array ``p`` (:func:`cmpc_params`), N the horizon::

    p[0] N            p[1] T [s]        p[2] torque limit [N m]
    p[3:6] w_q        p[6:9] w_v        p[9:12] w_dchi     p[12] observer gain L
    p[13] max_iter    p[14:16] unused
    then kT (N), Sq row sums (N), Sv row sums (N), Sq (N x N), Sv (N x N), H_1, H_2, H_3
    (N x N each, the chi-space Hessians of ConstrainedMPC), H_1^-1, H_2^-1, H_3^-1 (N x N
    each, symmetric), all row-major

State array ``s`` (:func:`cmpc_state_size`, :func:`cmpc_init`)::

    s[0] 1 once a period has run      s[1:4] previous qd      s[4:7] chi applied
    s[7:10] disturbance estimate d    s[10] QP failures       s[11] max clip [N m]
    s[12] QPs solved or failed        s[13] iterations of the last QP
    s[14] most iterations in one QP   s[15] unused
    s[16:16+3N] the plan chi[k, j] at 16 + 3 k + j
    s[16+3N:16+6N] its active set at the same places: -1 torque at tau_min, +1 at tau_max, 0
    then the workspace: the torque-space QPs' (Hessian, vectors, the linear cost, joint 1's
    solution, the box QP's own), then the fast path's (c0, c, active set, rows, multipliers,
    the factor of A H^-1 A^T)
"""

from __future__ import annotations

import numpy as np
from numba import njit

from arm3dof.control._boxqp import ACTIVE_SET_ITERS, box_qp, cholesky_solve, factor, spd_inverse
from arm3dof.model.compiled import model_terms, sgn

__all__ = ["cmpc_init", "cmpc_params", "cmpc_sample", "cmpc_sample_model", "cmpc_state_size"]

P_HEADER = 16
S_HAS_PREV, S_PREV_QD, S_CHI, S_D = 0, 1, 4, 7
S_FAILURES, S_MAX_CLIP, S_SOLVES, S_ITERS, S_MAX_ITERS = 10, 11, 12, 13, 14
S_PLAN = 16


def cmpc_params(ctrl) -> np.ndarray:
    """Build the flat parameter array of ``ctrl`` (a :class:`~arm3dof.control.ConstrainedMPC`).

    Its prediction matrices and Hessians are copied as ConstrainedMPC built them (sums in
    index order), so both solvers pose the same QP. The layout is in the module docstring.
    """
    N = ctrl.horizon
    head = np.zeros(P_HEADER)
    head[0], head[1], head[2] = N, ctrl.control_period, ctrl.torque_limit
    head[3:6], head[6:9], head[9:12] = ctrl.position_weight, ctrl.velocity_weight, ctrl.move_weight
    head[12], head[13] = ctrl.observer_gain, ctrl.max_iter
    parts = [head, ctrl._kT, ctrl._Sq_rows, ctrl._Sv_rows, ctrl._Sq.ravel(), ctrl._Sv.ravel()]
    parts += [H.ravel() for H in ctrl._hess]
    for H in ctrl._hess:
        inv = np.zeros(N * N)
        if not spd_inverse(N, np.ascontiguousarray(H.ravel()), inv, np.zeros(N * N + N)):
            raise ValueError(f"the QP's Hessian is not positive definite in float64 (horizon {N})")
        parts.append(inv)
    return np.ascontiguousarray(np.concatenate(parts), dtype=np.float64)


def cmpc_state_size(params: np.ndarray) -> int:
    """Length of the state array for ``params``: header, plan and workspace."""
    N = int(params[0])
    n2 = 2 * N
    n3 = 3 * N
    return S_PLAN + 6 * N + n2 * n2 + 5 * n2 + 5 * N + (n2 * n2 + 7 * n2) + 7 * n3 + n3 * n3


@njit(cache=True)
def cmpc_init(p, s):
    """Reset ``s`` to the start of a run: no previous period, zero plan, estimate and counters."""
    for i in range(s.shape[0]):
        s[i] = 0.0


@njit(cache=True)
def _linear_terms(p, s, N, q, qd, r, rd, d, lin, eq, ev):
    """Form the QP's linear cost per joint (chi-space), lin[j N + i], as ConstrainedMPC forms it.

    ``eq``, ``ev`` (N each) are workspace: the free response's errors. Sq and Sv are lower
    triangular (the move at i acts on k > i only), so the products skip their zeros.
    """
    kT = p[P_HEADER : P_HEADER + N]
    sq_rows = p[P_HEADER + N : P_HEADER + 2 * N]
    sv_rows = p[P_HEADER + 2 * N : P_HEADER + 3 * N]
    o = P_HEADER + 3 * N
    Sq = p[o : o + N * N]
    Sv = p[o + N * N : o + 2 * N * N]
    for j in range(3):
        wq, wv, wd = p[3 + j], p[6 + j], p[9 + j]
        for k in range(N):
            eq[k] = (q[j] + kT[k] * qd[j] + sq_rows[k] * d[j]) - (r[j] + kT[k] * rd[j])
            ev[k] = (qd[j] + sv_rows[k] * d[j]) - rd[j]
        gq = lin[j * N : (j + 1) * N]
        for i in range(N):
            gq[i] = 0.0
        for k in range(N):  # Sq^T eq, row by row of Sq
            e = eq[k]
            sk = k * N
            for i in range(k + 1):
                gq[i] += Sq[sk + i] * e
        for i in range(N):
            eq[i] = 0.0
        for k in range(N):  # Sv^T ev, into eq (free now)
            e = ev[k]
            sk = k * N
            for i in range(k + 1):
                eq[i] += Sv[sk + i] * e
        for i in range(N):
            gi = wq * gq[i] + wv * eq[i]
            if i == 0:
                gi -= wd * s[S_CHI + j]
            gq[i] = 2.0 * gi


@njit(cache=True)
def _range_space(p, s, N, m11, m22, m23, m32, m33, h1, h2, h3, max_iter):  # noqa: C901  one compiled active-set loop
    """Solve the whole QP in chi by primal-dual active set on the torque rows (module docstring, 2).

    With the fixed inverse Hessians H_j^-1 (in ``p``), the unconstrained plan is
    ``c0 = -H^-1 g``; with the active rows A (torque j at step k held at a bound b), the
    multipliers solve ``(A H^-1 A^T) lam = b - A c0`` and ``c = c0 + H^-1 A^T lam``
    (so ``H c + g = A^T lam``: lam >= 0 at a lower bound, <= 0 at an upper one). The
    active set is warm-started from the shifted plan's. Writes the plan and its active
    set on success; returns the iterations, negated on failure (then nothing is written).
    """
    lim = p[2]
    n3 = 3 * N
    oi = P_HEADER + 3 * N + 5 * N * N
    Hinv = p[oi : oi + 3 * N * N]
    plan = s[S_PLAN : S_PLAN + n3]
    held = s[S_PLAN + n3 : S_PLAN + 2 * n3]
    n2 = 2 * N
    o = S_PLAN + 6 * N + n2 * n2 + 5 * n2 + 2 * N
    lin = s[o : o + n3]
    o = o + 3 * N + (n2 * n2 + 7 * n2)
    c0, c, act = s[o : o + n3], s[o + n3 : o + 2 * n3], s[o + 2 * n3 : o + 3 * n3]
    rows, pos, lam = s[o + 3 * n3 : o + 4 * n3], s[o + 4 * n3 : o + 5 * n3], s[o + 5 * n3 : o + 6 * n3]
    C = s[o + 7 * n3 : o + 7 * n3 + n3 * n3]
    Mrow = ((m11, 0.0, 0.0), (0.0, m22, m23), (0.0, m32, m33))
    lo = (-lim - h1, -lim - h2, -lim - h3)
    hi = (lim - h1, lim - h2, lim - h3)
    NN = N * N
    for j in range(3):  # c0 = -H_j^-1 g_j, column by column (H_j^-1 symmetric)
        cj = c0[j * N : (j + 1) * N]
        for k in range(N):
            cj[k] = 0.0
        for i in range(N):
            gi = lin[j * N + i]
            col = j * NN + i * N
            for k in range(N):
                cj[k] -= Hinv[col + k] * gi
    for k in range(N):
        kk = 3 * min(k + 1, N - 1)
        for j in range(3):
            act[3 * k + j] = held[kk + j]
    for it in range(max_iter):
        m = 0
        for r in range(n3):
            if act[r] != 0.0:
                rows[m] = r
                pos[r] = m
                m += 1
        for r in range(n3):
            c[r] = c0[r]
        if m > 0:
            for a in range(m):
                ra = int(rows[a])
                ka, ja = ra // 3, ra % 3
                Ma = Mrow[ja]
                bound = lo[ja] if act[ra] < 0.0 else hi[ja]
                lam[a] = bound - (Ma[0] * c0[ka] + Ma[1] * c0[N + ka] + Ma[2] * c0[2 * N + ka])
                for b in range(a + 1):
                    rb = int(rows[b])
                    kb, jb = rb // 3, rb % 3
                    Mb = Mrow[jb]
                    acc = 0.0
                    for j in range(3):
                        mm = Ma[j] * Mb[j]
                        if mm != 0.0:
                            acc += mm * Hinv[j * NN + ka * N + kb]
                    C[a * m + b] = acc
            if not factor(m, C):
                return -(it + 1)
            cholesky_solve(m, C, lam)
            for a in range(m):
                ra = int(rows[a])
                ka, ja = ra // 3, ra % 3
                for j in range(3):
                    coef = Mrow[ja][j] * lam[a]
                    if coef != 0.0:
                        col = j * NN + ka * N
                        cj = c[j * N : (j + 1) * N]
                        for k in range(N):
                            cj[k] += Hinv[col + k] * coef
        changed = False
        for k in range(N):
            c1, c2, c3 = c[k], c[N + k], c[2 * N + k]
            v = (m11 * c1, m22 * c2 + m23 * c3, m32 * c2 + m33 * c3)
            for j in range(3):
                r = 3 * k + j
                a_r = act[r]
                if a_r == 0.0:
                    if v[j] < lo[j]:
                        act[r] = -1.0
                        changed = True
                    elif v[j] > hi[j]:
                        act[r] = 1.0
                        changed = True
                else:
                    la = lam[int(pos[r])]
                    if (a_r < 0.0 and la < 0.0) or (a_r > 0.0 and la > 0.0):
                        act[r] = 0.0  # released: its multiplier has the wrong sign
                        changed = True
        if not changed:
            for k in range(N):
                for j in range(3):
                    plan[3 * k + j] = c[j * N + k]
                    held[3 * k + j] = act[3 * k + j]
            return it + 1
    return -max_iter


@njit(cache=True)
def _solve(p, s, N, m11, m22, m23, m32, m33, h1, h2, h3, max_iter):
    """Both box QPs of one period, warm-started from the shifted active set; True if both solved.

    The plan and its active set (``s``) change only when both parts are solved.
    """
    lim = p[2]
    n2 = 2 * N
    o = P_HEADER + 3 * N + 2 * N * N
    H1 = p[o : o + N * N]
    H2 = p[o + N * N : o + 2 * N * N]
    H3 = p[o + 2 * N * N : o + 3 * N * N]
    plan = s[S_PLAN : S_PLAN + 3 * N]
    held = s[S_PLAN + 3 * N : S_PLAN + 6 * N]
    w0 = S_PLAN + 6 * N
    Hv = s[w0 : w0 + n2 * n2]
    o = w0 + n2 * n2
    gv, x, lo, hi, act = (
        s[o : o + n2],
        s[o + n2 : o + 2 * n2],
        s[o + 2 * n2 : o + 3 * n2],
        s[o + 3 * n2 : o + 4 * n2],
        s[o + 4 * n2 : o + 5 * n2],
    )
    o += 5 * n2
    x1, act1 = s[o : o + N], s[o + N : o + 2 * N]
    work = s[o + 5 * N :]
    lin = s[o + 2 * N : o + 5 * N]
    # Joint 1, in chi; warm start: the active set of plan[k + 1] (the last repeated).
    for k in range(N):
        kk = min(k + 1, N - 1)
        act1[k] = held[3 * kk]
        x1[k] = plan[3 * kk]
        lo[k] = (-lim - h1) / m11
        hi[k] = (lim - h1) / m11
    it1 = box_qp(N, H1, lin[0:N], lo[0:N], hi[0:N], x1, act1, work, max_iter)
    if it1 < 0:
        s[S_ITERS] = -it1
        return False
    # Joints 2 and 3, in v = M23 chi: chi2 = b11 v2 + b12 v3, chi3 = b21 v2 + b22 v3.
    det = m22 * m33 - m23 * m32
    b11, b12, b21, b22 = m33 / det, -m23 / det, -m32 / det, m22 / det
    for a in range(N):
        for b in range(N):
            A2 = H2[a * N + b]
            A3 = H3[a * N + b]
            Hv[a * n2 + b] = b11 * b11 * A2 + b21 * b21 * A3
            Hv[a * n2 + N + b] = b11 * b12 * A2 + b21 * b22 * A3
            Hv[(N + a) * n2 + b] = b12 * b11 * A2 + b22 * b21 * A3
            Hv[(N + a) * n2 + N + b] = b12 * b12 * A2 + b22 * b22 * A3
    for k in range(N):
        g2, g3 = lin[N + k], lin[2 * N + k]
        gv[k] = b11 * g2 + b21 * g3
        gv[N + k] = b12 * g2 + b22 * g3
        kk = min(k + 1, N - 1)
        act[k], act[N + k] = held[3 * kk + 1], held[3 * kk + 2]
        c2, c3 = plan[3 * kk + 1], plan[3 * kk + 2]
        x[k] = m22 * c2 + m23 * c3
        x[N + k] = m32 * c2 + m33 * c3
        lo[k], hi[k] = -lim - h2, lim - h2
        lo[N + k], hi[N + k] = -lim - h3, lim - h3
    it23 = box_qp(n2, Hv, gv, lo, hi, x, act, work, max_iter)
    s[S_ITERS] = it1 + abs(it23)
    if it23 < 0:
        return False
    for k in range(N):
        v2, v3 = x[k], x[N + k]
        plan[3 * k] = x1[k]
        plan[3 * k + 1] = (m33 * v2 - m23 * v3) / det
        plan[3 * k + 2] = (m22 * v3 - m32 * v2) / det
        held[3 * k], held[3 * k + 1], held[3 * k + 2] = act1[k], act[k], act[N + k]
    return True


@njit(cache=True)
def cmpc_sample(p, s, q1, q2, q3, qd1, qd2, qd3, r1, r2, r3, rd1, rd2, rd3, m11, m22, m23, m32, m33, h1, h2, h3):
    """One control period: observer update, QP, plan shift on failure; the commanded torque.

    ``m..`` and ``h.`` are the nominal model's M(q) block entries and h(q, qd) at the
    measured state. Returns ``(tau1, tau2, tau3)``, clipped to the torque limit; the move
    applied, the estimate, the counters and the plan are left in ``s``.
    """
    N = int(p[0])
    T, lim, gain = p[1], p[2], p[12]
    q = (q1, q2, q3)
    qd = (qd1, qd2, qd3)
    if s[S_HAS_PREV] != 0.0 and gain > 0.0:
        for j in range(3):
            mismatch = (qd[j] - s[S_PREV_QD + j]) / T - s[S_CHI + j]
            s[S_D + j] = s[S_D + j] + gain * (mismatch - s[S_D + j])
    d = (s[S_D], s[S_D + 1], s[S_D + 2])
    n2 = 2 * N
    o = S_PLAN + 6 * N + n2 * n2 + 5 * n2 + 2 * N
    lin = s[o : o + 3 * N]
    eq, ev = s[o + 3 * N : o + 4 * N], s[o + 4 * N : o + 5 * N]  # the box QP's workspace, free here
    _linear_terms(p, s, N, q, qd, (r1, r2, r3), (rd1, rd2, rd3), d, lin, eq, ev)
    plan = s[S_PLAN : S_PLAN + 3 * N]
    s[S_SOLVES] += 1.0
    max_iter = int(p[13])
    k = min(ACTIVE_SET_ITERS, max_iter)
    it = _range_space(p, s, N, m11, m22, m23, m32, m33, h1, h2, h3, k)
    s[S_ITERS] = abs(it)
    solved = it > 0
    if not solved and max_iter > -it:  # the split torque-space solver, projected Newton behind it
        solved = _solve(p, s, N, m11, m22, m23, m32, m33, h1, h2, h3, max_iter + it)
        s[S_ITERS] += -it
    if not solved:
        s[S_FAILURES] += 1.0
        held = s[S_PLAN + 3 * N : S_PLAN + 6 * N]
        for k in range(N - 1):  # the previous plan shifted, its last move repeated
            for j in range(3):
                plan[3 * k + j] = plan[3 * (k + 1) + j]
                held[3 * k + j] = held[3 * (k + 1) + j]
    s[S_MAX_ITERS] = max(s[S_MAX_ITERS], s[S_ITERS])
    c1, c2, c3 = plan[0], plan[1], plan[2]
    raw1 = m11 * c1 + h1
    raw2 = m22 * c2 + m23 * c3 + h2
    raw3 = m32 * c2 + m33 * c3 + h3
    tau1 = min(max(raw1, -lim), lim)
    tau2 = min(max(raw2, -lim), lim)
    tau3 = min(max(raw3, -lim), lim)
    s[S_MAX_CLIP] = max(s[S_MAX_CLIP], abs(raw1 - tau1), abs(raw2 - tau2), abs(raw3 - tau3))
    # the move actually applied (after the clip), as the kernels' solve_block solves it
    det = m22 * m33 - m23 * m32
    s[S_CHI] = (tau1 - h1) / m11
    s[S_CHI + 1] = (m33 * (tau2 - h2) - m23 * (tau3 - h3)) / det
    s[S_CHI + 2] = (m22 * (tau3 - h3) - m32 * (tau2 - h2)) / det
    for j in range(3):
        s[S_PREV_QD + j] = qd[j]
    s[S_HAS_PREV] = 1.0
    return tau1, tau2, tau3


@njit(cache=True)
def cmpc_sample_model(p, s, nom, NP, q1, q2, q3, qd1, qd2, qd3, r1, r2, r3, rd1, rd2, rd3):
    """Run :func:`cmpc_sample` with the nominal model's M and h formed here: one compiled call per period.

    The nominal model is kernel id ``nom`` with parameters ``NP``, its Coulomb sign that of qd;
    this is the call a Python loop makes each period.
    """
    m11, m22, m23, m32, m33, h1, h2, h3 = model_terms(nom, q2, q3, qd1, qd2, qd3, sgn(qd1), sgn(qd2), sgn(qd3), NP)
    return cmpc_sample(p, s, q1, q2, q3, qd1, qd2, qd3, r1, r2, r3, rd1, rd2, rd3, m11, m22, m23, m32, m33, h1, h2, h3)
