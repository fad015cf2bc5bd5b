"""Compiled (numba) kernels: the one place where the equations of motion are evaluated.

Everything that simulates the arm (the Python model classes, the closed-loop and batch
runners, the Gymnasium environments, the tuners) ends up in these functions.

Conventions
-----------
* ``P`` is a kernel parameter vector (:func:`kernel_params`): the physical parameters in
  :data:`arm3dof.model.params.PARAM_FIELDS` order, then derived coefficients.
* ``model`` is :data:`THESIS` (0) or :data:`RIGID_BODY` (1).
* Both models have the inertia block structure M01 = M02 = M10 = M20 = 0, so every
  term function returns ``(m11, m22, m23, m32, m33, h1, h2, h3)`` where ``h`` collects
  everything but ``M qdd``: velocity products, gravity and friction, so that
  ``tau = M qdd + h``.
* Coulomb friction uses a sign vector ``sg`` supplied by the caller. The integrators
  evaluate ``sg = sign(qd)`` once at the start of every integration step and hold it over
  the RK4 stages (see :func:`closed_loop_batch`), so that the right-hand side is smooth
  inside a step and plant and controller always see the same friction direction.

Compilation
-----------
The batch kernel is built per (plant model, nominal model) pair
(:func:`closed_loop_kernel`): the ids are closure constants, which numba passes on as
literal ints, so :func:`model_terms_trig` is compiled, branch pruned, for the one model
each call needs, and a command compiles only the pair it runs. ``inline="always"``
(numba's own inliner, whose cost grows with the caller's size times the number of sites)
is kept for the RK4 stage functions, with one call site of :func:`_stage` (the four stages
are a loop); the model terms are ordinary calls that LLVM inlines. The parameter vector is
handed to :func:`model_terms_trig` as a tuple everywhere (:func:`batch_terms` too), so one
compiled version serves every caller. The float64 operations are the same, in the same
order, as a single generic kernel's, so the results are too, bit for bit
(``arm3dof report --check`` and ``tests/test_reproducibility.py`` check it).

The thesis model's continuous-control runs (everything but sampled control), with the
disturbance as a torque or at chi, go to the lane kernels of :mod:`arm3dof.model._lanes`
(:func:`_run_lanes`): four runs side by side in vector instructions, the same operations per
run, so the same bits, in half the time. tune-pid then compiles only those: about 12 s cold
(2 cores, AMD EPYC Zen 2; ``benchmarks/bench_compile.py``).

Speed
-----
Three things decide the speed of the RK4 loop (:func:`_run_one`; the lanes follow the first two),
measured by ``benchmarks/bench_core.py``, ``benchmarks/bench_lanes.py`` and
``benchmarks/bench_tune_pid.py``:

* **No arrays inside the loop.** Parameters, controller vector and state are tuples
  (``to_fixed_tuple``) and each stage returns a tuple: an array handed to an inlined
  function is reference counted with atomic instructions at every stage, which cost more
  than the arithmetic and stalled the pipeline.
* **No libm calls.** The sines and cosines of q2 and q3 come from :func:`sincos`, fdlibm's
  polynomials in plain float64 operations: a call to libm's ``sincos`` clobbers every vector
  register, so the loop spilled its state around each of its eight calls per step. The
  result is within 1 ulp, as libm's, and the same on every CPU and C library.
* **Lanes.** One run's stages are a chain of dependent scalar operations; four runs in one
  vector loop do four times the work per instruction (:mod:`arm3dof.model._lanes`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numba.np.unsafe.ndarray import to_fixed_tuple

from arm3dof._jit import notify_if_compiling
from arm3dof.model._rigid_body_terms import rb_terms

THESIS = 0
RIGID_BODY = 1

# Indices into P.
_D1, _A2, _A3, _M1, _M2, _M3, _R1, _G, _FV, _FS, _TAU = range(11)

# Controller vector layout (see closed_loop_batch).
CTRL_SIZE = 17
CTRL_MODE, CTRL_KP, CTRL_KI, CTRL_KD, CTRL_DERR, CTRL_ZMAX, CTRL_U0, CTRL_SAMPLED, CTRL_DIST_CHI = (
    0,
    1,
    4,
    7,
    10,
    11,
    12,
    15,
    16,
)
MODE_OPEN_LOOP = 0  # tau = u0 (constant torque, no feedback)
MODE_FL_LINEAR = 1  # feedback linearization + chi = kp e + ki int(e) + kd (derr rd - qd)

# Metric vector layout (per simulation) filled by closed_loop_batch.
MET_SIZE = 24
(MET_IAE, MET_ISE, MET_ITAE, MET_SAT, MET_DIVERGED, MET_TMIN, MET_TMAX, MET_PEAKDEV, MET_LASTOUT, MET_EFINAL) = (
    0,
    1,
    2,
    3,
    4,
    5,
    8,
    11,
    14,
    17,
)
MET_STEPS = 20  # number of steps actually simulated

# Accumulators of the sampled (torque-held) batches, per plant: advance_held's.
ACC_SIZE = 13
ACC_IAE, ACC_PREV_AE, ACC_SAT, ACC_DIVERGED, ACC_PEAK, ACC_LASTOUT, ACC_TAUPEAK = 0, 1, 2, 3, 4, 7, 10
DIVERGENCE_RATE = 1.0e4  # [rad/s] joint rate treated as a runaway state


# Derived coefficients of the thesis model, stored after the 11 physical parameters in
# the kernel parameter vector (see kernel_params), so that the hot loop does not form
# the same products of masses and lengths at every stage.
_NCOEF = 12
KERNEL_PARAM_SIZE = 11 + _NCOEF
_KA0, _KA1, _KA2, _KA3, _KB0, _KB1, _KE0, _KF0, _KG1, _KG2, _KH1, _KJ1 = range(11, 11 + _NCOEF)


@njit(cache=True)
def kernel_params(P):
    """The kernel parameter vector: ``P`` (11 entries) followed by derived coefficients."""
    a2 = P[_A2]
    a3 = P[_A3]
    m1 = P[_M1]
    m2 = P[_M2]
    m3 = P[_M3]
    r1 = P[_R1]
    g = P[_G]
    out = np.empty(KERNEL_PARAM_SIZE)
    for j in range(11):  # a loop, not a slice assignment: that compiles numba's shape-error path (3 s)
        out[j] = P[j]
    out[_KA0] = m1 * r1**2
    out[_KA1] = m2 * a2**2 / 4.0 + m3 * a2**2
    out[_KA2] = m3 * a3**2 / 4.0
    out[_KA3] = m2 * a2 * a3 / 2.0
    out[_KB0] = m2 * a2**2 / 4.0 + m3 * a2**2 + m3 * a3**2 / 4.0
    out[_KB1] = m3 * a2 * a3
    out[_KE0] = m3 * a3**2 / 4.0
    out[_KF0] = m3 * a3**2 / 3.0
    out[_KG1] = m2 * a2 * g / 2.0 + m3 * a2 * g
    out[_KG2] = m3 * a3 * g / 2.0
    out[_KH1] = m3 * a2**2 / 4.0
    out[_KJ1] = m2 * a2 * a3
    return out


@njit(cache=True, inline="always")
def thesis_terms(c2, s2, c3, s3, qd1, qd2, qd3, sg1, sg2, sg3, P):
    """Appendix B ``fcn1``/``fcn2`` (thesis eqs. 3.73-3.76), term by term.

    Written with the coefficients of :func:`kernel_params` (e.g. A1 = m2 a2^2/4 + m3 a2^2
    multiplies c2^2 in m11 and sin(2 q2) in b11) and with the trigonometric functions of
    multiple angles formed from those of q2 and q3. ``tests/test_dynamics.py`` checks it
    against a literal transcription of the appendix code:

        m11 = m1 r1^2 + m2 a2^2 C2^2/4 + m3 a3^2 C23^2/4 + m3 a2^2 C2^2 + m2 a2 a3 C2 C23/2
        m22 = m2 a2^2/4 + m3 a2^2 + m3 a3^2/4 + m3 a2 a3 C3,  m23 = m3 a2 a3 C3/2 + m3 a3^2/4
        m32 = -m23,  m33 = m3 a3^2/3
        b11 = (-m2 a2^2 S(2q2)/4 - m3 a2^2 S(2q2) - m3 a2 a3 S(2q2+q3) - m3 a2^2 S(2q2+2q3)/4) qd1 qd2
              + (-m3 a2 a3 C2 S23 - m3 a3^2 S(2q2+2q3)/4) qd1 qd3
        b21 = -m2 a2 a3 S3 qd2 qd3,  b31 = m3 a2 a3 S3/2 qd2 qd3
        c21 = (m2 a2^2 S(2q2)/8 + m3 a2^2 S(2q2)/2 + a2 a3 m3 S(2q2+q3)/2 + m3 a3^2 S(2q2+2q3)/8) qd1^2
              - m3 a2 a3 S3/2 qd3 + Fv qd2 + Fs sgn(qd2)
        c31 = (m3 a3 S23 a2 C2/2 + m3 a3 S23 a3 C23/4) qd2^2 + Fv qd3 + Fs sgn(qd3)
    """
    fv = P[_FV]
    fs = P[_FS]
    A1 = P[_KA1]
    A2 = P[_KA2]
    B1 = P[_KB1]
    c23 = c2 * c3 - s2 * s3
    s23 = s2 * c3 + c2 * s3
    s2q2 = 2.0 * s2 * c2  # sin(2 q2)
    c2q2 = c2 * c2 - s2 * s2  # cos(2 q2)
    s2q2q3 = s2q2 * c3 + c2q2 * s3  # sin(2 q2 + q3)
    s2q23 = 2.0 * s23 * c23  # sin(2 (q2 + q3))
    m11 = P[_KA0] + A1 * c2 * c2 + A2 * c23 * c23 + P[_KA3] * c2 * c23
    m22 = P[_KB0] + B1 * c3
    m23 = 0.5 * B1 * c3 + P[_KE0]
    m33 = P[_KF0]
    g2 = P[_KG1] * c2 + P[_KG2] * c23
    g3 = P[_KG2] * c23
    b1 = (-A1 * s2q2 - B1 * s2q2q3 - P[_KH1] * s2q23) * qd1 * qd2 + (-B1 * c2 * s23 - A2 * s2q23) * qd1 * qd3
    b2 = -P[_KJ1] * s3 * qd2 * qd3
    b3 = 0.5 * B1 * s3 * qd2 * qd3
    cc1 = fv * qd1 + fs * sg1
    cc2 = 0.5 * (A1 * s2q2 + B1 * s2q2q3 + A2 * s2q23) * qd1 * qd1 - 0.5 * B1 * s3 * qd3 + fv * qd2 + fs * sg2
    cc3 = (0.5 * B1 * c2 + A2 * c23) * s23 * qd2 * qd2 + fv * qd3 + fs * sg3
    return m11, m22, m23, -m23, m33, b1 + cc1, b2 + cc2 + g2, b3 + cc3 + g3


@njit(cache=True)
def model_terms(model, q2, q3, qd1, qd2, qd3, sg1, sg2, sg3, P):
    """``(m11, m22, m23, m32, m33, h1, h2, h3)`` of either model at one state."""
    c2, s2 = sincos(q2)
    c3, s3 = sincos(q3)
    return model_terms_trig(model, c2, s2, c3, s3, qd1, qd2, qd3, sg1, sg2, sg3, P)


@njit(cache=True)
def model_terms_trig(model, c2, s2, c3, s3, qd1, qd2, qd3, sg1, sg2, sg3, P):
    """:func:`model_terms` from the sines and cosines of q2 and q3."""
    if model == THESIS:
        return thesis_terms(c2, s2, c3, s3, qd1, qd2, qd3, sg1, sg2, sg3, P)
    m11, m22, m23, m33, h1, h2, h3 = rb_terms(c2, s2, c3, s3, qd1, qd2, qd3, P)
    fv = P[_FV]
    fs = P[_FS]
    return (
        m11,
        m22,
        m23,
        m23,
        m33,
        h1 + fv * qd1 + fs * sg1,
        h2 + fv * qd2 + fs * sg2,
        h3 + fv * qd3 + fs * sg3,
    )


@njit(cache=True, inline="always")
def solve_block(m11, m22, m23, m32, m33, r1, r2, r3):
    """Solve M x = r for the block-structured inertia matrix."""
    det = m22 * m33 - m23 * m32
    return r1 / m11, (m33 * r2 - m23 * r3) / det, (m22 * r3 - m32 * r2) / det


# sin and cos of a joint angle, compiled into the kernels (no libm call): fdlibm's kernels
# k_sin.c and k_cos.c (FreeBSD msun) and the medium-size argument reduction of e_rem_pio2.c,
#   Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
#   Developed at SunPro, a Sun Microsystems, Inc. business.
#   Permission to use, copy, modify, and distribute this software is freely granted,
#   provided that this notice is preserved.
# A call to libm's sincos clobbers every vector register, so the RK4 loop spilled and reloaded
# its whole state around each of its eight calls per step; these are plain float64 operations,
# the same on every CPU and C library. Error below 1 ulp, as libm's, for |x| < 1e5 rad (a
# runaway angle beyond that falls back to libm).
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
_INVPIO2 = 6.36619772367581382433e-01  # 2/pi
_PIO2_1 = 1.57079632673412561417e00  # first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # next 33 bits
_PIO2_2T = 2.02226624879595063154e-21  # pi/2 - (_PIO2_1 + _PIO2_2)
_PIO4 = 7.85398163397448278999e-01
_SINCOS_LIBM = 1.0e5  # [rad] beyond this (or not finite): libm


@njit(cache=True, inline="always")
def _ksin(x, y):
    """sin(x + y) for |x| <= pi/4, y the tail of x (fdlibm __kernel_sin, iy = 1)."""
    z = x * x
    v = z * x
    r = _S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


@njit(cache=True, inline="always")
def _kcos(x, y):
    """cos(x + y) for |x| <= pi/4, y the tail of x (fdlibm __kernel_cos)."""
    z = x * x
    w = z * z
    r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


@njit(cache=True, inline="always")
def rem_pio2(x, fn):
    """``(y0, y1)`` with x = fn pi/2 + (y0 + y1): Cody-Waite reduction, pi/2 in three parts
    (fn * _PIO2_1 is exact), for the whole number ``fn`` nearest to x / (pi/2)."""
    t = x - fn * _PIO2_1
    w = fn * _PIO2_2
    r = t - w
    w = fn * _PIO2_2T - ((t - r) - w)
    y0 = r - w
    return y0, (r - y0) - w


@njit(cache=True, inline="always")
def sincos(x):
    """``(cos(x), sin(x))`` of a float64, in plain float64 operations (see the note above)."""
    if abs(x) <= _PIO4:
        return _kcos(x, 0.0), _ksin(x, 0.0)
    if not abs(x) < _SINCOS_LIBM:
        return math.cos(x), math.sin(x)
    fn = math.floor(x * _INVPIO2 + 0.5)
    y0, y1 = rem_pio2(x, fn)
    c = _kcos(y0, y1)
    s = _ksin(y0, y1)
    n = int(fn) & 3
    if n == 0:
        return c, s
    if n == 1:
        return -s, c
    if n == 2:
        return -c, -s
    return s, -c


@njit(cache=True, inline="always")
def sgn(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return 0.0


@njit(cache=True, inline="always")
def clip(x, lim):
    if x > lim:
        return lim
    if x < -lim:
        return -lim
    return x


def _make_batch_terms(model: int):
    @njit(cache=True)
    def batch_terms_of(Q, QD, SG, P, M_out, h_out):
        T = to_fixed_tuple(P, KERNEL_PARAM_SIZE)
        for i in range(Q.shape[0]):
            c2, s2 = sincos(Q[i, 1])
            c3, s3 = sincos(Q[i, 2])
            m11, m22, m23, m32, m33, h1, h2, h3 = model_terms_trig(
                model, c2, s2, c3, s3, QD[i, 0], QD[i, 1], QD[i, 2], SG[i, 0], SG[i, 1], SG[i, 2], T
            )
            M_out[i, 0, 0] = m11
            M_out[i, 0, 1] = 0.0
            M_out[i, 0, 2] = 0.0
            M_out[i, 1, 0] = 0.0
            M_out[i, 1, 1] = m22
            M_out[i, 1, 2] = m23
            M_out[i, 2, 0] = 0.0
            M_out[i, 2, 1] = m32
            M_out[i, 2, 2] = m33
            h_out[i, 0] = h1
            h_out[i, 1] = h2
            h_out[i, 2] = h3

    return batch_terms_of


_BATCH_TERMS = {THESIS: _make_batch_terms(THESIS), RIGID_BODY: _make_batch_terms(RIGID_BODY)}


def batch_terms(model, Q, QD, SG, P, M_out, h_out):
    """Fill ``M_out`` (n, 3, 3) and ``h_out`` (n, 3) for n states (used by the Python API).

    One compiled function per model, whose id is a closure constant as in
    :func:`closed_loop_kernel`: it reuses the simulation kernels' compiled
    :func:`model_terms_trig` (same literal model id, ``P`` as a tuple) instead of
    compiling a generic one (2 s more on tune-pid's first run).
    """
    if np.shape(P) != (KERNEL_PARAM_SIZE,):
        raise ValueError(f"P must have shape ({KERNEL_PARAM_SIZE},), got {np.shape(P)}")
    # as_kernel_array: one signature whether or not an input is a read-only view
    _BATCH_TERMS[int(model)](as_kernel_array(Q), as_kernel_array(QD), as_kernel_array(SG), P, M_out, h_out)


@njit(cache=True, inline="always")
def inertia_times(model, P, c2, s2, c3, s3, a1, a2, a3):
    """M(q) a of either model, from the sines and cosines of q2 and q3 (the block structure written out)."""
    m11, m22, m23, m32, m33, _h1, _h2, _h3 = model_terms_trig(model, c2, s2, c3, s3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, P)
    return m11 * a1, m22 * a2 + m23 * a3, m32 * a2 + m33 * a3


@njit(cache=True, inline="always")
def plant_accel(model, P, q2, q3, qd1, qd2, qd3, sg1, sg2, sg3, t1, t2, t3):
    m11, m22, m23, m32, m33, h1, h2, h3 = model_terms(model, q2, q3, qd1, qd2, qd3, sg1, sg2, sg3, P)
    return solve_block(m11, m22, m23, m32, m33, t1 - h1, t2 - h2, t3 - h3)


@njit(cache=True)
def step_held(model, P, x, tau, dist, dt, n_sub):
    """Advance the plant ``n_sub`` RK4 steps of ``dt`` with torque held (sampled control).

    ``x`` = (q1, q2, q3, qd1, qd2, qd3) is updated in place. ``tau`` is saturated at the
    plant's limit; ``dist[k]`` (shape (n_sub, 3)) is the disturbance torque added during
    sub-step k. The Coulomb sign is held over each step, as in :func:`closed_loop_batch`.
    Returns the saturated torque as a tuple.
    """
    lim = P[_TAU]
    t1 = clip(tau[0], lim)
    t2 = clip(tau[1], lim)
    t3 = clip(tau[2], lim)
    q1, q2, q3, v1, v2, v3 = x[0], x[1], x[2], x[3], x[4], x[5]
    h = dt
    for ks in range(n_sub):
        u1 = t1 + dist[ks, 0]
        u2 = t2 + dist[ks, 1]
        u3 = t3 + dist[ks, 2]
        s1 = sgn(v1)
        s2 = sgn(v2)
        s3 = sgn(v3)
        a1, a2, a3 = plant_accel(model, P, q2, q3, v1, v2, v3, s1, s2, s3, u1, u2, u3)
        k1q1, k1q2, k1q3, k1v1, k1v2, k1v3 = v1, v2, v3, a1, a2, a3
        b1, b2, b3 = plant_accel(
            model,
            P,
            q2 + 0.5 * h * k1q2,
            q3 + 0.5 * h * k1q3,
            v1 + 0.5 * h * k1v1,
            v2 + 0.5 * h * k1v2,
            v3 + 0.5 * h * k1v3,
            s1,
            s2,
            s3,
            u1,
            u2,
            u3,
        )
        k2q1, k2q2, k2q3 = v1 + 0.5 * h * k1v1, v2 + 0.5 * h * k1v2, v3 + 0.5 * h * k1v3
        c1, c2, c3 = plant_accel(
            model,
            P,
            q2 + 0.5 * h * k2q2,
            q3 + 0.5 * h * k2q3,
            v1 + 0.5 * h * b1,
            v2 + 0.5 * h * b2,
            v3 + 0.5 * h * b3,
            s1,
            s2,
            s3,
            u1,
            u2,
            u3,
        )
        k3q1, k3q2, k3q3 = v1 + 0.5 * h * b1, v2 + 0.5 * h * b2, v3 + 0.5 * h * b3
        d1, d2, d3 = plant_accel(
            model,
            P,
            q2 + h * k3q2,
            q3 + h * k3q3,
            v1 + h * c1,
            v2 + h * c2,
            v3 + h * c3,
            s1,
            s2,
            s3,
            u1,
            u2,
            u3,
        )
        k4q1, k4q2, k4q3 = v1 + h * c1, v2 + h * c2, v3 + h * c3
        q1 = q1 + h / 6.0 * (k1q1 + 2.0 * k2q1 + 2.0 * k3q1 + k4q1)
        q2 = q2 + h / 6.0 * (k1q2 + 2.0 * k2q2 + 2.0 * k3q2 + k4q2)
        q3 = q3 + h / 6.0 * (k1q3 + 2.0 * k2q3 + 2.0 * k3q3 + k4q3)
        v1 = v1 + h / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        v2 = v2 + h / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        v3 = v3 + h / 6.0 * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
    x[0], x[1], x[2], x[3], x[4], x[5] = q1, q2, q3, v1, v2, v3
    return t1, t2, t3


@njit(cache=True, inline="always")
def runaway(x, n):
    """True when one of the first ``n`` state entries is not finite or a joint rate x[3..5]
    exceeds ``DIVERGENCE_RATE`` (the run is then stopped and counted as diverged)."""
    bad = False
    for j in range(n):
        if not math.isfinite(x[j]):
            bad = True
    for j in range(3, 6):
        if abs(x[j]) > DIVERGENCE_RATE:
            bad = True
    return bad


@njit(cache=True, inline="always")
def _linearizing_torque(C, m11, m22, m23, m32, m33, h1, h2, h3, x, r1, r2, r3, rd1, rd2, rd3):
    """Synthetic control chi and commanded torque from the nominal terms ``M``, ``h`` at state ``x``.

    ``MODE_FL_LINEAR``: chi_i = kp_i e_i + ki_i z_i + kd_i (derr * rd_i - qd_i) with
    e = r - q and z = int e (eq. 4.32 for derr = 1, the MPC law of eq. 4.22 for
    kp = alpha, ki = 0, kd = beta, derr = 0), then feedback linearization with the
    nominal model (eq. 4.2): tau = M_nom(q) chi + h_nom(q, qd). ``MODE_OPEN_LOOP``: tau = u0.
    """
    if C[CTRL_MODE] == MODE_OPEN_LOOP:
        return 0.0, 0.0, 0.0, C[CTRL_U0], C[CTRL_U0 + 1], C[CTRL_U0 + 2]
    derr = C[CTRL_DERR]
    chi1 = C[CTRL_KP] * (r1 - x[0]) + C[CTRL_KI] * x[6] + C[CTRL_KD] * (derr * rd1 - x[3])
    chi2 = C[CTRL_KP + 1] * (r2 - x[1]) + C[CTRL_KI + 1] * x[7] + C[CTRL_KD + 1] * (derr * rd2 - x[4])
    chi3 = C[CTRL_KP + 2] * (r3 - x[2]) + C[CTRL_KI + 2] * x[8] + C[CTRL_KD + 2] * (derr * rd3 - x[5])
    return chi1, chi2, chi3, m11 * chi1 + h1, m22 * chi2 + m23 * chi3 + h2, m32 * chi2 + m33 * chi3 + h3


@njit(cache=True, inline="always")
def _zdot(z, e, zmax):
    # Integrator clamping (conditional integration): stop integrating outwards at +-zmax.
    if (z >= zmax and e > 0.0) or (z <= -zmax and e < 0.0):
        return 0.0
    return e


@njit(cache=True, inline="always")
def _stage(plant_model, P, nom_model, N, C, x, c2, s2, c3, s3, r, sg1, sg2, sg3, d, held, tau, same, pre, first):
    """State derivative of x = (q, qd, z) at one RK4 stage (a 9-tuple, as ``x``).

    ``P``, ``N``, ``C`` (plant and nominal parameters, controller vector) are tuples and the
    state is a tuple: nothing in the RK4 loop is an array, so numba's inliner adds no
    reference counting to it (atomic operations that cost more than the arithmetic).
    ``r`` = (r, rdot) of the stage, ``d`` the disturbance torque of the step. ``held``:
    the plant receives ``tau`` (the torque computed at the step's start: sampled control,
    and the first stage, which sees exactly that state). ``same`` (plant and nominal model
    identical: same id, same parameter vector): the plant's M and h are the very numbers the
    feedback linearization just computed, so they are reused (bit-identical, half the work).
    ``first``: the first stage, whose state is the step's own; ``pre`` holds the nominal terms the
    controller was just evaluated with at that state, and with ``same`` they are the plant's too.
    """
    if held:
        t1, t2, t3 = tau
        if same and first:
            m11, m22, m23, m32, m33, h1, h2, h3 = pre
        else:
            m11, m22, m23, m32, m33, h1, h2, h3 = model_terms_trig(
                plant_model, c2, s2, c3, s3, x[3], x[4], x[5], sg1, sg2, sg3, P
            )
    else:
        m11, m22, m23, m32, m33, h1, h2, h3 = model_terms_trig(
            nom_model, c2, s2, c3, s3, x[3], x[4], x[5], sg1, sg2, sg3, N
        )
        _, _, _, u1, u2, u3 = _linearizing_torque(
            C, m11, m22, m23, m32, m33, h1, h2, h3, x, r[0], r[1], r[2], r[3], r[4], r[5]
        )
        lim = P[_TAU]
        t1, t2, t3 = clip(u1, lim), clip(u2, lim), clip(u3, lim)
        if not same:
            m11, m22, m23, m32, m33, h1, h2, h3 = model_terms_trig(
                plant_model, c2, s2, c3, s3, x[3], x[4], x[5], sg1, sg2, sg3, P
            )
    a1, a2, a3 = solve_block(m11, m22, m23, m32, m33, t1 + d[0] - h1, t2 + d[1] - h2, t3 + d[2] - h3)
    zmax = C[CTRL_ZMAX]
    return (
        x[3],
        x[4],
        x[5],
        a1,
        a2,
        a3,
        _zdot(x[6], r[0] - x[0], zmax),
        _zdot(x[7], r[1] - x[1], zmax),
        _zdot(x[8], r[2] - x[2], zmax),
    )


@njit(cache=True, inline="always")
def _plus(x, a, k):
    """x + a k for 9-tuples: the RK4 stage states, x + (a) k in this order of operations, and the
    sum k1 + 2 k2 + 2 k3 + k4, accumulated left to right."""
    return (
        x[0] + a * k[0],
        x[1] + a * k[1],
        x[2] + a * k[2],
        x[3] + a * k[3],
        x[4] + a * k[4],
        x[5] + a * k[5],
        x[6] + a * k[6],
        x[7] + a * k[7],
        x[8] + a * k[8],
    )


@njit(cache=True, inline="always")
def _ref_at(ref, j):
    return ref[j, 0], ref[j, 1], ref[j, 2], ref[j, 3], ref[j, 4], ref[j, 5]


@njit(cache=True)
def _run_one(plant_model, PP, nom_model, NP, ctrl, ref, dist, q0, qd0, dt, n, record, rec, met):
    # Parameters, controller and state as tuples (see _stage): values in registers, no arrays.
    P = to_fixed_tuple(PP, KERNEL_PARAM_SIZE)
    N = to_fixed_tuple(NP, KERNEL_PARAM_SIZE)
    C = to_fixed_tuple(ctrl, CTRL_SIZE)
    x = (q0[0], q0[1], q0[2], qd0[0], qd0[1], qd0[2], 0.0, 0.0, 0.0)
    dist_chi = C[CTRL_DIST_CHI] != 0.0
    lim = P[_TAU]
    use_held = C[CTRL_SAMPLED] != 0.0
    same = plant_model == nom_model
    for j in range(KERNEL_PARAM_SIZE):
        if P[j] != N[j]:
            same = False
    # Running metrics live in locals (registers) and are stored into met once at the end.
    iae = 0.0
    ise = 0.0
    itae = 0.0
    nsat = 0.0
    tmin1 = tmin2 = tmin3 = np.inf
    tmax1 = tmax2 = tmax3 = -np.inf
    pk1 = pk2 = pk3 = -np.inf
    lo1 = lo2 = lo3 = 0.0
    e1 = e2 = e3 = 0.0
    rf1, rf2, rf3 = ref[2 * n, 0], ref[2 * n, 1], ref[2 * n, 2]
    st1, st2, st3 = rf1 - q0[0], rf2 - q0[1], rf3 - q0[2]
    sd1, sd2, sd3 = sgn(st1), sgn(st2), sgn(st3)
    band1, band2, band3 = 0.02 * abs(st1), 0.02 * abs(st2), 0.02 * abs(st3)
    prev_ae = 0.0
    prev_se = 0.0
    prev_tae = 0.0
    steps = n
    diverged = 0.0
    h = dt
    for k in range(n + 1):
        t = k * dt
        j0 = 2 * k
        r0 = _ref_at(ref, j0)
        sg1, sg2, sg3 = sgn(x[3]), sgn(x[4]), sgn(x[5])
        cq2, sq2 = sincos(x[1])
        cq3, sq3 = sincos(x[2])
        if dist_chi:  # an acceleration added to chi: the torque M_nom(q_k) d_k, held over the step
            d = inertia_times(nom_model, N, cq2, sq2, cq3, sq3, dist[k, 0], dist[k, 1], dist[k, 2])
        else:
            d = (dist[k, 0], dist[k, 1], dist[k, 2])
        pre = model_terms_trig(nom_model, cq2, sq2, cq3, sq3, x[3], x[4], x[5], sg1, sg2, sg3, N)
        m11, m22, m23, m32, m33, h1, h2, h3 = pre
        chi1, chi2, chi3, c1, c2, c3 = _linearizing_torque(
            C, m11, m22, m23, m32, m33, h1, h2, h3, x, r0[0], r0[1], r0[2], r0[3], r0[4], r0[5]
        )
        tau = (clip(c1, lim), clip(c2, lim), clip(c3, lim))
        t1, t2, t3 = tau
        if record:
            for j in range(3):
                rec[0, k, j] = x[j]
                rec[1, k, j] = x[3 + j]
                rec[2, k, j] = r0[j]
                rec[3, k, j] = d[j]
            rec[4, k, 0] = chi1
            rec[4, k, 1] = chi2
            rec[4, k, 2] = chi3
            rec[5, k, 0] = c1
            rec[5, k, 1] = c2
            rec[5, k, 2] = c3
            rec[6, k, 0] = t1
            rec[6, k, 1] = t2
            rec[6, k, 2] = t3
        # Running metrics (trapezoid rule as the thesis's EvalObj, eq. 4.31).
        q1, q2, q3 = x[0], x[1], x[2]
        e1, e2, e3 = r0[0] - q1, r0[1] - q2, r0[2] - q3
        ae = abs(e1) + abs(e2) + abs(e3)
        se = e1 * e1 + e2 * e2 + e3 * e3
        tae = t * ae
        if k > 0:
            iae += 0.5 * dt * (prev_ae + ae)
            ise += 0.5 * dt * (prev_se + se)
            itae += 0.5 * dt * (prev_tae + tae)
        prev_ae, prev_se, prev_tae = ae, se, tae
        if abs(c1) > lim or abs(c2) > lim or abs(c3) > lim:
            nsat += 1.0
        tmin1 = min(tmin1, t1)
        tmin2 = min(tmin2, t2)
        tmin3 = min(tmin3, t3)
        tmax1 = max(tmax1, t1)
        tmax2 = max(tmax2, t2)
        tmax3 = max(tmax3, t3)
        pk1 = max(pk1, (q1 - q0[0]) * sd1)
        pk2 = max(pk2, (q2 - q0[1]) * sd2)
        pk3 = max(pk3, (q3 - q0[2]) * sd3)
        if abs(q1 - rf1) > band1:
            lo1 = t
        if abs(q2 - rf2) > band2:
            lo2 = t
        if abs(q3 - rf3) > band3:
            lo3 = t
        if k == n:
            break
        # RK4 over (q, qd, z); sign of qd and the disturbance held over the step. Stage 1
        # sees exactly the state and reference the controller was just evaluated at, so
        # its (saturated) torque is reused rather than computed again. The four stages are a
        # loop with one call site of _stage: numba's inliner copies a function into every
        # site, and four copies of it took half of this kernel's compile time (the loop runs
        # no slower: benchmarks/bench_kernel_loop.py). k1 + 2 k2 + 2 k3 + k4 is accumulated
        # left to right, as written.
        kk = x
        acc = x
        for s in range(4):
            if s == 0:
                xs = x
                c2_, s2_, c3_, s3_ = cq2, sq2, cq3, sq3
                rs = r0
                held = True
            else:
                xs = _plus(x, h if s == 3 else 0.5 * h, kk)
                c2_, s2_ = sincos(xs[1])
                c3_, s3_ = sincos(xs[2])
                rs = _ref_at(ref, j0 + (s + 1) // 2)
                held = use_held
            kk = _stage(
                plant_model, P, nom_model, N, C, xs, c2_, s2_, c3_, s3_, rs, sg1, sg2, sg3, d, held, tau, same, pre,
                s == 0,
            )  # fmt: skip
            if s == 0:
                acc = kk
            else:
                acc = _plus(acc, 1.0 if s == 3 else 2.0, kk)
        x = _plus(x, h / 6.0, acc)
        if runaway(x, 9):
            diverged = 1.0
            steps = k + 1
            if record:
                for kk in range(k + 1, n + 1):
                    for a in range(7):
                        for j in range(3):
                            rec[a, kk, j] = np.nan
            break
    for j in range(MET_SIZE):
        met[j] = 0.0
    met[MET_IAE] = iae
    met[MET_ISE] = ise
    met[MET_ITAE] = itae
    met[MET_SAT] = nsat
    met[MET_DIVERGED] = diverged
    met[MET_TMIN] = tmin1
    met[MET_TMIN + 1] = tmin2
    met[MET_TMIN + 2] = tmin3
    met[MET_TMAX] = tmax1
    met[MET_TMAX + 1] = tmax2
    met[MET_TMAX + 2] = tmax3
    met[MET_PEAKDEV] = pk1
    met[MET_PEAKDEV + 1] = pk2
    met[MET_PEAKDEV + 2] = pk3
    met[MET_LASTOUT] = lo1
    met[MET_LASTOUT + 1] = lo2
    met[MET_LASTOUT + 2] = lo3
    met[MET_EFINAL] = e1
    met[MET_EFINAL + 1] = e2
    met[MET_EFINAL + 2] = e3
    met[MET_STEPS] = steps


@njit(cache=True)
def run_held_steps(model, P, x, tau, dist, k0, m, dt, q_out, qd_out):
    """``m`` steps of :func:`step_held` from step ``k0``, torque ``tau`` held, disturbance ``dist[k]`` in step k.

    ``x`` (q, qd) is updated in place and recorded after each step k into ``q_out[k + 1]``,
    ``qd_out[k + 1]``. Returns ``(steps, diverged)``: ``m`` and False, or the number of steps
    done before a step whose state is not finite or whose rate exceeds ``DIVERGENCE_RATE``
    (that state is not recorded) and True. Used by :func:`arm3dof.simulation.simulate` for
    controllers evaluated in Python, one call per control period.
    """
    for s in range(m):
        k = k0 + s
        step_held(model, P, x, tau, dist[k : k + 1], dt, 1)
        if runaway(x, 6):
            return s, True
        for j in range(3):
            q_out[k + 1, j] = x[j]
            qd_out[k + 1, j] = x[3 + j]
    return m, False


@njit(cache=True, inline="always")
def advance_held(i, ids, PP, X, TAU, tables, target, q0, k0, n_sub, dt, acc, rec, dist_chi, nom_model, NP):
    """Plant i over one control period of ``n_sub`` steps with its torque TAU[i] held (sampled control).

    Steps from ``k0`` on, accumulating the Monte Carlo metrics ``acc[i]`` (``ACC_*``) of the
    step from ``q0`` to ``target`` (``ACC_SAT`` counts the 1 ms samples whose commanded torque
    exceeds the limit, as the continuous kernel's ``MET_SAT`` does); used by :func:`sampled_law_batch` and the RL policies'
    ``policy_batch`` (:mod:`arm3dof.agents._kernels`).

    ``rec[i]`` ((n + 1, 6) or (0, 6): no recording) receives q at t_{k+1} and the held
    commanded torque over step k. With ``dist_chi`` the table is an acceleration added to
    chi: the plant receives M_nom(q_k) d_k (nominal model ``nom_model``, ``NP``)."""
    if acc[i, ACC_DIVERGED] != 0.0:
        return
    record = rec.shape[1] > 0
    dbuf = np.empty((1, 3))
    lim = PP[i, 10]
    over = False
    for j in range(3):
        if abs(TAU[i, j]) > lim:
            over = True
        acc[i, ACC_TAUPEAK + j] = max(acc[i, ACC_TAUPEAK + j], min(abs(TAU[i, j]), lim))
    if over:  # every 1 ms sample of the period commands this torque
        acc[i, ACC_SAT] += n_sub
    for s in range(n_sub):
        k = k0 + s
        if dist_chi:
            c2, s2 = sincos(X[i, 1])
            c3, s3 = sincos(X[i, 2])
            dbuf[0, 0], dbuf[0, 1], dbuf[0, 2] = inertia_times(
                nom_model, NP, c2, s2, c3, s3, tables[i, k, 0], tables[i, k, 1], tables[i, k, 2]
            )
        else:
            for j in range(3):
                dbuf[0, j] = tables[i, k, j]
        step_held(ids[i], PP[i], X[i], TAU[i], dbuf, dt, 1)
        if record:
            for j in range(3):
                rec[i, k, 3 + j] = TAU[i, j]
                rec[i, k + 1, j] = X[i, j]
                rec[i, k + 1, 3 + j] = TAU[i, j]
        ae = 0.0
        for j in range(3):
            e = target[j] - X[i, j]
            ae += abs(e)
            st = target[j] - q0[j]
            sd = 1.0 if st > 0 else -1.0
            acc[i, ACC_PEAK + j] = max(acc[i, ACC_PEAK + j], (X[i, j] - q0[j]) * sd)
            if abs(e) > 0.02 * abs(st):
                acc[i, ACC_LASTOUT + j] = (k + 1) * dt
        acc[i, ACC_IAE] += 0.5 * dt * (acc[i, ACC_PREV_AE] + ae)
        acc[i, ACC_PREV_AE] = ae
        bad = False
        for j in range(6):
            if not np.isfinite(X[i, j]):
                bad = True
        for j in range(3, 6):
            if abs(X[i, j]) > DIVERGENCE_RATE:
                bad = True
        if bad:
            acc[i, ACC_DIVERGED] = 1.0
            return


@njit(cache=True, parallel=True)
def sampled_law_batch(ids, PP, ctrl, nom_model, NP, tables, target, q0, n_ctrl, n_sub, dt, X, acc, rec, dist_chi):
    """N plants with the law ``ctrl`` (``CTRL_*`` layout) evaluated every ``n_sub`` RK4 steps, torque held.

    The digital version of the closed loop, as :class:`arm3dof.control.SampledLaw` runs it:
    at each sample chi = kp e + ki z + kd (-qd) (a step reference: rd = 0), with the
    integral z advanced by the rectangle rule from the previous sample's error and clamped
    at ``ctrl[CTRL_ZMAX]`` as the continuous kernel clamps it, then tau = M_nom(q) chi +
    h_nom(q, qd) with the Coulomb sign of the measured qd (an open-loop law holds its u0).
    Plant i: model ``ids[i]``, parameters ``PP[i]``, state ``X[i]`` (q, qd; updated in
    place), disturbance ``tables[i]`` (at chi when ``dist_chi``), accumulators ``acc[i]``
    and recording ``rec[i]`` as :func:`advance_held`. Each plant runs on its own.
    """
    N = X.shape[0]
    period = n_sub * dt
    open_loop = ctrl[CTRL_MODE] == MODE_OPEN_LOOP
    zmax = ctrl[CTRL_ZMAX]
    derr = ctrl[CTRL_DERR]
    for i in prange(N):
        TAU = np.empty((1, 3))
        z = np.zeros(3)
        last = np.zeros(3)
        have_last = False
        if rec.shape[1] > 0:
            for j in range(3):
                rec[i, 0, j] = X[i, j]
        for c in range(n_ctrl):
            if acc[i, ACC_DIVERGED] != 0.0:
                break
            if open_loop:
                for j in range(3):
                    TAU[0, j] = ctrl[CTRL_U0 + j]
            else:
                e1 = target[0] - X[i, 0]
                e2 = target[1] - X[i, 1]
                e3 = target[2] - X[i, 2]
                if have_last:
                    for j in range(3):
                        blocked = (z[j] >= zmax and last[j] > 0) or (z[j] <= -zmax and last[j] < 0)
                        z[j] = z[j] + (0.0 if blocked else last[j] * period)
                last[0], last[1], last[2] = e1, e2, e3
                have_last = True
                c1 = ctrl[CTRL_KP] * e1 + ctrl[CTRL_KI] * z[0] + ctrl[CTRL_KD] * (derr * 0.0 - X[i, 3])
                c2 = ctrl[CTRL_KP + 1] * e2 + ctrl[CTRL_KI + 1] * z[1] + ctrl[CTRL_KD + 1] * (derr * 0.0 - X[i, 4])
                c3 = ctrl[CTRL_KP + 2] * e3 + ctrl[CTRL_KI + 2] * z[2] + ctrl[CTRL_KD + 2] * (derr * 0.0 - X[i, 5])
                m11, m22, m23, m32, m33, h1, h2, h3 = model_terms(
                    nom_model, X[i, 1], X[i, 2], X[i, 3], X[i, 4], X[i, 5], sgn(X[i, 3]), sgn(X[i, 4]), sgn(X[i, 5]), NP
                )
                TAU[0, 0] = m11 * c1 + h1
                TAU[0, 1] = m22 * c2 + m23 * c3 + h2
                TAU[0, 2] = m32 * c2 + m33 * c3 + h3
            advance_held(
                0,
                ids[i : i + 1],
                PP[i : i + 1],
                X[i : i + 1],
                TAU,
                tables[i : i + 1],
                target,
                q0,
                c * n_sub,
                n_sub,
                dt,
                acc[i : i + 1],
                rec[i : i + 1],
                dist_chi,
                nom_model,
                NP,
            )


def as_kernel_array(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a writable C-contiguous array of ``dtype``, copied only when it is not one.

    numba compiles one specialisation per array type (dtype, layout, read-only flag), so
    every kernel argument goes through here: a batch of 1 and a batch of 40 then share
    one signature (``np.array`` of a broadcast view is Fortran-ordered for N >= 2 and
    ``np.broadcast_to`` returns read-only views).
    """
    out = np.ascontiguousarray(a, dtype=dtype)
    return out if out.flags.writeable else out.copy()


_BATCH_KERNELS: dict[tuple[int, int], object] = {}


def closed_loop_kernel(plant_model: int, nom_model: int):
    """The batch kernel specialised for one (plant model, nominal model) pair.

    The model ids are compile-time constants of the returned function (closure cells
    holding plain ints, so numba's on-disk cache key is stable across processes): numba
    inlines :func:`_run_one` into it and prunes the branches of the model that is not
    used, so a command compiles only the pair it runs (the thesis model alone for
    tune-pid) instead of both models at every RK4 stage. The arithmetic is the same
    sequence of float64 operations as a generic kernel's, so the results are the same
    bit for bit. See :func:`closed_loop_batch` for the arguments.
    """
    key = (int(plant_model), int(nom_model))
    if key[0] not in (THESIS, RIGID_BODY) or key[1] not in (THESIS, RIGID_BODY):
        raise ValueError(f"model ids must be {THESIS} (thesis) or {RIGID_BODY} (rigid body), got {key}")
    kernel = _BATCH_KERNELS.get(key)
    if kernel is None:
        kernel = _BATCH_KERNELS[key] = _make_closed_loop_kernel(*key)
    return kernel


def _make_closed_loop_kernel(plant: int, nominal: int):
    @njit(cache=True, parallel=True)
    def closed_loop_batch_pair(PP, NP, ctrl, ref, ref_idx, dist, dist_idx, q0, qd0, dt, n, record, rec, met):
        N = PP.shape[0]
        for i in prange(N):
            _run_one(
                plant,
                PP[i],
                nominal,
                NP[i],
                ctrl[i],
                ref[ref_idx[i]],
                dist[dist_idx[i]],
                q0[i],
                qd0[i],
                dt,
                n,
                record,
                rec[i],
                met[i],
            )

    return closed_loop_batch_pair


def closed_loop_batch(
    plant_model, PP, nom_model, NP, ctrl, ref, ref_idx, dist, dist_idx, q0, qd0, dt, n, record, rec, met
):
    """Run ``N`` independent closed-loop simulations of ``n`` RK4 steps of ``dt``.

    Per simulation i: plant model id ``plant_model[i]`` and parameters ``PP[i]``; nominal
    (controller) model ``nom_model[i]``, ``NP[i]``; controller vector ``ctrl[i]``
    (``CTRL_*`` layout); reference table ``ref[ref_idx[i]]`` of shape (2n + 1, 6) holding
    (r, rdot) at the half steps t = j dt / 2; disturbance table ``dist[dist_idx[i]]`` of
    shape (n + 1, 3), held over each step; initial state ``q0[i]``, ``qd0[i]``.

    The controller is evaluated inside the right-hand side (continuous time, as the
    thesis's Simulink diagram) unless ``ctrl[i, CTRL_SAMPLED]`` is set, in which case
    the torque computed at the start of a step is held over it. The disturbance table is
    a joint torque [N m] unless ``ctrl[i, CTRL_DIST_CHI]`` is set: then it is an
    acceleration [rad/s^2] added to the synthetic control chi, and the plant receives
    M_nom(q_k) d_k (the nominal model's inertia at the step's start, held over the step). The commanded torque is
    always saturated at the plant's limit. The sign in the Coulomb friction is taken
    from qd at the start of each step and held over the RK4 stages, by plant and
    nominal model alike: with the same model in both, feedback linearization cancels
    the friction exactly and the closed loop is exactly linear.

    ``rec[i]`` (7, n + 1, 3) receives q, qd, r, tau_d, chi, commanded torque and applied
    torque at t_k = k dt when ``record``; ``met[i]`` (``MET_SIZE``) receives the running
    metrics. Each simulation is independent of the others and of the thread it runs on,
    so the result is the same bit for bit whatever the batch composition. The runs the lane
    kernels take (:func:`_run_lanes`) are advanced four at a time, with the same bits.
    """
    plant_model = np.asarray(plant_model, dtype=np.int64)
    nom_model = np.asarray(nom_model, dtype=np.int64)
    for name, out in (("rec", rec), ("met", met)):
        if out.dtype != np.float64 or not out.flags.c_contiguous:
            raise ValueError(f"{name} must be a C-contiguous float64 array (it is written in place)")
    # _run_one reads these rows as fixed-size tuples (no bounds check): their widths are checked here.
    for name, a, width in (("PP", PP, KERNEL_PARAM_SIZE), ("NP", NP, KERNEL_PARAM_SIZE), ("ctrl", ctrl, CTRL_SIZE)):
        if np.ndim(a) != 2 or np.shape(a)[1] != width:
            raise ValueError(f"{name} must have shape (N, {width}), got {np.shape(a)}")
    dt, n, record = float(dt), int(n), bool(record)
    ref = as_kernel_array(ref)
    dist = as_kernel_array(dist)
    for pair in sorted(set(zip(plant_model.tolist(), nom_model.tolist()))):
        sel = np.flatnonzero((plant_model == pair[0]) & (nom_model == pair[1]))
        sel = _run_lanes(pair, sel, PP, NP, ctrl, ref, ref_idx, dist, dist_idx, q0, qd0, dt, n, record, rec, met)
        if sel.size == 0:
            continue
        whole = sel.size == plant_model.size

        def part(a, dtype=np.float64, sel=sel, whole=whole):
            return as_kernel_array(a if whole else np.asarray(a)[sel], dtype)

        rec_g = rec if whole else np.ascontiguousarray(rec[sel])
        met_g = met if whole else np.empty((sel.size, met.shape[1]))
        args = (
            part(PP),
            part(NP),
            part(ctrl),
            ref,
            part(ref_idx, np.int64),
            dist,
            part(dist_idx, np.int64),
            part(q0),
            part(qd0),
            dt,
            n,
            record,
            rec_g,
            met_g,
        )
        kernel = closed_loop_kernel(*pair)
        notify_if_compiling(kernel, args, "closed-loop simulation kernel")
        kernel(*args)
        if not whole:
            rec[sel] = rec_g
            met[sel] = met_g


def _run_lanes(pair, sel, PP, NP, ctrl, ref, ref_idx, dist, dist_idx, q0, qd0, dt, n, record, rec, met) -> np.ndarray:
    """Run the runs ``sel`` of one model pair that the lane kernels take; return the others.

    :mod:`arm3dof.model._lanes` advances :data:`~arm3dof.model._lanes.LANES` runs at a time in
    vector instructions, with the same float64 operations per run as :func:`_run_one` (the same
    metrics and recordings, bit for bit). It takes the thesis model's runs (plant and nominal; the
    rigid-body terms left the lane loops scalar, slower than _run_one) with continuous control, the
    disturbance as a torque or at chi; the runs it leaves (sampled control, and the rare chunk
    that reaches an angle beyond ``_SINCOS_LIBM`` or a singular inertia block) go to
    :func:`_run_one`.
    """
    from arm3dof.model import _lanes  # imports this module

    if pair != (THESIS, THESIS):  # the rigid-body terms stay a call in the lane loop (see _lanes)
        return sel
    PPs, NPs, C = np.asarray(PP)[sel], np.asarray(NP)[sel], np.asarray(ctrl)[sel]
    takes = C[:, CTRL_SAMPLED] == 0.0
    same = np.all(PPs == NPs, axis=1)  # (one model in both: pair is (THESIS, THESIS))
    rest = [sel[~takes]]
    for flag in (True, False):
        grp = np.flatnonzero(takes & (same == flag))
        if grp.size == 0:
            continue
        rows = sel[grp]
        whole = rows.size == met.shape[0]  # every run of the call, in order: written in place
        out = met if whole else np.empty((rows.size, met.shape[1]))
        rec_g = rec if whole or not record else np.empty((rows.size,) + rec.shape[1:])
        done = np.zeros(-(-rows.size // _lanes.LANES), dtype=np.bool_)
        args = (
            as_kernel_array(PPs[grp]),
            as_kernel_array(NPs[grp]),
            as_kernel_array(C[grp]),
            ref,
            as_kernel_array(np.asarray(ref_idx)[rows], np.int64),
            dist,
            as_kernel_array(np.asarray(dist_idx)[rows], np.int64),
            as_kernel_array(np.asarray(q0)[rows]),
            as_kernel_array(np.asarray(qd0)[rows]),
            dt,
            n,
            record,
            rec_g,
            out,
            done,
        )
        kernel = _lanes.lane_kernel(pair[0], pair[1], flag)
        notify_if_compiling(kernel, args, "closed-loop simulation kernel")
        kernel(*args)
        ran = done[np.arange(rows.size) // _lanes.LANES]
        if not whole:  # (a chunk that did not run left its rows to _run_one, which writes all of them)
            met[rows[ran]] = out[ran]
            if record:
                rec[rows[ran]] = rec_g[ran]
        rest.append(rows[~ran])
    return np.sort(np.concatenate(rest))
