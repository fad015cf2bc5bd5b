"""A plain-Python closed-loop simulation (no numpy, no numba): the benchmarks' baseline.

Same physics and integrator as the compiled kernel for the thesis model with feedback
linearization + PID (Coulomb sign held over each RK4 step), written with the ``math``
module only, one simulation at a time. Checked against the kernel in
``tests/test_benchmarks_baseline.py`` so that the speed ratio compares like with like.
"""

from __future__ import annotations

import math

A2 = A3 = M1 = M2 = M3 = 0.5
R1 = 0.075
G = 9.81
FV, FS = 2.66, 0.04
LIM = 40.0


def _terms(q2, q3, v1, v2, v3, s1, s2_, s3_):
    c2, c3, s3 = math.cos(q2), math.cos(q3), math.sin(q3)
    c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
    m11 = (
        M1 * R1**2 + M2 * A2**2 * c2**2 / 4 + M3 * A3**2 * c23**2 / 4 + M3 * A2**2 * c2**2 + M2 * A2 * A3 * c2 * c23 / 2
    )
    m22 = M2 * A2**2 / 4 + M3 * A2**2 + M3 * A3**2 / 4 + M3 * A2 * A3 * c3
    m23 = M3 * A2 * A3 * c3 / 2 + M3 * A3**2 / 4
    m33 = M3 * A3**2 / 3
    g2 = M2 * A2 * G * c2 / 2 + M3 * A2 * G * c2 + M3 * A3 * G * c23 / 2
    g3 = M3 * A3 * G * c23 / 2
    sin2q2, sin2q2q3, sin2q23 = math.sin(2 * q2), math.sin(2 * q2 + q3), math.sin(2 * (q2 + q3))
    b1 = (
        -M2 * A2**2 * sin2q2 / 4 - M3 * A2**2 * sin2q2 - M3 * A2 * A3 * sin2q2q3 - M3 * A2**2 * sin2q23 / 4
    ) * v1 * v2 + (-M3 * A2 * A3 * c2 * s23 - M3 * A3**2 * sin2q23 / 4) * v1 * v3
    b2 = -M2 * A2 * A3 * s3 * v2 * v3
    b3 = M3 * A2 * A3 * s3 / 2 * v2 * v3
    h1 = b1 + FV * v1 + FS * s1
    h2 = (
        b2
        + (M2 * A2**2 * sin2q2 / 8 + M3 * A2**2 * sin2q2 / 2 + A2 * A3 * M3 * sin2q2q3 / 2 + M3 * A3**2 * sin2q23 / 8)
        * v1**2
        - M3 * A2 * A3 * s3 / 2 * v3
        + FV * v2
        + FS * s2_
        + g2
    )
    h3 = b3 + (M3 * A3 * s23 * A2 * c2 / 2 + M3 * A3 * s23 * A3 * c23 / 4) * v2**2 + FV * v3 + FS * s3_ + g3
    return m11, m22, m23, -m23, m33, h1, h2, h3


def _sign(x):
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def _deriv(x, r, kp, ki, kd, sg):
    q, v, z = x[0:3], x[3:6], x[6:9]
    m11, m22, m23, m32, m33, h1, h2, h3 = _terms(q[1], q[2], v[0], v[1], v[2], *sg)
    e = [r[j] - q[j] for j in range(3)]
    chi = [kp[j] * e[j] + ki[j] * z[j] - kd[j] * v[j] for j in range(3)]
    tau = [m11 * chi[0] + h1, m22 * chi[1] + m23 * chi[2] + h2, m32 * chi[1] + m33 * chi[2] + h3]
    tau = [max(-LIM, min(LIM, t)) for t in tau]
    det = m22 * m33 - m23 * m32
    r1, r2, r3 = tau[0] - h1, tau[1] - h2, tau[2] - h3
    a = [r1 / m11, (m33 * r2 - m23 * r3) / det, (m22 * r3 - m32 * r2) / det]
    return [v[0], v[1], v[2], a[0], a[1], a[2], e[0], e[1], e[2]]


def iae_pid(kp, ki, kd, target=(math.pi / 2, -math.pi / 6, -math.pi / 4), seconds=5.0, dt=1e-3):
    """IAE (trapezoid, eq. 4.31) of FL + PID on the thesis model for a step from rest."""
    n = round(seconds / dt)
    x = [0.0] * 9
    iae = 0.0
    prev = sum(abs(target[j] - x[j]) for j in range(3))
    for _ in range(n):
        sg = [_sign(x[3]), _sign(x[4]), _sign(x[5])]
        k1 = _deriv(x, target, kp, ki, kd, sg)
        k2 = _deriv([x[i] + 0.5 * dt * k1[i] for i in range(9)], target, kp, ki, kd, sg)
        k3 = _deriv([x[i] + 0.5 * dt * k2[i] for i in range(9)], target, kp, ki, kd, sg)
        k4 = _deriv([x[i] + dt * k3[i] for i in range(9)], target, kp, ki, kd, sg)
        x = [x[i] + dt / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(9)]
        cur = sum(abs(target[j] - x[j]) for j in range(3))
        iae += 0.5 * dt * (prev + cur)
        prev = cur
    return iae
