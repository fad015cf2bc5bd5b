"""Robust evaluation: simulations per second, local vs Ray on the same work, and wall time against N.

Run: ``python benchmarks/bench_robust.py [--plants 10 100 1000] [--ray-plants 200] [--ray-address HOST:PORT]``.

1. **Local vs Ray, one run.** The same evaluation (thesis-gain PID on ``--ray-plants`` plants
   of the default distribution, 10 s disturbed steps, chunks of 50 runs) on the local backend
   and on Ray (a local instance with this machine's CPUs, or ``--ray-address``); the results
   are checked to be identical and the ratio of the two rates (the overhead of Ray here) printed.
   Ray's start-up is timed apart.
2. **Wall time against N.** The local evaluation for each ``--plants`` N (drawing the plants
   included), and the extrapolation of the largest measured rate to 10^4 and 10^5 plants and
   to one robust GA generation (40 candidates x N).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _evaluate(n: int, executor=None, chunk_size: int = 50):
    from arm3dof.control import PIDController
    from arm3dof.robust import evaluate_over_plants

    t0 = time.perf_counter()
    ev = evaluate_over_plants(PIDController(), n, 2022, executor=executor, chunk_size=chunk_size)
    return ev, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plants", type=int, nargs="+", default=[10, 100, 1000])
    p.add_argument("--ray-plants", type=int, default=200)
    p.add_argument("--ray-address", default=None)
    args = p.parse_args(argv)

    from arm3dof.distributed import LocalExecutor, RayExecutor

    _evaluate(2)  # load the kernels outside the timings
    local, t_local = _evaluate(args.ray_plants, LocalExecutor())
    local, t_local = _evaluate(args.ray_plants, LocalExecutor())  # the second of two, as for Ray
    t0 = time.perf_counter()
    with RayExecutor(args.ray_address) as ray_ex:
        t_start = time.perf_counter() - t0
        _evaluate(16, ray_ex, chunk_size=1)  # every worker loads the kernels (once per worker)
        _evaluate(args.ray_plants, ray_ex)
        remote, t_ray = _evaluate(args.ray_plants, ray_ex)  # the second of two
        info = ray_ex.describe()
    same = all(
        np.array_equal(getattr(local, k), getattr(remote, k)) for k in ("iae", "final_error", "meets_spec", "overshoot")
    )
    n = args.ray_plants
    print(f"local vs ray, {n} plants x 10 s (chunks of 50), Ray on {info['cpus']:g} CPUs at {info['nodes']}:")
    print(f"  local  {t_local:7.2f} s  {n / t_local:8.1f} simulations/s")
    print(f"  ray    {t_ray:7.2f} s  {n / t_ray:8.1f} simulations/s  (start-up {t_start:.1f} s, not included)")
    print(f"  ray / local rate: {t_local / t_ray:.3f}   identical results: {same}")
    print("wall time of the local evaluation against N (plants drawn, runs, gathered):")
    rate = float("nan")
    for n in args.plants:
        _, t = _evaluate(n)
        rate = n / t
        print(f"  N = {n:>6}: {t:8.2f} s  ({rate:.1f} plants/s)")
    for n in (10_000, 100_000):
        print(f"  N = {n:>6}: ~{n / rate:8.0f} s  (extrapolated at {rate:.1f} plants/s)")
    for n in (100, 1000):
        gen = 40 * n / rate
        print(
            f"  one robust GA generation, 40 candidates x {n} plants: ~{gen:.0f} s; 50 generations ~{50 * gen / 60:.0f} min"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
