"""Batch-runner throughput against a plain-Python loop, measured in the same process.

    python benchmarks/bench_core.py [--sims 2040] [--seconds 5]

Prints closed-loop RK4 steps per second of ``arm3dof.simulate_batch`` (numba, all cores)
and of the plain-Python reference (``benchmarks/_pure_python.py``), and their ratio.
The first call compiles (or loads the on-disk cache); it is timed separately.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _pure_python

from arm3dof import PIDController, simulate_batch


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sims", type=int, default=2040)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    gains = rng.uniform([0, 0, 0, 0, 0, 0, 0, 0, 0], [60, 60, 60, 3, 3, 3, 15, 15, 15], size=(args.sims, 9))
    ctrls = [PIDController(kp=g[:3], ki=g[3:6], kd=g[6:]) for g in gains]
    steps = args.sims * round(args.seconds / 1e-3)

    t0 = time.perf_counter()
    simulate_batch(ctrls[:2], seconds=0.01)
    print(f"first call (compile or cache load): {time.perf_counter() - t0:.2f} s")
    best = np.inf
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        simulate_batch(ctrls, seconds=args.seconds)
        best = min(best, time.perf_counter() - t0)
    batch_rate = steps / best
    print(
        f"batch runner: {args.sims} sims x {args.seconds:g} s at 1 ms in {best:.3f} s = {batch_rate / 1e6:.2f} M steps/s"
    )

    n_py = 2
    t0 = time.perf_counter()
    for g in gains[:n_py]:
        _pure_python.iae_pid(g[:3], g[3:6], g[6:], seconds=1.0)
    py_time = time.perf_counter() - t0
    py_rate = n_py * 1000 / py_time
    print(f"plain Python: {py_rate / 1e3:.1f} k steps/s ({n_py} sims x 1 s)")
    print(f"ratio batch / plain Python: {batch_rate / py_rate:.0f}x")
    print(
        f"2040 x 5000 steps: batch {2040 * 5000 / batch_rate:.2f} s, plain Python {2040 * 5000 / py_rate / 60:.1f} min (extrapolated)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
