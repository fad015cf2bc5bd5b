"""Compiled (numba) equations of motion: the one place where the arm's dynamics are evaluated.

Everything that simulates the arm (the Python model classes, the closed-loop driver of
:mod:`arm3dof.model.loop`, the Gymnasium environments, the tuners) ends up in these functions.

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
  the RK4 stages, so that the right-hand side is smooth inside a step and plant and
  controller always see the same friction direction.
* The sines and cosines of q2 and q3 come from :func:`sincos`, fdlibm's polynomials in plain
  float64 operations: no libm call (which would clobber every vector register of a loop that
  calls it) and the same bits on every CPU and C library.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.np.unsafe.ndarray import to_fixed_tuple

from arm3dof.model._rigid_body_terms import rb_terms

THESIS = 0
RIGID_BODY = 1

# Indices into P.
_D1, _A2, _A3, _M1, _M2, _M3, _R1, _G, _FV, _FS, _TAU = range(11)

DIVERGENCE_RATE = 1.0e4  # [rad/s] joint rate treated as a runaway state


# Derived coefficients of the thesis model, stored after the 11 physical parameters in
# the kernel parameter vector (see kernel_params), so that the hot loop does not form
# the same products of masses and lengths at every stage.
_NCOEF = 12
KERNEL_PARAM_SIZE = 11 + _NCOEF
_KA0, _KA1, _KA2, _KA3, _KB0, _KB1, _KE0, _KF0, _KG1, _KG2, _KH1, _KJ1 = range(11, 11 + _NCOEF)


@njit(cache=True)
def kernel_params(P):
    """Build the kernel parameter vector: ``P`` (11 entries) followed by derived coefficients."""
    a2 = P[_A2]
    a3 = P[_A3]
    m1 = P[_M1]
    m2 = P[_M2]
    m3 = P[_M3]
    r1 = P[_R1]
    g = P[_G]
    out = np.empty(KERNEL_PARAM_SIZE)
    for j in range(11):  # a loop, not a slice assignment, which would also compile numba's shape-error path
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
def rb_full_terms(c2, s2, c3, s3, qd1, qd2, qd3, sg1, sg2, sg3, P):
    """Evaluate the rigid-body model's terms with friction, as :func:`model_terms_trig` gives them, inlined.

    The closed-loop driver takes it (or :func:`thesis_terms`) as a compile-time constant, so a
    kernel for the thesis model never compiles these terms and one for the rigid-body model has
    them inlined into its lane loops, where they vectorize.
    """
    m11, m22, m23, m33, h1, h2, h3 = rb_terms(c2, s2, c3, s3, qd1, qd2, qd3, P)
    fv = P[_FV]
    fs = P[_FS]
    return m11, m22, m23, m23, m33, h1 + fv * qd1 + fs * sg1, h2 + fv * qd2 + fs * sg2, h3 + fv * qd3 + fs * sg3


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
    """Reduce x by Cody-Waite: return ``(y0, y1)`` with x = fn pi/2 + (y0 + y1).

    pi/2 is split in three parts (fn * _PIO2_1 is exact); ``fn`` is the whole number
    nearest to x / (pi/2).
    """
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
    compiling a generic one (extra compile time on a first run).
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


def as_kernel_array(a, dtype=np.float64) -> np.ndarray:
    """Return ``a`` as a writable C-contiguous array of ``dtype``, copied only when it is not one.

    numba compiles one specialisation per array type (dtype, layout, read-only flag), so
    every kernel argument goes through here: a batch of 1 and a batch of 40 then share
    one signature (``np.array`` of a broadcast view is Fortran-ordered for N >= 2 and
    ``np.broadcast_to`` returns read-only views).
    """
    out = np.ascontiguousarray(a, dtype=dtype)
    return out if out.flags.writeable else out.copy()
