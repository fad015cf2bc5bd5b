"""The closed loop on SIMD lanes: :data:`LANES` simulations advanced side by side.

:func:`arm3dof.model._kernels._run_one` runs one simulation at a time, and its RK4 stages
are one long chain of scalar float64 operations. Here a chunk of :data:`LANES` runs is
advanced together: every quantity of the loop is a row of one (rows, LANES) array and each
stage is a loop over the lanes, with no branch (``a if c else b`` selects), no call and no
exception path in it, so LLVM's loop vectorizer turns the lane loop into vector
instructions, one per operation for all lanes (AVX2: four float64). Nothing changes in
the arithmetic: each lane executes the same float64 operations, in the same order, as
``_run_one`` would for its run, and a vector add, multiply, divide or floor is the same
IEEE operation on every element (LLVM forms no fused multiply-adds and reorders nothing
without fast-math flags), so every metric is the same bit for bit
(``tests/test_lanes.py`` compares them), on every CPU and whatever the vector width.

What the lane loops leave out, to stay free of branches:

* the sine and cosine come from :func:`sincos_lanes`, the same fdlibm polynomials and
  argument reduction as :func:`~arm3dof.model._kernels.sincos` with the quadrant chosen by
  selects; it is the same function bit for bit below ``_SINCOS_LIBM`` (1e5 rad), where
  ``sincos`` switches to libm;
* numba's division raises ZeroDivisionError (Python semantics); the lanes divide as IEEE does
  (``error_model="numpy"``).

A chunk in which an active run reaches an angle beyond ``_SINCOS_LIBM`` or a singular
inertia block therefore stops and reports it, and :func:`arm3dof.model._kernels.closed_loop_batch`
runs those runs again through ``_run_one``, which then takes libm's path or raises exactly
as it always has. Only the runs ``_run_one`` would handle the same way come here: continuous
control (not ``CTRL_SAMPLED``), with the disturbance as a torque or at chi (``CTRL_DIST_CHI``:
the torque M_nom(q_k) d_k, as ``_run_one`` adds it), with or without recording, and the thesis
model only. The rigid-body model's terms are too large for LLVM
to inline the call to them, and a call keeps the lane loop scalar (it ran at 0.79x ``_run_one``).
Inlining them with numba vectorizes them (2.5x ``_run_one``, the same bits) but numba then compiles
them into the thesis kernel too: 17-19 s cold instead of 12 for every command's first run, so they
stay on ``_run_one``. ``benchmarks/bench_lanes.py`` measures the speed (2.0-2.2x for a GA
generation and for drawn plants, one thread or two; 1.7-1.8x recorded).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from arm3dof.model._kernels import (
    _INVPIO2,
    _PIO4,
    _SINCOS_LIBM,
    _TAU,
    CTRL_DIST_CHI,
    CTRL_SIZE,
    CTRL_ZMAX,
    DIVERGENCE_RATE,
    KERNEL_PARAM_SIZE,
    MET_DIVERGED,
    MET_EFINAL,
    MET_IAE,
    MET_ISE,
    MET_ITAE,
    MET_LASTOUT,
    MET_PEAKDEV,
    MET_SAT,
    MET_SIZE,
    MET_STEPS,
    MET_TMAX,
    MET_TMIN,
    _kcos,
    _ksin,
    _linearizing_torque,
    _zdot,
    clip,
    model_terms_trig,
    rem_pio2,
    sgn,
    solve_block,
)

#: simulations per chunk: one AVX2 vector of float64 (and, for a GA's batch of 38 on two
#: threads, ten chunks that split evenly)
LANES = 4


@njit(cache=True, inline="always")
def sincos_lanes(x):
    """``(cos(x), sin(x))`` as :func:`~arm3dof.model._kernels.sincos` computes them, without a branch.

    For |x| <= pi/4 ``sincos`` evaluates the polynomials at (x, 0); here the reduction
    runs with n = 0, which gives exactly y0 = x, y1 = 0 (x - 0 * c is x, x - x is +0), so
    the two agree bit for bit for every |x| < ``_SINCOS_LIBM`` (``tests/test_lanes.py``).
    The quadrant is applied by selects: swap cos and sin for odd n, negate cos for
    n = 1, 2 and sin for n = 2, 3.
    """
    fn = math.floor(x * _INVPIO2 + 0.5)
    fn = 0.0 if abs(x) <= _PIO4 else fn
    y0, y1 = rem_pio2(x, fn)
    c = _kcos(y0, y1)
    s = _ksin(y0, y1)
    n = int(fn)
    swap = (n & 1) != 0
    bc = s if swap else c
    bs = c if swap else s
    return (-bc if ((n + 1) & 2) != 0 else bc), (-bs if (n & 2) != 0 else bs)


# Rows of the chunk's work array W (rows, LANES): column l is lane l.
R_X = 0  # state (q, qd, z), 9 rows
R_K = 9  # the last stage's derivative, 9
R_ACC = 18  # k1 + 2 k2 + 2 k3 + k4 so far, 9
R_PRE = 27  # nominal (m11, m22, m23, m32, m33, h1, h2, h3) at the step's start, 8
R_TAU = 35  # applied torque computed at the step's start, 3
R_SG = 38  # sign of qd at the step's start, 3
R_TRIG = 41  # cos q2, sin q2, cos q3, sin q3 at the step's start, 4
R_D = 45  # disturbance torque of the step, 3
R_REF = 48  # (r, rdot) at t_k, t_k + dt/2, t_k + dt: 3 x 6
R_P = 66  # plant kernel parameters, KERNEL_PARAM_SIZE
R_N = R_P + KERNEL_PARAM_SIZE  # nominal kernel parameters
R_C = R_N + KERNEL_PARAM_SIZE  # controller vector, CTRL_SIZE
R_M = R_C + CTRL_SIZE  # running metrics, below
(M_IAE, M_ISE, M_ITAE, M_NSAT, M_PAE, M_PSE, M_PTAE, M_STEPS, M_DIV) = range(9)
M_TMIN, M_TMAX, M_PK, M_LO, M_E, M_RF, M_SD, M_BAND, M_Q0 = 9, 12, 15, 18, 21, 24, 27, 30, 33
R_ACT = R_M + 36  # 1.0 while the run is going (0.0 once it diverged)
R_BAD = R_ACT + 1  # 1.0: the run needs _run_one (an angle beyond _SINCOS_LIBM, a singular inertia block)
R_CHI = R_BAD + 1  # chi at the step's start, 3 (recorded)
R_CMD = R_CHI + 3  # commanded torque at the step's start, 3 (recorded)
ROWS = R_CMD + 3


@njit(cache=True, inline="always")
def _params(W, r, lane):
    """Kernel parameters ``W[r:r + KERNEL_PARAM_SIZE, lane]`` as a tuple, element by element.

    The lane loops read their parameter and controller tuples through these two readers: a view of
    W, as ``to_fixed_tuple`` needs, is reference counted with atomic instructions, which cannot be
    vectorized (a first version that took row views of its inputs ran 13x slower than _run_one).
    """
    return (
        W[r, lane], W[r + 1, lane], W[r + 2, lane], W[r + 3, lane], W[r + 4, lane], W[r + 5, lane],
        W[r + 6, lane], W[r + 7, lane], W[r + 8, lane], W[r + 9, lane], W[r + 10, lane], W[r + 11, lane],
        W[r + 12, lane], W[r + 13, lane], W[r + 14, lane], W[r + 15, lane], W[r + 16, lane], W[r + 17, lane],
        W[r + 18, lane], W[r + 19, lane], W[r + 20, lane], W[r + 21, lane], W[r + 22, lane],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _controller(W, lane):
    """The controller vector ``W[R_C:R_C + CTRL_SIZE, lane]`` as a tuple (see :func:`_params`)."""
    return (
        W[R_C, lane], W[R_C + 1, lane], W[R_C + 2, lane], W[R_C + 3, lane], W[R_C + 4, lane], W[R_C + 5, lane],
        W[R_C + 6, lane], W[R_C + 7, lane], W[R_C + 8, lane], W[R_C + 9, lane], W[R_C + 10, lane],
        W[R_C + 11, lane], W[R_C + 12, lane], W[R_C + 13, lane], W[R_C + 14, lane], W[R_C + 15, lane],
        W[R_C + 16, lane],
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def _run_chunk(
    plant, nominal, same, PP, NP, ctrl, refs, ref_idx, dists, dist_idx, q0s, qd0s, dt, n, record, rec, met, i0, m
):
    """Runs i0 .. i0 + m - 1 (m <= LANES; the other lanes repeat run i0): True when done, False when
    a run needs ``_run_one`` (nothing is written then).

    ``plant``, ``nominal`` (model ids) and ``same`` (every run's plant and nominal model are the
    same model with the same parameter vector, so the plant's terms are the ones the feedback
    linearization was just evaluated with, as ``_stage``'s ``same``) are literals from
    :func:`lane_kernel`'s closure: compiled in, the other branches pruned.
    """
    W = np.zeros((ROWS, LANES))
    h = dt
    for lane in range(LANES):
        i = i0 + (lane if lane < m else 0)
        for j in range(KERNEL_PARAM_SIZE):
            W[R_P + j, lane] = PP[i, j]
            W[R_N + j, lane] = NP[i, j]
        for j in range(CTRL_SIZE):
            W[R_C + j, lane] = ctrl[i, j]
        ri = ref_idx[i]
        for j in range(3):
            W[R_X + j, lane] = q0s[i, j]
            W[R_X + 3 + j, lane] = qd0s[i, j]
            W[R_M + M_TMIN + j, lane] = np.inf
            W[R_M + M_TMAX + j, lane] = -np.inf
            W[R_M + M_PK + j, lane] = -np.inf
            rf = refs[ri, 2 * n, j]
            st = rf - q0s[i, j]
            W[R_M + M_RF + j, lane] = rf
            W[R_M + M_SD + j, lane] = sgn(st)
            W[R_M + M_BAND + j, lane] = 0.02 * abs(st)
            W[R_M + M_Q0 + j, lane] = q0s[i, j]
        W[R_M + M_STEPS, lane] = n
        W[R_ACT, lane] = 1.0
    for k in range(n + 1):
        t = k * dt
        j0 = 2 * k
        # the step's reference and disturbance rows (gathers: a scalar loop)
        for lane in range(LANES):
            i = i0 + (lane if lane < m else 0)
            ri = ref_idx[i]
            di = dist_idx[i]
            for j in range(3 if k < n else 1):
                for c in range(6):
                    W[R_REF + 6 * j + c, lane] = refs[ri, j0 + j, c]
            for c in range(3):
                W[R_D + c, lane] = dists[di, k, c]
        # the controller at the step's start and the running metrics (_run_one's, lane by lane)
        for lane in range(LANES):
            act = W[R_ACT, lane] != 0.0
            P = _params(W, R_P, lane)
            N = _params(W, R_N, lane)
            C = _controller(W, lane)
            lim = P[_TAU]
            x = (
                W[R_X, lane], W[R_X + 1, lane], W[R_X + 2, lane], W[R_X + 3, lane], W[R_X + 4, lane],
                W[R_X + 5, lane], W[R_X + 6, lane], W[R_X + 7, lane], W[R_X + 8, lane],
            )  # fmt: skip
            sg1, sg2, sg3 = sgn(x[3]), sgn(x[4]), sgn(x[5])
            far = not (abs(x[1]) < _SINCOS_LIBM and abs(x[2]) < _SINCOS_LIBM)
            cq2, sq2 = sincos_lanes(x[1])
            cq3, sq3 = sincos_lanes(x[2])
            m11, m22, m23, m32, m33, h1, h2, h3 = model_terms_trig(
                nominal, cq2, sq2, cq3, sq3, x[3], x[4], x[5], sg1, sg2, sg3, N
            )
            # The disturbance at chi (CTRL_DIST_CHI) is an acceleration: the torque M_nom(q_k) d_k, held
            # over the step, as _run_one's inertia_times (the same products; M does not depend on qd).
            dc = C[CTRL_DIST_CHI] != 0.0
            d1, d2, d3 = W[R_D, lane], W[R_D + 1, lane], W[R_D + 2, lane]
            W[R_D, lane] = m11 * d1 if dc else d1
            W[R_D + 1, lane] = m22 * d2 + m23 * d3 if dc else d2
            W[R_D + 2, lane] = m32 * d2 + m33 * d3 if dc else d3
            r1, r2, r3 = W[R_REF, lane], W[R_REF + 1, lane], W[R_REF + 2, lane]
            chi1, chi2, chi3, c1, c2, c3 = _linearizing_torque(
                C, m11, m22, m23, m32, m33, h1, h2, h3, x, r1, r2, r3,
                W[R_REF + 3, lane], W[R_REF + 4, lane], W[R_REF + 5, lane],
            )  # fmt: skip
            t1, t2, t3 = clip(c1, lim), clip(c2, lim), clip(c3, lim)
            if not same:  # the plant's own terms at the step's start (stage 1)
                pm11, pm22, pm23, pm32, pm33, ph1, ph2, ph3 = model_terms_trig(
                    plant, cq2, sq2, cq3, sq3, x[3], x[4], x[5], sg1, sg2, sg3, P
                )
            else:
                pm11, pm22, pm23, pm32, pm33, ph1, ph2, ph3 = m11, m22, m23, m32, m33, h1, h2, h3
            singular = pm11 == 0.0 or pm22 * pm33 - pm23 * pm32 == 0.0
            W[R_BAD, lane] = 1.0 if (act and (far or singular)) else W[R_BAD, lane]
            q1, q2, q3 = x[0], x[1], x[2]
            e1, e2, e3 = r1 - q1, r2 - q2, r3 - q3
            ae = abs(e1) + abs(e2) + abs(e3)
            se = e1 * e1 + e2 * e2 + e3 * e3
            tae = t * ae
            upd = act and k > 0
            a = R_M + M_IAE
            W[a, lane] = W[a, lane] + 0.5 * dt * (W[R_M + M_PAE, lane] + ae) if upd else W[a, lane]
            a = R_M + M_ISE
            W[a, lane] = W[a, lane] + 0.5 * dt * (W[R_M + M_PSE, lane] + se) if upd else W[a, lane]
            a = R_M + M_ITAE
            W[a, lane] = W[a, lane] + 0.5 * dt * (W[R_M + M_PTAE, lane] + tae) if upd else W[a, lane]
            W[R_M + M_PAE, lane] = ae if act else W[R_M + M_PAE, lane]
            W[R_M + M_PSE, lane] = se if act else W[R_M + M_PSE, lane]
            W[R_M + M_PTAE, lane] = tae if act else W[R_M + M_PTAE, lane]
            sat = abs(c1) > lim or abs(c2) > lim or abs(c3) > lim
            a = R_M + M_NSAT
            W[a, lane] = W[a, lane] + 1.0 if (act and sat) else W[a, lane]
            for j, (tj, qj, ej) in enumerate(((t1, q1, e1), (t2, q2, e2), (t3, q3, e3))):
                a = R_M + M_TMIN + j
                W[a, lane] = min(W[a, lane], tj) if act else W[a, lane]
                a = R_M + M_TMAX + j
                W[a, lane] = max(W[a, lane], tj) if act else W[a, lane]
                a = R_M + M_PK + j
                dev = (qj - W[R_M + M_Q0 + j, lane]) * W[R_M + M_SD + j, lane]
                W[a, lane] = max(W[a, lane], dev) if act else W[a, lane]
                a = R_M + M_LO + j
                out = abs(qj - W[R_M + M_RF + j, lane]) > W[R_M + M_BAND + j, lane]
                W[a, lane] = t if (act and out) else W[a, lane]
                a = R_M + M_E + j
                W[a, lane] = ej if act else W[a, lane]
            W[R_SG, lane], W[R_SG + 1, lane], W[R_SG + 2, lane] = sg1, sg2, sg3
            W[R_TRIG, lane], W[R_TRIG + 1, lane], W[R_TRIG + 2, lane], W[R_TRIG + 3, lane] = cq2, sq2, cq3, sq3
            W[R_TAU, lane], W[R_TAU + 1, lane], W[R_TAU + 2, lane] = t1, t2, t3
            W[R_CHI, lane], W[R_CHI + 1, lane], W[R_CHI + 2, lane] = chi1, chi2, chi3
            W[R_CMD, lane], W[R_CMD + 1, lane], W[R_CMD + 2, lane] = c1, c2, c3
            W[R_PRE, lane], W[R_PRE + 1, lane], W[R_PRE + 2, lane], W[R_PRE + 3, lane] = pm11, pm22, pm23, pm32
            W[R_PRE + 4, lane], W[R_PRE + 5, lane], W[R_PRE + 6, lane], W[R_PRE + 7, lane] = pm33, ph1, ph2, ph3
        for lane in range(LANES):
            if W[R_BAD, lane] != 0.0:
                return False
        if record:  # _run_one's rows at t_k (a loop of its own: the stores are scattered)
            for lane in range(m):
                if W[R_ACT, lane] != 0.0:
                    for j in range(3):
                        rec[i0 + lane, 0, k, j] = W[R_X + j, lane]
                        rec[i0 + lane, 1, k, j] = W[R_X + 3 + j, lane]
                        rec[i0 + lane, 2, k, j] = W[R_REF + j, lane]
                        rec[i0 + lane, 3, k, j] = W[R_D + j, lane]
                        rec[i0 + lane, 4, k, j] = W[R_CHI + j, lane]
                        rec[i0 + lane, 5, k, j] = W[R_CMD + j, lane]
                        rec[i0 + lane, 6, k, j] = W[R_TAU + j, lane]
        if k == n:
            break
        # RK4 stage 1: the step's own state, its torque held, the plant's terms computed above
        for lane in range(LANES):
            zmax = W[R_C + CTRL_ZMAX, lane]
            a1, a2, a3 = solve_block(
                W[R_PRE, lane], W[R_PRE + 1, lane], W[R_PRE + 2, lane], W[R_PRE + 3, lane], W[R_PRE + 4, lane],
                W[R_TAU, lane] + W[R_D, lane] - W[R_PRE + 5, lane],
                W[R_TAU + 1, lane] + W[R_D + 1, lane] - W[R_PRE + 6, lane],
                W[R_TAU + 2, lane] + W[R_D + 2, lane] - W[R_PRE + 7, lane],
            )  # fmt: skip
            kk = (
                W[R_X + 3, lane],
                W[R_X + 4, lane],
                W[R_X + 5, lane],
                a1,
                a2,
                a3,
                _zdot(W[R_X + 6, lane], W[R_REF, lane] - W[R_X, lane], zmax),
                _zdot(W[R_X + 7, lane], W[R_REF + 1, lane] - W[R_X + 1, lane], zmax),
                _zdot(W[R_X + 8, lane], W[R_REF + 2, lane] - W[R_X + 2, lane], zmax),
            )
            for j in range(9):
                W[R_K + j, lane] = kk[j]
                W[R_ACC + j, lane] = kk[j]
        # RK4 stages 2-4: the controller inside the right-hand side (_stage with held = False)
        for s in range(1, 4):
            hs = h if s == 3 else 0.5 * h
            weight = 1.0 if s == 3 else 2.0
            rr = R_REF + 6 * ((s + 1) // 2)
            for lane in range(LANES):
                act = W[R_ACT, lane] != 0.0
                P = _params(W, R_P, lane)
                N = _params(W, R_N, lane)
                C = _controller(W, lane)
                lim = P[_TAU]
                xs = (
                    W[R_X, lane] + hs * W[R_K, lane],
                    W[R_X + 1, lane] + hs * W[R_K + 1, lane],
                    W[R_X + 2, lane] + hs * W[R_K + 2, lane],
                    W[R_X + 3, lane] + hs * W[R_K + 3, lane],
                    W[R_X + 4, lane] + hs * W[R_K + 4, lane],
                    W[R_X + 5, lane] + hs * W[R_K + 5, lane],
                    W[R_X + 6, lane] + hs * W[R_K + 6, lane],
                    W[R_X + 7, lane] + hs * W[R_K + 7, lane],
                    W[R_X + 8, lane] + hs * W[R_K + 8, lane],
                )
                sg1, sg2, sg3 = W[R_SG, lane], W[R_SG + 1, lane], W[R_SG + 2, lane]
                far = not (abs(xs[1]) < _SINCOS_LIBM and abs(xs[2]) < _SINCOS_LIBM)
                c2, s2 = sincos_lanes(xs[1])
                c3, s3 = sincos_lanes(xs[2])
                m11, m22, m23, m32, m33, h1, h2, h3 = model_terms_trig(
                    nominal, c2, s2, c3, s3, xs[3], xs[4], xs[5], sg1, sg2, sg3, N
                )
                _, _, _, u1, u2, u3 = _linearizing_torque(
                    C, m11, m22, m23, m32, m33, h1, h2, h3, xs,
                    W[rr, lane], W[rr + 1, lane], W[rr + 2, lane], W[rr + 3, lane], W[rr + 4, lane], W[rr + 5, lane],
                )  # fmt: skip
                t1, t2, t3 = clip(u1, lim), clip(u2, lim), clip(u3, lim)
                if not same:
                    m11, m22, m23, m32, m33, h1, h2, h3 = model_terms_trig(
                        plant, c2, s2, c3, s3, xs[3], xs[4], xs[5], sg1, sg2, sg3, P
                    )
                singular = m11 == 0.0 or m22 * m33 - m23 * m32 == 0.0
                W[R_BAD, lane] = 1.0 if (act and (far or singular)) else W[R_BAD, lane]
                a1, a2, a3 = solve_block(
                    m11, m22, m23, m32, m33, t1 + W[R_D, lane] - h1, t2 + W[R_D + 1, lane] - h2,
                    t3 + W[R_D + 2, lane] - h3,
                )  # fmt: skip
                zmax = C[CTRL_ZMAX]
                kk = (
                    xs[3],
                    xs[4],
                    xs[5],
                    a1,
                    a2,
                    a3,
                    _zdot(xs[6], W[rr, lane] - xs[0], zmax),
                    _zdot(xs[7], W[rr + 1, lane] - xs[1], zmax),
                    _zdot(xs[8], W[rr + 2, lane] - xs[2], zmax),
                )
                for j in range(9):
                    W[R_K + j, lane] = kk[j]
                    W[R_ACC + j, lane] = W[R_ACC + j, lane] + weight * kk[j]
        for lane in range(LANES):
            if W[R_BAD, lane] != 0.0:
                return False
        # x + h/6 (k1 + 2 k2 + 2 k3 + k4), then _run_one's runaway check
        going = 0
        for lane in range(LANES):
            act = W[R_ACT, lane] != 0.0
            bad = False
            for j in range(9):
                v = W[R_X + j, lane] + h / 6.0 * W[R_ACC + j, lane]
                W[R_X + j, lane] = v
                bad |= not math.isfinite(v)
            for j in range(3, 6):
                bad |= abs(W[R_X + j, lane]) > DIVERGENCE_RATE
            stop = act and bad
            W[R_M + M_DIV, lane] = 1.0 if stop else W[R_M + M_DIV, lane]
            W[R_M + M_STEPS, lane] = k + 1.0 if stop else W[R_M + M_STEPS, lane]
            W[R_ACT, lane] = 0.0 if stop else W[R_ACT, lane]
            going += 1 if (act and not bad) else 0
        if going == 0:
            break
    for lane in range(m):
        i = i0 + lane
        if record and W[R_M + M_DIV, lane] != 0.0:  # the rows after a diverged run's last step, as _run_one
            for kk in range(int(W[R_M + M_STEPS, lane]), n + 1):
                for a in range(7):
                    for j in range(3):
                        rec[i, a, kk, j] = np.nan
        for j in range(MET_SIZE):
            met[i, j] = 0.0
        met[i, MET_IAE] = W[R_M + M_IAE, lane]
        met[i, MET_ISE] = W[R_M + M_ISE, lane]
        met[i, MET_ITAE] = W[R_M + M_ITAE, lane]
        met[i, MET_SAT] = W[R_M + M_NSAT, lane]
        met[i, MET_DIVERGED] = W[R_M + M_DIV, lane]
        for j in range(3):
            met[i, MET_TMIN + j] = W[R_M + M_TMIN + j, lane]
            met[i, MET_TMAX + j] = W[R_M + M_TMAX + j, lane]
            met[i, MET_PEAKDEV + j] = W[R_M + M_PK + j, lane]
            met[i, MET_LASTOUT + j] = W[R_M + M_LO + j, lane]
            met[i, MET_EFINAL + j] = W[R_M + M_E + j, lane]
        met[i, MET_STEPS] = W[R_M + M_STEPS, lane]
    return True


def _make_lane_kernel(plant: int, nominal: int, same: bool):
    """The batch kernel of one (plant model, nominal model, same parameters) case: the three are
    closure constants, which numba passes on to :func:`_run_chunk` as literals (a stable cache key)."""

    @njit(cache=True, parallel=True)
    def lane_batch(PP, NP, ctrl, ref, ref_idx, dist, dist_idx, q0, qd0, dt, n, record, rec, met, done):
        """All N runs, in chunks of LANES over the threads; ``done[c]``: chunk c ran (see _run_chunk)."""
        N = PP.shape[0]
        for c in prange(done.shape[0]):
            i0 = c * LANES
            m = min(LANES, N - i0)
            done[c] = _run_chunk(
                plant, nominal, same, PP, NP, ctrl, ref, ref_idx, dist, dist_idx, q0, qd0, dt, n, record, rec, met, i0, m,
            )  # fmt: skip

    return lane_batch


_LANE_KERNELS: dict[tuple[int, int, bool], object] = {}


def lane_kernel(plant_model: int, nom_model: int, same: bool):
    """The lane batch kernel of one case (compiled on first use, as ``closed_loop_kernel``)."""
    key = (int(plant_model), int(nom_model), bool(same))
    kernel = _LANE_KERNELS.get(key)
    if kernel is None:
        kernel = _LANE_KERNELS[key] = _make_lane_kernel(*key)
    return kernel
