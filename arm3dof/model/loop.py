"""The closed loop: every controller, one compiled RK4 driver on SIMD lanes.

A controller joins the compiled loop as a :class:`CompiledLaw`: compiled functions over its
own parameter vector (one row of ``params`` per run) and, for a sampled law, its own memory
(one row of ``memory`` per run). The driver (:func:`run_closed_loop`) knows nothing about any
particular law: it integrates the plant, adds the disturbance, applies the feedback
linearization when the law's output is a synthetic control, saturates the torque and keeps
the step metrics, and it calls the law where the law's kind says.

Two kinds of law
----------------
* **continuous** (``sampled=False``): evaluated at every RK4 stage, inside the right-hand side,
  as the thesis's continuous-time Simulink diagram evaluates its controllers. Such a law has
  three integrator states z (the state of the loop is x = (q, qd, z), 9 floats) and two
  scalar functions, inlined into the driver's lane loops::

      rate(W, rp, lane, x, r) -> (u1, u2, u3)      # x: the 9-tuple, r: (r1, r2, r3, rd1, rd2, rd3)
      zdot(W, rp, lane, x, r) -> (z1', z2', z3')

  reading its parameters from the rows ``W[rp + j, lane]`` of the driver's work array. Both
  must be branch-free enough for LLVM to vectorize (selects, no calls, no raise).
* **sampled** (``sampled=True``): evaluated once per control period of ``n_sub`` steps with the
  result held in between (a digital controller: the constrained MPC, an RL policy, a PID run
  at 10 ms). Two chunk functions, called with the chunk's first run ``i0`` and its number of
  runs ``m``::

      init(S, params, memory, W, i0, m)              # once, before the first step
      sample(S, params, memory, W, i0, m, k, t)      # at steps k = 0, n_sub, 2 n_sub, ...

  ``sample`` reads, for lane l (run i0 + l), the measured state ``W[R_X + j, l]`` (q, qd), the
  reference ``W[R_REF + j, l]`` (r, rd at t_k) and the nominal model's terms at the measured
  state ``W[R_NOM + j, l]`` (m11, m22, m23, m32, m33, h1, h2, h3, Coulomb sign of qd), and
  writes its output into ``W[R_U + j, l]`` (and, if it has one, its synthetic control into
  ``W[R_CHI + j, l]``). ``S`` is the law's shared data (a tuple of arrays: a network's weights).

A law's ``output`` is ``"chi"`` (the driver applies tau = M_nom(q) chi + h_nom(q, qd), eq. 4.2,
with the run's nominal model) or ``"torque"``. The commanded torque is saturated at the plant's
limit; a continuous law is re-evaluated at every stage, a sampled law's command is held.

The loop
--------
Per step k (t_k = k dt): the Coulomb sign of qd and the disturbance row are held over the step
(with ``dist_chi`` the row is an acceleration added to chi, so the plant receives
M_nom(q_k) d_k); the controller's torque and the plant's terms at the step's start give the first
RK4 stage; stages 2-4 evaluate :func:`_stage` at the intermediate states. :func:`_stage` is the one
stage function: the held-torque stepper of the environment (:func:`step_held`) calls it too.
With the same model and parameters in plant and controller (``same``) the feedback
linearization's terms are the plant's, computed once.

Lanes
-----
``lanes`` runs (default :data:`LANES`) advance side by side: every loop quantity is a row of one
work array ``W`` (rows, lanes) and each stage is a loop over the lanes with no branch and no call
(selects; the sines from :func:`sincos_lanes`), so LLVM turns it into vector instructions. Each
lane executes the same float64 operations, in the same order, as one run alone would (no fused
multiply-add, no reordering without fast-math flags), so every result is the same bit for bit
whatever the chunking, the thread, the CPU or its vector width. A chunk in which a run reaches an
angle beyond ``_SINCOS_LIBM`` (1e5 rad) runs again with the exact (libm-fallback) sine; a chunk
that meets a singular inertia block is reported as a kernel failure.

Metrics
-------
One layout (``MET_*``) for every run: trapezoid IAE, ISE and ITAE of sum_j |e_j|, the number of
samples commanding beyond the limit, divergence, the applied torque's extremes, the peak
excursion towards r(T), the last sample time outside ``band`` |r(T) - q0| (the settling band, a
parameter, 2 % by default), e at the last sample and the number of steps simulated.
"""

from __future__ import annotations

import hashlib
import inspect
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit, prange

from arm3dof._jit import notify_if_compiling
from arm3dof.model._kernels import (
    _INVPIO2,
    _PIO4,
    _SINCOS_LIBM,
    _TAU,
    DIVERGENCE_RATE,
    KERNEL_PARAM_SIZE,
    RIGID_BODY,
    THESIS,
    _kcos,
    _ksin,
    as_kernel_array,
    clip,
    model_terms_trig,
    rb_full_terms,
    rem_pio2,
    sgn,
    sincos,
    solve_block,
    thesis_terms,
)

__all__ = [
    "LANES",
    "MET_SIZE",
    "R_CHI",
    "R_NOM",
    "R_REF",
    "R_U",
    "R_X",
    "CompiledLaw",
    "run_closed_loop",
    "step_held",
    "stored_terms",
]

#: runs per chunk: one AVX2 vector of float64 (and, for a GA's batch of 38 on two threads,
#: ten chunks that split evenly)
LANES = 4

# Metric vector layout (per run) filled by the driver.
MET_SIZE = 24
MET_IAE, MET_ISE, MET_ITAE, MET_SAT, MET_DIVERGED = 0, 1, 2, 3, 4
MET_TMIN, MET_TMAX, MET_PEAKDEV, MET_LASTOUT, MET_EFINAL = 5, 8, 11, 14, 17
MET_STEPS = 20  # number of steps actually simulated
#: default settling band: 2 % of the step
BAND = 0.02

# Rows of a chunk's work array W (rows, lanes): column l is lane l.
R_X = 0  #: state (q, qd, z), 9 rows
R_K = 9  # the last stage's derivative, 9
R_ACC = 18  # k1 + 2 k2 + 2 k3 + k4 so far, 9
R_PRE = 27  # the plant's (m11, m22, m23, m32, m33, h1, h2, h3) at the step's start, 8
R_NOM = 35  #: the nominal model's terms at the step's start, 8
R_TAU = 43  # applied torque of the step, 3
R_CMD = 46  # commanded torque of the step, 3 (recorded)
R_CHI = 49  #: synthetic control of the step, 3 (recorded; NaN when the law has none)
R_U = 52  #: a sampled law's output (chi or torque), 3
R_SG = 55  # sign of qd at the step's start, 3
R_TRIG = 58  # cos q2, sin q2, cos q3, sin q3 at the step's start, 4
R_D = 62  # disturbance torque of the step, 3
R_REF = 65  #: (r, rdot) at t_k, t_k + dt/2, t_k + dt: 3 x 6
R_P = 83  # plant kernel parameters, KERNEL_PARAM_SIZE
R_N = R_P + KERNEL_PARAM_SIZE  # nominal kernel parameters
R_M = R_N + KERNEL_PARAM_SIZE  # running metrics, below
(M_IAE, M_ISE, M_ITAE, M_NSAT, M_PAE, M_PSE, M_PTAE, M_STEPS, M_DIV) = range(9)
M_TMIN, M_TMAX, M_PK, M_LO, M_E, M_RF, M_SD, M_BAND, M_Q0 = 9, 12, 15, 18, 21, 24, 27, 30, 33
R_ACT = R_M + 36  # 1.0 while the run is going (0.0 once it diverged)
R_BAD = R_ACT + 1  # 1.0: angle beyond _SINCOS_LIBM; 2.0: singular inertia block
R_LAW = R_BAD + 1  #: first row of a continuous law's parameters

_FAR, _SINGULAR = 1.0, 2.0


@dataclass(frozen=True, eq=False)
class CompiledLaw:
    """A control law the compiled driver runs (see the module docstring for the protocol).

    Parameters
    ----------
    name
        What the law is called in messages and in the kernel cache.
    n_params
        Length of the law's parameter vector (one row per run); None: any length, the same for the runs
        of one call (the constrained MPC's depends on its horizon).
    output
        ``"chi"`` (synthetic control, feedback-linearized by the driver) or ``"torque"`` [N m].
    rate, zdot
        A continuous law's inlined per-lane functions.
    init, sample
        A sampled law's chunk functions.
    n_memory
        A sampled law's memory per run (floats).
    memory_size
        Optional function of a parameter row giving the memory per run, where it depends on the
        parameters (the constrained MPC's plan and workspace); it replaces ``n_memory``.
    lanes
        Runs per chunk (a sampled law that vectorizes across runs itself may want more).
    info
        Optional Python function of one run's final memory row returning a dict of what the law
        reports about the run (the constrained MPC: its QP failures).
    """

    name: str
    n_params: int | None
    output: str = "chi"
    rate: Callable | None = None
    zdot: Callable | None = None
    init: Callable | None = None
    sample: Callable | None = None
    n_memory: int = 0
    lanes: int = LANES
    info: Callable | None = None
    memory_size: Callable | None = None
    _kernels: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.output not in ("chi", "torque"):
            raise ValueError(f"law {self.name!r}: output must be 'chi' or 'torque', got {self.output!r}")
        continuous = self.rate is not None and self.zdot is not None
        sampled = self.init is not None and self.sample is not None
        if continuous == sampled:
            raise ValueError(f"law {self.name!r} needs either rate and zdot (continuous) or init and sample (sampled)")
        if continuous and self.n_params is None:
            raise ValueError(f"law {self.name!r}: a continuous law needs a fixed n_params (its rows of W)")
        for name, value in (("n_params", self.n_params), ("n_memory", self.n_memory), ("lanes", self.lanes)):
            if name == "n_params" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name == "lanes" else 0):
                raise ValueError(f"law {self.name!r}: {name} must be a non-negative integer, got {value!r}")

    def __reduce__(self):
        # what a Ray task receives: the law's functions (numba pickles module-level ones by reference),
        # never the drivers compiled in this process (_kernels), which the worker compiles or loads itself
        fields = ("name", "n_params", "output", "rate", "zdot", "init", "sample", "n_memory", "lanes", "info",
                  "memory_size")  # fmt: skip
        return _rebuild_law, (tuple(getattr(self, f) for f in fields),)

    @property
    def sampled(self) -> bool:
        """True for a law evaluated once per control period (``init`` and ``sample``)."""
        return self.sample is not None


def _rebuild_law(values: tuple) -> CompiledLaw:
    return CompiledLaw(*values)


# ---------------------------------------------------------------------------------------------
# Per-lane helpers (inlined into the lane loops)


@njit(cache=True, inline="always")
def sincos_lanes(x):
    """``(cos(x), sin(x))`` as :func:`~arm3dof.model._kernels.sincos` computes them, without a branch.

    For |x| <= pi/4 ``sincos`` evaluates the polynomials at (x, 0); here the reduction runs with
    n = 0, which gives exactly y0 = x, y1 = 0, so the two agree bit for bit for every
    |x| < ``_SINCOS_LIBM``. The quadrant is applied by selects.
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


@njit(cache=True, inline="always")
def _params(W, r, lane):
    """Read kernel parameters ``W[r:r + KERNEL_PARAM_SIZE, lane]`` as a tuple, element by element.

    A view of W, as ``to_fixed_tuple`` needs, is reference counted with atomic instructions,
    which do not vectorize.
    """
    return (
        W[r, lane], W[r + 1, lane], W[r + 2, lane], W[r + 3, lane], W[r + 4, lane], W[r + 5, lane],
        W[r + 6, lane], W[r + 7, lane], W[r + 8, lane], W[r + 9, lane], W[r + 10, lane], W[r + 11, lane],
        W[r + 12, lane], W[r + 13, lane], W[r + 14, lane], W[r + 15, lane], W[r + 16, lane], W[r + 17, lane],
        W[r + 18, lane], W[r + 19, lane], W[r + 20, lane], W[r + 21, lane], W[r + 22, lane],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _state(W, r, lane):
    return (
        W[r, lane], W[r + 1, lane], W[r + 2, lane], W[r + 3, lane], W[r + 4, lane],
        W[r + 5, lane], W[r + 6, lane], W[r + 7, lane], W[r + 8, lane],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _ref(W, r, lane):
    return W[r, lane], W[r + 1, lane], W[r + 2, lane], W[r + 3, lane], W[r + 4, lane], W[r + 5, lane]


@njit(cache=True, inline="always")
def stored_terms(W, r, lane):
    """Read the eight model terms ``(m11, m22, m23, m32, m33, h1, h2, h3)`` kept in rows ``r..r+7`` of ``lane``."""
    return (
        W[r, lane], W[r + 1, lane], W[r + 2, lane], W[r + 3, lane],
        W[r + 4, lane], W[r + 5, lane], W[r + 6, lane], W[r + 7, lane],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _put8(W, r, lane, v):
    W[r, lane], W[r + 1, lane], W[r + 2, lane], W[r + 3, lane] = v[0], v[1], v[2], v[3]
    W[r + 4, lane], W[r + 5, lane], W[r + 6, lane], W[r + 7, lane] = v[4], v[5], v[6], v[7]


@njit(cache=True, inline="always")
def _no_rate(W, rp, lane, x, r):
    return 0.0, 0.0, 0.0


@njit(cache=True)
def _no_init(S, CP, MEM, W, i0, m):
    pass


@njit(cache=True)
def _no_sample(S, CP, MEM, W, i0, m, k, t):
    pass


@njit(cache=True, inline="always")
def linearize(m, chi1, chi2, chi3):
    """Return tau = M chi + h for the block terms ``m`` = (m11, m22, m23, m32, m33, h1, h2, h3) (eq. 4.2)."""
    return m[0] * chi1 + m[5], m[1] * chi2 + m[2] * chi3 + m[6], m[3] * chi2 + m[4] * chi3 + m[7]


@njit(cache=True, inline="always")
def _stage(m, x, tau, d, zd):
    """Return the state derivative of x = (q, qd, z) at one RK4 stage: the one stage function.

    ``m`` are the plant's terms at the stage's state (with the step's Coulomb sign), ``tau`` the
    applied torque, ``d`` the step's disturbance torque and ``zd`` the law's integrator rates.
    """
    a1, a2, a3 = solve_block(
        m[0], m[1], m[2], m[3], m[4], tau[0] + d[0] - m[5], tau[1] + d[1] - m[6], tau[2] + d[2] - m[7]
    )
    return x[3], x[4], x[5], a1, a2, a3, zd[0], zd[1], zd[2]


_ZERO3 = (0.0, 0.0, 0.0)


@njit(cache=True)
def step_held(model, P, x, tau, dist, dt, n_sub):
    """Advance the plant ``n_sub`` RK4 steps of ``dt`` with torque ``tau`` held (the environment's step).

    ``x`` = (q1, q2, q3, qd1, qd2, qd3) is updated in place; ``tau`` is saturated at the plant's
    limit; ``dist[k]`` (shape (n_sub, 3)) is the disturbance torque of sub-step k. The Coulomb sign
    is held over each step and every stage is :func:`_stage`, as in the closed-loop driver. Returns
    the saturated torque.
    """
    lim = P[_TAU]
    t = (clip(tau[0], lim), clip(tau[1], lim), clip(tau[2], lim))
    s = (x[0], x[1], x[2], x[3], x[4], x[5], 0.0, 0.0, 0.0)
    h = dt
    for ks in range(n_sub):
        d = (dist[ks, 0], dist[ks, 1], dist[ks, 2])
        sg1, sg2, sg3 = sgn(s[3]), sgn(s[4]), sgn(s[5])
        acc = s
        kk = s
        for st in range(4):
            xs = s if st == 0 else _plus(s, h if st == 3 else 0.5 * h, kk)
            c2, s2 = sincos(xs[1])
            c3, s3 = sincos(xs[2])
            m = model_terms_trig(model, c2, s2, c3, s3, xs[3], xs[4], xs[5], sg1, sg2, sg3, P)
            kk = _stage(m, xs, t, d, _ZERO3)
            acc = kk if st == 0 else _plus(acc, 1.0 if st == 3 else 2.0, kk)
        s = _plus(s, h / 6.0, acc)
    x[0], x[1], x[2], x[3], x[4], x[5] = s[0], s[1], s[2], s[3], s[4], s[5]
    return t


@njit(cache=True, inline="always")
def _plus(x, a, k):
    """Return x + a k for 9-tuples, in this order of operations.

    The RK4 stage states and the sum k1 + 2 k2 + 2 k3 + k4 are formed with it, accumulated
    left to right.
    """
    return (
        x[0] + a * k[0], x[1] + a * k[1], x[2] + a * k[2], x[3] + a * k[3], x[4] + a * k[4],
        x[5] + a * k[5], x[6] + a * k[6], x[7] + a * k[7], x[8] + a * k[8],
    )  # fmt: skip


# ---------------------------------------------------------------------------------------------
# The driver, generated per (plant model, nominal model, law, same parameters, exact sines)


def _make_driver(plant_terms, nom_terms, law: CompiledLaw, same: bool, exact: bool):  # noqa: C901  run_chunk's
    """Generate the chunk function and the parallel batch kernel of one case.

    Every argument is a compile-time constant of the returned functions (closure cells), so
    numba specialises and prunes for it.
    """
    L = law.lanes
    NPAR = law.n_params
    SAMPLED = law.sampled
    CHI_OUT = law.output == "chi"
    ROWS = R_LAW + (0 if SAMPLED or NPAR is None else NPAR)  # NPAR is None only for a sampled law
    rate = law.rate or _no_rate
    zdot = law.zdot or _no_rate
    init = law.init or _no_init
    sample = law.sample or _no_sample
    trig = sincos if exact else sincos_lanes

    @njit(cache=True, error_model="numpy")
    def run_chunk(PP, NP, CP, S, MEM, refs, ref_idx, dists, dist_idx, q0s, qd0s, dt, n, n_sub, dist_chi, band,  # noqa: C901  the RK4 lane loop; branches on constants are pruned at compile time
                  record, rec, met, i0, m):  # fmt: skip
        """Simulate runs i0 .. i0 + m - 1 (m <= L; the other lanes repeat run i0).

        Returns 0.0 when done, else the reason the chunk stopped (_FAR, _SINGULAR; nothing is
        written then).
        """
        W = np.zeros((ROWS, L))
        h = dt
        for lane in range(L):
            i = i0 + (lane if lane < m else 0)
            for j in range(KERNEL_PARAM_SIZE):
                W[R_P + j, lane] = PP[i, j]
                W[R_N + j, lane] = NP[i, j]
            if not SAMPLED:
                for j in range(NPAR):
                    W[R_LAW + j, lane] = CP[i, j]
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
                W[R_M + M_BAND + j, lane] = band * abs(st)
                W[R_M + M_Q0 + j, lane] = q0s[i, j]
                W[R_CHI + j, lane] = np.nan
            W[R_M + M_STEPS, lane] = n
            W[R_ACT, lane] = 1.0
        if SAMPLED:
            init(S, CP, MEM, W, i0, m)
        for k in range(n + 1):
            t = k * dt
            j0 = 2 * k
            # the step's reference and disturbance rows (gathers: a scalar loop)
            for lane in range(L):
                i = i0 + (lane if lane < m else 0)
                ri = ref_idx[i]
                di = dist_idx[i]
                for j in range(3 if k < n else 1):
                    for c in range(6):
                        W[R_REF + 6 * j + c, lane] = refs[ri, j0 + j, c]
                for c in range(3):
                    W[R_D + c, lane] = dists[di, k, c]
            # the nominal terms at the step's start and the disturbance as a torque
            for lane in range(L):
                act = W[R_ACT, lane] != 0.0
                N = _params(W, R_N, lane)
                x = _state(W, R_X, lane)
                sg1, sg2, sg3 = sgn(x[3]), sgn(x[4]), sgn(x[5])
                far = not (abs(x[1]) < _SINCOS_LIBM and abs(x[2]) < _SINCOS_LIBM)
                cq2, sq2 = trig(x[1])
                cq3, sq3 = trig(x[2])
                nm = nom_terms(cq2, sq2, cq3, sq3, x[3], x[4], x[5], sg1, sg2, sg3, N)
                # at chi the disturbance is an acceleration: the torque M_nom(q_k) d_k, held over the step
                d1, d2, d3 = W[R_D, lane], W[R_D + 1, lane], W[R_D + 2, lane]
                W[R_D, lane] = nm[0] * d1 if dist_chi else d1
                W[R_D + 1, lane] = nm[1] * d2 + nm[2] * d3 if dist_chi else d2
                W[R_D + 2, lane] = nm[3] * d2 + nm[4] * d3 if dist_chi else d3
                W[R_BAD, lane] = _FAR if (act and far and not exact) else W[R_BAD, lane]
                _put8(W, R_NOM, lane, nm)
                W[R_SG, lane], W[R_SG + 1, lane], W[R_SG + 2, lane] = sg1, sg2, sg3
                W[R_TRIG, lane], W[R_TRIG + 1, lane], W[R_TRIG + 2, lane], W[R_TRIG + 3, lane] = cq2, sq2, cq3, sq3
            # the law: its command at the step's start
            if SAMPLED:
                if k % n_sub == 0:
                    sample(S, CP, MEM, W, i0, m, k, t)
                    for lane in range(L):
                        src = lane if lane < m else 0
                        u1, u2, u3 = W[R_U, src], W[R_U + 1, src], W[R_U + 2, src]
                        if CHI_OUT:
                            c1, c2, c3 = linearize(stored_terms(W, R_NOM, lane), u1, u2, u3)
                            W[R_CHI, lane], W[R_CHI + 1, lane], W[R_CHI + 2, lane] = u1, u2, u3
                        else:
                            c1, c2, c3 = u1, u2, u3
                            for j in range(3):
                                W[R_CHI + j, lane] = W[R_CHI + j, src]
                        W[R_CMD, lane], W[R_CMD + 1, lane], W[R_CMD + 2, lane] = c1, c2, c3
            else:
                for lane in range(L):
                    x = _state(W, R_X, lane)
                    u1, u2, u3 = rate(W, R_LAW, lane, x, _ref(W, R_REF, lane))
                    if CHI_OUT:
                        c1, c2, c3 = linearize(stored_terms(W, R_NOM, lane), u1, u2, u3)
                        W[R_CHI, lane], W[R_CHI + 1, lane], W[R_CHI + 2, lane] = u1, u2, u3
                    else:
                        c1, c2, c3 = u1, u2, u3
                    W[R_CMD, lane], W[R_CMD + 1, lane], W[R_CMD + 2, lane] = c1, c2, c3
            # the applied torque, the plant's terms at the step's start and the running metrics
            for lane in range(L):
                act = W[R_ACT, lane] != 0.0
                P = _params(W, R_P, lane)
                lim = P[_TAU]
                c1, c2, c3 = W[R_CMD, lane], W[R_CMD + 1, lane], W[R_CMD + 2, lane]
                t1, t2, t3 = clip(c1, lim), clip(c2, lim), clip(c3, lim)
                x = _state(W, R_X, lane)
                if same:
                    pm = stored_terms(W, R_NOM, lane)
                else:
                    pm = plant_terms(
                        W[R_TRIG, lane], W[R_TRIG + 1, lane], W[R_TRIG + 2, lane], W[R_TRIG + 3, lane],
                        x[3], x[4], x[5], W[R_SG, lane], W[R_SG + 1, lane], W[R_SG + 2, lane], P,
                    )  # fmt: skip
                singular = pm[0] == 0.0 or pm[1] * pm[4] - pm[2] * pm[3] == 0.0
                W[R_BAD, lane] = _SINGULAR if (act and singular) else W[R_BAD, lane]
                q1, q2, q3 = x[0], x[1], x[2]
                r1, r2, r3 = W[R_REF, lane], W[R_REF + 1, lane], W[R_REF + 2, lane]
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
                W[R_TAU, lane], W[R_TAU + 1, lane], W[R_TAU + 2, lane] = t1, t2, t3
                _put8(W, R_PRE, lane, pm)
            for lane in range(L):
                if W[R_BAD, lane] != 0.0:
                    return W[R_BAD, lane]
            if record:  # the rows at t_k (a loop of its own: the stores are scattered)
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
            # RK4 stage 1: the step's own state, its torque, the plant's terms computed above
            for lane in range(L):
                x = _state(W, R_X, lane)
                r0 = _ref(W, R_REF, lane)
                if SAMPLED:
                    zd = _ZERO3
                else:
                    zd = zdot(W, R_LAW, lane, x, r0)
                kk = _stage(stored_terms(W, R_PRE, lane), x, (W[R_TAU, lane], W[R_TAU + 1, lane], W[R_TAU + 2, lane]),
                            (W[R_D, lane], W[R_D + 1, lane], W[R_D + 2, lane]), zd)  # fmt: skip
                for j in range(9):
                    W[R_K + j, lane] = kk[j]
                    W[R_ACC + j, lane] = kk[j]
            # RK4 stages 2-4: a continuous law inside the right-hand side, a sampled law's torque held
            for s in range(1, 4):
                hs = h if s == 3 else 0.5 * h
                weight = 1.0 if s == 3 else 2.0
                rr = R_REF + 6 * ((s + 1) // 2)
                for lane in range(L):
                    act = W[R_ACT, lane] != 0.0
                    P = _params(W, R_P, lane)
                    lim = P[_TAU]
                    xs = _plus(_state(W, R_X, lane), hs, _state(W, R_K, lane))
                    sg1, sg2, sg3 = W[R_SG, lane], W[R_SG + 1, lane], W[R_SG + 2, lane]
                    far = not (abs(xs[1]) < _SINCOS_LIBM and abs(xs[2]) < _SINCOS_LIBM)
                    c2, s2 = trig(xs[1])
                    c3, s3 = trig(xs[2])
                    rs = _ref(W, rr, lane)
                    if SAMPLED:
                        tau = (W[R_TAU, lane], W[R_TAU + 1, lane], W[R_TAU + 2, lane])
                        zd = _ZERO3
                        pm = plant_terms(c2, s2, c3, s3, xs[3], xs[4], xs[5], sg1, sg2, sg3, P)
                    else:
                        u1, u2, u3 = rate(W, R_LAW, lane, xs, rs)
                        zd = zdot(W, R_LAW, lane, xs, rs)
                        if CHI_OUT:
                            N = _params(W, R_N, lane)
                            nm = nom_terms(c2, s2, c3, s3, xs[3], xs[4], xs[5], sg1, sg2, sg3, N)
                            u1, u2, u3 = linearize(nm, u1, u2, u3)
                            if same:
                                pm = nm
                            else:
                                pm = plant_terms(c2, s2, c3, s3, xs[3], xs[4], xs[5], sg1, sg2, sg3, P)
                        else:
                            pm = plant_terms(c2, s2, c3, s3, xs[3], xs[4], xs[5], sg1, sg2, sg3, P)
                        tau = (clip(u1, lim), clip(u2, lim), clip(u3, lim))
                    singular = pm[0] == 0.0 or pm[1] * pm[4] - pm[2] * pm[3] == 0.0
                    W[R_BAD, lane] = _FAR if (act and far and not exact) else W[R_BAD, lane]
                    W[R_BAD, lane] = _SINGULAR if (act and singular) else W[R_BAD, lane]
                    kk = _stage(pm, xs, tau, (W[R_D, lane], W[R_D + 1, lane], W[R_D + 2, lane]), zd)
                    for j in range(9):
                        W[R_K + j, lane] = kk[j]
                        W[R_ACC + j, lane] = W[R_ACC + j, lane] + weight * kk[j]
            for lane in range(L):
                if W[R_BAD, lane] != 0.0:
                    return W[R_BAD, lane]
            # x + h/6 (k1 + 2 k2 + 2 k3 + k4), then the runaway check
            going = 0
            for lane in range(L):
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
            if record and W[R_M + M_DIV, lane] != 0.0:  # the rows after a diverged run's last step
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
        return 0.0

    @njit(cache=True, parallel=True)
    def run_batch(PP, NP, CP, S, MEM, refs, ref_idx, dists, dist_idx, q0s, qd0s, dt, n, n_sub, dist_chi, band,
                  record, rec, met, status):  # fmt: skip
        """All N runs, in chunks of L over the threads; ``status[c]``: 0.0 when chunk c ran (see run_chunk)."""
        N = PP.shape[0]
        for c in prange(status.shape[0]):
            i0 = c * L
            status[c] = run_chunk(PP, NP, CP, S, MEM, refs, ref_idx, dists, dist_idx, q0s, qd0s, dt, n, n_sub,
                                  dist_chi, band, record, rec, met, i0, min(L, N - i0))  # fmt: skip

    token = _cache_token(law, plant_terms, nom_terms, same, exact)
    _unique_names(token, run_chunk, run_batch)
    _stable_cache_key(run_chunk, token)
    _stable_cache_key(run_batch, token)
    return run_batch


def _unique_names(token: str, *dispatchers) -> None:
    """Name each generated function after its token, so that no two drivers share a symbol.

    numba's symbol for a function is its qualified name and a per-process counter, the same
    sequence in every process, and a driver loaded from the cache keeps the symbols of the
    process that compiled it, so two drivers of one qualified name (one compiled here, one
    loaded) could link to each other's code: a driver loaded from the cache would call the
    chunk function of a law compiled before it in this process.
    """
    suffix = hashlib.sha256(token.encode()).hexdigest()[:16]
    for d in dispatchers:
        d.py_func.__qualname__ = f"{d.py_func.__qualname__}_{suffix}"


_TERMS = {THESIS: thesis_terms, RIGID_BODY: rb_full_terms}
_SOURCE_HASHES: dict[str, str] = {}


def _source_hash(fn) -> str:
    """Return the sha256 of the file that defines ``fn`` (a numba dispatcher or a Python function)."""
    py = getattr(fn, "py_func", fn)
    try:
        path = inspect.getsourcefile(py) or ""
    except TypeError:
        path = ""
    if path not in _SOURCE_HASHES:
        try:
            _SOURCE_HASHES[path] = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        except OSError:
            _SOURCE_HASHES[path] = "unknown:" + path
    return f"{py.__module__}.{py.__qualname__}@{_SOURCE_HASHES[path]}"


def _cache_token(law: CompiledLaw, plant_terms, nom_terms, same: bool, exact: bool) -> str:
    """Describe, as stable text, what makes one generated driver differ from another.

    That is the law's functions (module, name and the hash of their source file), its sizes
    and the case.
    """
    fns = [f for f in (law.rate, law.zdot, law.init, law.sample) if f is not None]
    parts = [_source_hash(_make_driver), _source_hash(plant_terms), _source_hash(nom_terms)]
    parts += [_source_hash(f) for f in fns]
    parts += [law.name, str(law.n_params), law.output, str(law.lanes), str(same), str(exact)]
    return "|".join(parts)


def _stable_cache_key(dispatcher, token: str) -> None:
    """Key numba's on-disk cache of a generated driver by ``token`` instead of its closure cells, in files of its own.

    numba hashes a closure's cell contents by pickling them, and a pickled dispatcher carries a
    per-process UUID, so the cache of a function that closes over compiled functions would never hit
    in a new process: the token names the same things by their source instead. And every generated
    driver shares one function's index file, whose read-modify-write numba does not lock: two
    processes compiling different drivers at once (pytest-xdist workers) could map one driver's key
    to another's data. A file name of its own per token keeps them apart.
    """
    cache = getattr(dispatcher, "_cache", None)
    if cache is None or not hasattr(cache, "_index_key"):
        return
    code = hashlib.sha256(dispatcher.py_func.__code__.co_code).hexdigest()
    key = hashlib.sha256(token.encode()).hexdigest()

    def index_key(sig, codegen):
        return (sig, codegen.magic_tuple(), (code, key))

    cache._index_key = index_key
    try:
        from numba.core.caching import IndexDataCacheFile

        old = cache._cache_file
        base = old._index_name[: -len(".nbi")]
        cache._cache_file = IndexDataCacheFile(cache._cache_path, f"{base}-{key[:16]}", old._source_stamp)
    except (ImportError, AttributeError):  # numba internals changed: the shared index (and its race) stays
        pass


def driver(plant_model: int, nom_model: int, law: CompiledLaw, same: bool, exact: bool = False):
    """Return the batch kernel of one case, compiled on first use."""
    key = (int(plant_model), int(nom_model), bool(same), bool(exact))
    if key[0] not in _TERMS or key[1] not in _TERMS:
        raise ValueError(f"model ids must be {THESIS} (thesis) or {RIGID_BODY} (rigid body), got {key[:2]}")
    kernel = law._kernels.get(key)
    if kernel is None:
        kernel = law._kernels[key] = _make_driver(_TERMS[key[0]], _TERMS[key[1]], law, key[2], key[3])
    return kernel


class KernelFailure(ValueError):
    """A run met a singular inertia block (the plant's parameters are outside the model's range)."""


def _run_group(kernel, rows, fixed, mem, rec, met, lanes: int) -> np.ndarray:
    """One kernel call over the runs of one case; the chunks' status (raises on a singular inertia block)."""
    PP, NP, params, ref_idx, dist_idx, q0, qd0 = rows
    shared, ref, dist, dt, n, n_sub, dist_chi, band, record = fixed
    args = (PP, NP, params, shared, mem, ref, ref_idx, dist, dist_idx, q0, qd0, dt, n, n_sub, dist_chi, band, record,
            rec, met, np.zeros(-(-PP.shape[0] // lanes)))  # fmt: skip
    notify_if_compiling(kernel, args, "closed-loop simulation kernel")
    kernel(*args)
    status = args[-1]
    if np.any(status == _SINGULAR):
        raise KernelFailure(
            "the simulation kernel failed (a singular inertia matrix): the plant's parameters or the initial "
            "state are outside the model's range"
        )
    return status


def run_closed_loop(
    law: CompiledLaw,
    plant_model: np.ndarray,
    PP: np.ndarray,
    nom_model: np.ndarray,
    NP: np.ndarray,
    params: np.ndarray,
    shared: tuple,
    ref: np.ndarray,
    ref_idx: np.ndarray,
    dist: np.ndarray,
    dist_idx: np.ndarray,
    q0: np.ndarray,
    qd0: np.ndarray,
    dt: float,
    n: int,
    *,
    n_sub: int = 1,
    dist_chi: bool = False,
    band: float = BAND,
    record: bool = False,
    rec: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Run N closed-loop simulations of ``n`` RK4 steps of ``dt`` with one law.

    Per run i: plant model id ``plant_model[i]`` and kernel parameters ``PP[i]``; nominal
    (controller) model ``nom_model[i]``, ``NP[i]``; the law's parameters ``params[i]``; reference
    table ``ref[ref_idx[i]]`` (2n + 1, 6) of (r, rdot) at the half steps t = j dt / 2; disturbance
    table ``dist[dist_idx[i]]`` (n + 1, 3), held over each step (a torque, or with ``dist_chi`` an
    acceleration added to chi); initial state ``q0[i]``, ``qd0[i]``. A sampled law is evaluated
    every ``n_sub`` steps; its memory (N, law.n_memory) starts as its ``init`` leaves it and is returned.

    Returns the metrics (N, ``MET_SIZE``) and the memory; ``rec`` (N, 7, n + 1, 3) receives q, qd,
    r, tau_d, chi, commanded and applied torque at t_k when ``record``. Each run is independent of
    the others and of the thread it runs on.
    """
    plant_model = np.asarray(plant_model, dtype=np.int64)
    nom_model = np.asarray(nom_model, dtype=np.int64)
    N = plant_model.size
    for name, a, width in (
        ("PP", PP, KERNEL_PARAM_SIZE),
        ("NP", NP, KERNEL_PARAM_SIZE),
        ("params", params, np.shape(params)[-1] if law.n_params is None else law.n_params),
    ):
        if np.ndim(a) != 2 or np.shape(a) != (N, width):
            raise ValueError(f"{name} must have shape ({N}, {width}), got {np.shape(a)}")
    n_sub = int(n_sub)
    if n_sub < 1:
        raise ValueError(f"n_sub must be a positive number of steps, got {n_sub}")
    dt, n, record = float(dt), int(n), bool(record)
    if rec is None:
        rec = np.empty((N, 7, n + 1 if record else 0, 3))
    if rec.dtype != np.float64 or not rec.flags.c_contiguous or rec.shape != (N, 7, n + 1 if record else 0, 3):
        raise ValueError("rec must be a C-contiguous float64 array of shape (N, 7, n + 1, 3) (it is written in place)")
    n_memory = law.n_memory if law.memory_size is None else max(int(law.memory_size(row)) for row in params)
    mem = np.zeros((N, max(n_memory, 1)))
    met = np.empty((N, MET_SIZE))
    ref = as_kernel_array(ref)
    dist = as_kernel_array(dist)
    PP, NP, params = as_kernel_array(PP), as_kernel_array(NP), as_kernel_array(params)
    ref_idx, dist_idx = as_kernel_array(ref_idx, np.int64), as_kernel_array(dist_idx, np.int64)
    q0, qd0 = as_kernel_array(q0), as_kernel_array(qd0)
    same_all = np.all(PP == NP, axis=1) & (plant_model == nom_model)
    per_run = (PP, NP, params, ref_idx, dist_idx, q0, qd0)
    for pm, nm, same in sorted(set(zip(plant_model.tolist(), nom_model.tolist(), same_all.tolist()))):
        sel = np.flatnonzero((plant_model == pm) & (nom_model == nm) & (same_all == same))
        whole = sel.size == N
        rows = [a if whole else np.ascontiguousarray(a[sel]) for a in per_run]
        met_g = met if whole else np.empty((sel.size, MET_SIZE))
        rec_g = rec if whole else np.ascontiguousarray(rec[sel])
        mem_g = mem if whole else np.ascontiguousarray(mem[sel])
        fixed = (shared, ref, dist, dt, n, n_sub, bool(dist_chi), float(band), record)
        status = _run_group(driver(pm, nm, law, same), rows, fixed, mem_g, rec_g, met_g, law.lanes)
        far = np.flatnonzero(status == _FAR)
        if far.size:  # a run beyond 1e5 rad: those chunks again with the exact (libm-fallback) sines
            again = np.concatenate([np.arange(c * law.lanes, min((c + 1) * law.lanes, sel.size)) for c in far.tolist()])
            m2, r2 = np.empty((again.size, MET_SIZE)), np.ascontiguousarray(rec_g[again])
            mm2 = np.zeros((again.size, mem.shape[1]))
            rows2 = [np.ascontiguousarray(a[again]) for a in rows]
            _run_group(driver(pm, nm, law, same, exact=True), rows2, fixed, mm2, r2, m2, law.lanes)
            met_g[again], rec_g[again], mem_g[again] = m2, r2, mm2
        if not whole:
            met[sel], mem[sel] = met_g, mem_g
            if record:
                rec[sel] = rec_g
    return met, mem


@njit(cache=True)
def run_held_steps(model, P, x, tau, dist, k0, m, dt, q_out, qd_out):
    """``m`` steps of :func:`step_held` from step ``k0``, torque ``tau`` held, disturbance ``dist[k]`` in step k.

    For a controller evaluated in Python (:func:`arm3dof.simulation.simulate`), one call per control
    period. ``x`` (q, qd) is updated in place and recorded after each step k into ``q_out[k + 1]``,
    ``qd_out[k + 1]``. Returns ``(steps, diverged)``: ``m`` and False, or the number of steps done
    before a step whose state is not finite or whose rate exceeds ``DIVERGENCE_RATE`` (that state
    is not recorded) and True.
    """
    for s in range(m):
        k = k0 + s
        step_held(model, P, x, tau, dist[k : k + 1], dt, 1)
        bad = False
        for j in range(6):
            bad |= not math.isfinite(x[j])
        for j in range(3, 6):
            bad |= abs(x[j]) > DIVERGENCE_RATE
        if bad:
            return s, True
        for j in range(3):
            q_out[k + 1, j] = x[j]
            qd_out[k + 1, j] = x[3 + j]
    return m, False
