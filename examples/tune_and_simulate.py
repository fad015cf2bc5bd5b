"""Tune the nine PID gains with the thesis's genetic algorithm, then simulate the tuned arm.

The library route of ``tune-pid``: :func:`arm3dof.tuning.pid.tune` runs the GA (pygad,
IAE of the thesis step as fitness, every generation one compiled batch of simulations),
and :func:`arm3dof.simulate` runs the best gains on the same step.

    python examples/tune_and_simulate.py            # population 40, 50 generations (the thesis's)
    python examples/tune_and_simulate.py --quick    # population 8, 3 generations
"""

from __future__ import annotations

import argparse

import numpy as np

from arm3dof import PIDController, simulate
from arm3dof.tuning.pid import TunePIDConfig, tune


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a tiny GA (seconds), for a smoke test")
    args = parser.parse_args(argv)
    config = TunePIDConfig(population=8, generations=3, seed=1) if args.quick else TunePIDConfig()
    result = tune(config)
    print(f"GA: population {config.population}, {config.generations} generations, IAE {result.fitness:.4f} rad s")
    for name, gains in result.gains.items():
        print(f"  {name} = " + ", ".join(f"{g:.3f}" for g in gains))

    run = simulate(PIDController(**result.gains), seconds=5.0)
    error = np.abs(run.reference[-1, :3] - run.q[-1])
    print(f"after 5 s: |e| = {', '.join(f'{e:.2e}' for e in error)} rad; peak |tau| {np.abs(run.tau).max():.1f} N m")


if __name__ == "__main__":
    main()
