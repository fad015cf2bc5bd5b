"""The tournament's evaluation against the library's per-design path, on the same work.

Run: ``python benchmarks/bench_tournament.py [--plants 100] [--designs 3]``.

The same ``--designs`` MPC/PID designs (one compiled law) on ``--plants`` plants of seed 2026,
the thesis step, both injection points: spec v1 and both spec v2 experiments.

1. **Baseline**, the library one design at a time: :func:`arm3dof.robust.evaluate_over_plants`
   (spec v1) and :func:`arm3dof.robust.evaluate_spec_v2` per design and injection point.
2. **Tournament**: :func:`arm3dof.robust.tournament.evaluate_designs`, every design batched in the
   same chunks, spec v1 and v2 of a chunk in one task.

Both are timed (wall and this process's CPU time, numba's threads included) after one warm-up
of each, the verdicts are checked to be identical, and the ratio printed; then the per-triple
CPU cost (plant x reference x injection point) extrapolated to the section's volume.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _designs(k: int) -> dict:
    from arm3dof.control import MPCController, PIDController

    pool = [MPCController(7.5, 0.74), PIDController(), MPCController(10.036, 0.74), MPCController(5.0, 0.9)]
    return {f"d{i}": pool[i % len(pool)] for i in range(k)}


def _baseline(designs: dict, sample) -> dict:
    from arm3dof.robust import evaluate_over_plants, evaluate_spec_v2

    out = {}
    for name, c in designs.items():
        n = len(sample.plants)
        out[name] = {"torque": evaluate_over_plants(c, n, 2026, sample=sample).meets_spec}
        for at in ("torque", "chi"):
            out[name][at + "/v2"] = evaluate_spec_v2(c, sample=sample, seed=2026, disturbance_at=at).meets_spec
        out[name]["chi"] = evaluate_over_plants(c, n, 2026, sample=sample, disturbance_at="chi").meets_spec
    return out


def _tournament(designs: dict, sample, refs) -> dict:
    from arm3dof.robust.tournament import evaluate_designs

    res = evaluate_designs(designs, sample, refs, [len(sample.plants)])
    out = {}
    for name, o in res.items():
        out[name] = {at: o.runs[("thesis step", at)]["v1"] for at in ("torque", "chi")}
        out[name].update({at + "/v2": o.runs[("thesis step", at)]["v2"] for at in ("torque", "chi")})
    return out


def _timed(fn, *args):
    w, c = time.perf_counter(), time.process_time()
    out = fn(*args)
    return out, time.perf_counter() - w, time.process_time() - c


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--plants", type=int, default=100)
    p.add_argument("--designs", type=int, default=3)
    args = p.parse_args(argv)

    from arm3dof.robust import draw_plants
    from arm3dof.robust.references import reference_set

    sample = draw_plants(args.plants, 2026)
    refs = reference_set(2026)[:1]
    designs = _designs(args.designs)
    small = draw_plants(4, 2026)
    _baseline(designs, small)  # load the kernels outside the timings
    _tournament(designs, small, refs)
    base, wb, cb = _timed(_baseline, designs, sample)
    ours, wt, ct = _timed(_tournament, designs, sample, refs)
    same = all(np.array_equal(base[d][k], ours[d][k]) for d in designs for k in base[d])
    triples = args.designs * args.plants * 2
    print(f"{args.designs} designs x {args.plants} plants x 2 injection points, thesis step, spec v1 + v2:")
    print(f"  library, per design  {wb:7.2f} s wall  {cb:7.2f} s CPU")
    print(f"  tournament, batched  {wt:7.2f} s wall  {ct:7.2f} s CPU")
    print(f"  library / tournament: {wb / wt:.2f} (wall), {cb / ct:.2f} (CPU)   identical verdicts: {same}")
    per = ct / triples
    print(f"  tournament CPU per (plant, reference, point): {1e3 * per:.2f} ms")
    section = 2 * (1000 + 6 * 200)
    print(f"  one design of this law at the section's volume ({section} triples): {per * section:.0f} s CPU")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
