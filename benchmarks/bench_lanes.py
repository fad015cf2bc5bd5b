"""The lane kernels (four runs per vector loop) against ``_run_one`` (one run at a time), in this process.

    python benchmarks/bench_lanes.py [--runs 38] [--repeats 7]

Both paths run the same batches through :func:`arm3dof.simulate_batch`; the baseline is the same
call with the lane kernels bypassed (``closed_loop_batch`` handing every run to ``_run_one``):

* one generation of tune-pid's GA: ``--runs`` random gain sets, thesis plant and nominal model,
  5 s step, 1 ms RK4;
* the same gains on ``--runs`` plants drawn by :func:`arm3dof.robust.plants.draw_plants` (masses and
  friction off nominal: the plant's terms are computed apart from the controller's) with their
  disturbance tables, 10 s, as the robust tuner's chunks; and again with the tables at chi (the
  torque M_nom(q_k) d_k, as the robustness report's second injection point);
* the GA batch recorded (``record=True``: every sample written, as the reports' figures need);
* the GA batch on the rigid-body model (plant and nominal).

Per batch: ms per simulation on one thread and on all of numba's threads, best of ``--repeats``,
alternating the two paths, the ratio, and whether every metric is the same bit for bit.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numba
import numpy as np

from arm3dof import PIDController, RigidBodyModel, simulate_batch
from arm3dof.model import _kernels as K
from arm3dof.robust.plants import draw_plants


def _gains(n: int, seed: int = 0) -> list[PIDController]:
    rng = np.random.default_rng(seed)
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([60.0, 3.0, 15.0])  # the thesis's PIDGA bounds
    return [PIDController(*(tuple(float(v) for v in rng.uniform(lo[j], hi[j], 3)) for j in range(3))) for _ in range(n)]


def _same(a, b) -> bool:
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) and not np.array_equal(x, y, equal_nan=True):
            return False
    recordings = zip(getattr(a, "recordings", None) or [], getattr(b, "recordings", None) or [])
    return all(_same(ra, rb) for ra, rb in recordings)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=38, help="simulations per batch (a GA generation: 38)")
    ap.add_argument("--repeats", type=int, default=7, help="timed calls per path (best is reported)")
    args = ap.parse_args(argv)

    ctrls = _gains(args.runs)
    sample = draw_plants(args.runs, seed=1)
    batches = {
        "GA generation (thesis, 5 s)": dict(seconds=5.0),
        "drawn plants (10 s, disturbance tables)": dict(
            plant=sample.plants, seconds=10.0, disturbance_tables=sample.tables
        ),
        "drawn plants, disturbance at chi": dict(
            plant=sample.plants, seconds=10.0, disturbance_tables=sample.tables, disturbance_at="chi"
        ),
        "GA generation recorded": dict(seconds=5.0, record=True),
        "GA generation, rigid-body model": dict(plant=RigidBodyModel(), seconds=5.0),  # nominal = plant's model
    }
    real = K._run_lanes
    scalar = lambda pair, sel, *a: sel  # noqa: E731 - every run to _run_one

    def timed(path, kw, threads):
        K._run_lanes = path
        numba.set_num_threads(threads)
        try:
            t0 = time.perf_counter()
            res = simulate_batch(ctrls, **kw)
            return time.perf_counter() - t0, res
        finally:
            K._run_lanes = real

    all_threads = numba.config.NUMBA_NUM_THREADS
    print(f"{args.runs} simulations per batch, best of {args.repeats}; numba threads: 1 and {all_threads}")
    for name, kw in batches.items():
        timed(real, kw, all_threads)  # compile or load both paths first
        timed(scalar, kw, all_threads)
        line = []
        identical = True
        for threads in sorted({1, all_threads}):
            best = {"lanes": np.inf, "run_one": np.inf}
            for _ in range(args.repeats):
                for label, path in (("lanes", real), ("run_one", scalar)):
                    s, res = timed(path, kw, threads)
                    best[label] = min(best[label], s)
                    if label == "lanes":
                        lanes_res = res
                    else:
                        identical &= _same(lanes_res, res)
            per = {k: 1e3 * v / args.runs for k, v in best.items()}
            line.append(
                f"{threads} thread(s): lanes {per['lanes']:.3f}, _run_one {per['run_one']:.3f} ms/sim "
                f"({best['run_one'] / best['lanes']:.2f}x)"
            )
        print(f"{name}: " + "; ".join(line) + f"; metrics identical: {identical}")
    numba.set_num_threads(all_threads)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
