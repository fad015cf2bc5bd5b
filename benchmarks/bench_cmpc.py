"""Speed of the constrained MPC, its QP solved in compiled code and by OSQP, in one run.

    python benchmarks/bench_cmpc.py [--repeats 5] [--horizon 25] [--any-core]

Runs the thesis step (5 s, RK4 1 ms, control period 10 ms) and prints

* per QP, for both solvers (501 QPs a run, every run's pooled): the median and 99th
  percentile of OSQP's solve, and of the compiled law's whole period
  (:func:`arm3dof.control._cmpc_qp.cmpc_sample`: observer, both box QPs, clip), timed
  inside compiled code (``clock_gettime`` through ctypes, around each call of a compiled
  replay of the recorded inputs) and from Python (the same call through numba's
  dispatcher, whose cost for these 22 arguments is printed too); the ratios OSQP/compiled;
* the wall time of the 5 s closed loop with :class:`~arm3dof.control.ConstrainedMPC` for
  both solvers (the Python loop of :func:`arm3dof.simulate`, which also evaluates M and h in
  numpy), and in the compiled closed-loop driver (cmpc as a sampled law, checked to give the
  Python calls' bits), and, as baselines, the analytic law ``MPCController(omega0=10.036)`` run (a)
  sampled at the same 10 ms through the same Python loop
  (:class:`~arm3dof.control.SampledLaw`) and (b) inside the compiled kernel (continuous
  time), with the ratios cmpc / baseline.

The process is pinned to one core (unless ``--any-core``); the best of ``--repeats`` wall
times is reported (the machine is shared), the kernels are compiled before timing.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import sys
import time

import numpy as np
from numba import njit

from arm3dof import simulate
from arm3dof.control import ConstrainedMPC, MPCController, SampledLaw
from arm3dof.control._cmpc_qp import cmpc_init, cmpc_sample, cmpc_state_size

_LIBC = ctypes.CDLL(None)
_clock_gettime = _LIBC.clock_gettime
_clock_gettime.argtypes = [ctypes.c_int, ctypes.c_void_p]
_clock_gettime.restype = ctypes.c_int
_CLOCK_MONOTONIC = 1  # Linux


@njit
def _now_ns(buf):
    _clock_gettime(_CLOCK_MONOTONIC, buf.ctypes)
    return buf[0] * 1e9 + buf[1]


@njit
def _replay_timed(p, s, rows, times):
    """cmpc_sample over recorded inputs, each call timed [ns] from compiled code."""
    buf = np.zeros(2, dtype=np.int64)
    acc = 0.0
    for i in range(rows.shape[0]):
        x = rows[i]
        t0 = _now_ns(buf)
        t1, t2, t3 = cmpc_sample(
            p, s, x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11],
            x[12], x[13], x[14], x[15], x[16], x[17], x[18], x[19],
        )  # fmt: skip
        times[i] = _now_ns(buf) - t0
        acc += t1 + t2 + t3
    return acc


@njit
def _empty(p, s, a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11, a12, a13, a14, a15, a16, a17, a18, a19):
    return a0, a1, a2


def _best_wall(make, repeats: int) -> tuple[float, object]:
    best, ctrl = np.inf, None
    for _ in range(repeats):
        ctrl = make()
        t0 = time.perf_counter()
        simulate(ctrl, seconds=5.0)
        best = min(best, time.perf_counter() - t0)
    return best, ctrl


class _TimedCalls:
    """Wraps a sampled controller, times each whole call and keeps the law's inputs."""

    def __init__(self, inner: ConstrainedMPC) -> None:
        self.inner = inner
        self.control_period = inner.control_period
        self.times: list[float] = []
        self.rows: list[tuple[float, ...]] = []

    def reset(self) -> None:
        self.inner.reset()

    def __call__(self, t, q, qd, r, rd):
        M, h = self.inner.model.inertia(q), self.inner.model.bias(q, qd)
        self.rows.append((*q, *qd, *r, *rd, M[0, 0], M[1, 1], M[1, 2], M[2, 1], M[2, 2], *h))
        t0 = time.perf_counter()
        tau = self.inner(t, q, qd, r, rd)
        self.times.append(time.perf_counter() - t0)
        return tau


def _median_p99(x) -> str:
    x = np.asarray(x)
    return f"median {np.median(x):7.1f} us   p99 {np.percentile(x, 99):7.1f} us"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--horizon", type=int, default=25, help="cmpc horizon [control periods]")
    ap.add_argument("--any-core", action="store_true", help="do not pin the process to one core")
    args = ap.parse_args(argv)
    if not args.any_core and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    edge = MPCController(omega0=10.036, xi=0.74)
    simulate(edge, seconds=0.1)  # compile / load the kernels outside the timing
    for solver in ("compiled", "osqp"):
        simulate(ConstrainedMPC(args.horizon, qp_solver=solver), seconds=0.1)

    solves = {"compiled": [], "osqp": []}
    calls = {"compiled": [], "osqp": []}
    failures = {"compiled": 0, "osqp": 0}
    wall = {"compiled": np.inf, "osqp": np.inf}
    inner_ns: list[np.ndarray] = []
    for _ in range(args.repeats):
        for solver in ("compiled", "osqp"):
            timed = _TimedCalls(ConstrainedMPC(args.horizon, qp_solver=solver))
            t0 = time.perf_counter()
            simulate(timed, seconds=5.0)
            wall[solver] = min(wall[solver], time.perf_counter() - t0)
            solves[solver] += timed.inner.solve_times
            calls[solver] += timed.times
            failures[solver] += timed.inner.qp_failures
            if solver == "compiled":
                p = timed.inner._params
                rows = np.array(timed.rows)
                s = np.zeros(cmpc_state_size(p))
                ns = np.zeros(len(rows))
                for _pass in range(2):  # the first pass compiles the replay
                    cmpc_init(p, s)
                    _replay_timed(p, s, rows, ns)
                inner_ns.append(ns.copy())
    s_probe = np.zeros(cmpc_state_size(p))
    x = rows[100]
    _empty(p, s_probe, *x)
    dispatch = []
    for _ in range(2000):
        t0 = time.perf_counter()
        _empty(p, s_probe, *x)
        dispatch.append(time.perf_counter() - t0)
    # The same run in the compiled closed-loop driver (cmpc as a sampled CompiledLaw), against its Python calls.
    wall_loop, _ = _best_wall(lambda: ConstrainedMPC(args.horizon), args.repeats)
    same = bool(
        np.array_equal(
            simulate(ConstrainedMPC(args.horizon), seconds=5.0).q,
            simulate(ConstrainedMPC(args.horizon), seconds=5.0, compiled=False).q,
        )
    )
    wall_sampled, _ = _best_wall(lambda: SampledLaw(edge, 0.01), args.repeats)
    wall_kernel, _ = _best_wall(lambda: edge, args.repeats)

    inner = np.concatenate(inner_ns) * 1e-3
    osqp = np.asarray(solves["osqp"]) * 1e6
    from_py = np.asarray(solves["compiled"]) * 1e6
    n = len(osqp)
    print(f"horizon N = {args.horizon} (x 10 ms), {n} QPs per solver over {args.repeats} runs")
    print(f"QP failures: compiled {failures['compiled']}, OSQP {failures['osqp']}")
    print(f"OSQP solve per period:                      {_median_p99(osqp)}")
    print(f"compiled period, timed in compiled code:    {_median_p99(inner)}")
    print(f"compiled period, called from Python:        {_median_p99(from_py)}")
    print(f"  (numba dispatch of 22 arguments, empty:   median {np.median(dispatch) * 1e6:7.1f} us)")
    print(
        f"ratio OSQP / compiled (in compiled code):   median {np.median(osqp) / np.median(inner):7.1f}     "
        f"p99 {np.percentile(osqp, 99) / np.percentile(inner, 99):7.1f}"
    )
    print(f"compiled QPs of one 5 s run, summed:        {inner.sum() / args.repeats * 1e-6:7.4f} s")
    for solver in ("compiled", "osqp"):
        print(f"controller call per period ({solver:8s}):    {_median_p99(np.asarray(calls[solver]) * 1e6)}")
    for solver in ("compiled", "osqp"):
        print(f"5 s closed loop, cmpc {solver:8s} (Python loop): {wall[solver]:7.3f} s")
    print(
        f"5 s closed loop, cmpc in the compiled driver: {wall_loop:7.4f} s  (target <= 0.01 s; q the same bits as its Python calls: {same})"
    )
    w = wall["compiled"]
    print(
        f"5 s closed loop, analytic MPC sampled 10 ms (driver): {wall_sampled:7.3f} s  ratio cmpc Python loop/this {w / wall_sampled:6.1f}"
    )
    print(
        f"5 s closed loop, analytic MPC in kernel:       {wall_kernel:7.3f} s  ratio cmpc compiled/this {w / wall_kernel:6.0f}"
        f" (cmpc in the driver: {wall_loop / wall_kernel:5.1f})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
