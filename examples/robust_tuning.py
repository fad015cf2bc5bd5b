"""Tune the PID over sampled plants (robust tuning), then check it on plants it was not tuned on.

``tune-pid --plants N`` in Python: every GA candidate runs on the same N plants of
:mod:`arm3dof.robust.plants` (link masses and payload x U(0.7, 1.3), friction x
U(0.5, 1.5), each with its own noise), scored by mean IAE plus a penalty per plant that
misses spec v1. :func:`arm3dof.robust.evaluate_over_plants` then runs the tuned gains and
the thesis's on fresh plants (another seed).

    python examples/robust_tuning.py                 # 20 plants, population 20, 10 generations
    python examples/robust_tuning.py --quick         # 3 plants, population 6, 2 generations
"""

from __future__ import annotations

import argparse

from arm3dof import PIDController
from arm3dof.robust import evaluate_over_plants
from arm3dof.tuning.pid import TunePIDConfig, tune


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a tiny run (seconds), for a smoke test")
    args = parser.parse_args(argv)
    plants, population, generations, check = (3, 6, 2, 10) if args.quick else (20, 20, 10, 200)

    config = TunePIDConfig(population=population, generations=generations, seed=1, plants=plants, plant_seed=1)
    result = tune(config)
    print(f"robust GA on {plants} plants: cost {result.fitness:.3f}")

    for name, ctrl in (("tuned", PIDController(**result.gains)), ("thesis PIDGA", PIDController())):
        summary = evaluate_over_plants(ctrl, n_plants=check, seed=7).summary()
        print(f"{name:12s} on {check} fresh plants: spec v1 pass rate {summary['pass_rate']:.0%}")


if __name__ == "__main__":
    main()
