"""A classical law sampled at 10 ms over plants: Python's SampledLaw (before) vs the compiled batch (after).

    python benchmarks/bench_sampled_law.py [--plants 40] [--repeats 3]

Both run the robustness report's Monte Carlo run (the thesis step, 10 s, pulse and noise on)
of MPC at omega0 = 7.5 sampled every 10 ms, on ``--plants`` sampled plants, in one process:

* **before**: :func:`arm3dof.simulate` of :class:`arm3dof.control.SampledLaw` plant by plant
  (the law evaluated in Python every period, a compiled plant step in between), which is why
  the sampled rows were kept out of the Monte Carlos until this round;
* **after**: :func:`arm3dof.reports.robustness.monte_carlo_sampled`, the same law inside the
  compiled loop (:func:`arm3dof.model._kernels.sampled_law_batch`).

Prints both wall times (best of ``--repeats``, after a warm-up that compiles), their ratio and
the largest IAE difference between the two (rounding: the law's products and the IAE sum are
written in another order).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from arm3dof.control import MPCController, SampledLaw
from arm3dof.reports.robustness import draw_plants, monte_carlo_sampled
from arm3dof.robust.evaluate import _tabulated
from arm3dof.simulation import simulate


def _python(law, plants, tables) -> np.ndarray:
    out = []
    for plant, table in zip(plants, tables):
        r = simulate(SampledLaw(law, 0.01), plant=plant, disturbance=_tabulated(np.array(table)), seconds=10.0)
        y = np.abs(r.reference - r.q).sum(axis=1)
        out.append(float(np.sum(0.5e-3 * (y[1:] + y[:-1]))))
    return np.asarray(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    law = MPCController(7.5, 0.74)
    plants, tables, _ = draw_plants(args.plants, 2022)
    monte_carlo_sampled(SampledLaw(law, 0.01), plants[:2], tables[:2])  # compile / load
    _python(law, plants[:1], tables[:1])
    before, after = [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        iae_py = _python(law, plants, tables)
        before.append(time.perf_counter() - t)
        t = time.perf_counter()
        iae_c = monte_carlo_sampled(SampledLaw(law, 0.01), plants, tables)["iae"]
        after.append(time.perf_counter() - t)
    b, a = min(before), min(after)
    print(f"{args.plants} plants, MPC (omega0 = 7.5) sampled at 10 ms, 10 s each")
    print(f"  before, SampledLaw in Python plant by plant: {b:.3f} s ({1e3 * b / args.plants:.1f} ms per plant)")
    print(f"  after, compiled sampled_law_batch:           {a:.3f} s ({1e3 * a / args.plants:.2f} ms per plant)")
    print(f"  ratio before / after: {b / a:.1f}x; largest |IAE difference| {np.max(np.abs(iae_py - iae_c)):.1e}")


if __name__ == "__main__":
    main()
