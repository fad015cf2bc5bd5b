"""Speed of the constrained MPC (OSQP), against the thesis's analytic law in the same process.

    python benchmarks/bench_cmpc.py [--repeats 5] [--horizon 25] [--any-core]

Runs the thesis step (5 s, RK4 1 ms, control period 10 ms) and prints

* the median and 99th percentile of the OSQP solve time per control period (501 solves a
  run, every run's solves pooled), and of the whole controller call (QP set-up + solve);
* the wall time of the 5 s closed loop with :class:`~arm3dof.control.ConstrainedMPC`
  (target: <= 1 s on one core), and, as baselines, the analytic law
  ``MPCController(omega0=10.036)`` run (a) sampled at the same 10 ms through the same
  Python loop (:class:`~arm3dof.control.SampledLaw`) and (b) inside the compiled kernel
  (continuous time), with the ratios cmpc / baseline.

The process is pinned to one core (unless ``--any-core``); the best of ``--repeats`` wall
times is reported (the machine is shared), the kernels are compiled before timing.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from arm3dof import simulate
from arm3dof.control import ConstrainedMPC, MPCController, SampledLaw


def _best_wall(make, repeats: int) -> tuple[float, object]:
    best, ctrl = np.inf, None
    for _ in range(repeats):
        ctrl = make()
        t0 = time.perf_counter()
        simulate(ctrl, seconds=5.0)
        best = min(best, time.perf_counter() - t0)
    return best, ctrl


class _TimedCalls:
    """Wraps a sampled controller and times each whole call."""

    def __init__(self, inner: ConstrainedMPC) -> None:
        self.inner = inner
        self.control_period = inner.control_period
        self.times: list[float] = []

    def reset(self) -> None:
        self.inner.reset()

    def __call__(self, t, q, qd, r, rd):
        t0 = time.perf_counter()
        tau = self.inner(t, q, qd, r, rd)
        self.times.append(time.perf_counter() - t0)
        return tau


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
    simulate(ConstrainedMPC(args.horizon), seconds=0.1)

    solves, calls = [], []
    failures = 0
    wall_cmpc = np.inf
    for _ in range(args.repeats):
        timed = _TimedCalls(ConstrainedMPC(args.horizon))
        t0 = time.perf_counter()
        simulate(timed, seconds=5.0)
        wall_cmpc = min(wall_cmpc, time.perf_counter() - t0)
        solves += timed.inner.solve_times
        calls += timed.times
        failures += timed.inner.qp_failures
    wall_sampled, _ = _best_wall(lambda: SampledLaw(edge, 0.01), args.repeats)
    wall_kernel, _ = _best_wall(lambda: edge, args.repeats)

    s, c = np.asarray(solves) * 1e6, np.asarray(calls) * 1e6
    print(f"horizon N = {args.horizon} (x 10 ms), {len(s)} QPs over {args.repeats} runs, {failures} QP failures")
    print(f"OSQP solve per period:      median {np.median(s):7.1f} us   p99 {np.percentile(s, 99):7.1f} us")
    print(f"controller call per period: median {np.median(c):7.1f} us   p99 {np.percentile(c, 99):7.1f} us")
    print(f"5 s closed loop, cmpc:                       {wall_cmpc:7.3f} s  (target <= 1 s)")
    print(
        f"5 s closed loop, analytic MPC sampled 10 ms: {wall_sampled:7.3f} s  ratio cmpc/this {wall_cmpc / wall_sampled:6.1f}"
    )
    print(
        f"5 s closed loop, analytic MPC in kernel:     {wall_kernel:7.3f} s  ratio cmpc/this {wall_cmpc / wall_kernel:6.0f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
