"""tune-pid speed: the default GA on the numba batch runner against the same GA in plain Python.

    python benchmarks/bench_tune_pid.py [--repeats 3] [--command-repeats 3] [--python-generations 2] [--skip-command]

Prints, measured in this process (the machine may be shared, so run it on a quiet one):

* the kernel load from numba's on-disk cache (done once per process, before the GA);
* the default GA (population 40, 50 generations, 5 s at 1 ms: 1910 closed-loop simulations,
  at most 40 + 50 x 38, as pygad reuses the fitness of the elites and of offspring it has
  already seen) driven by :func:`arm3dof.simulate_batch`, one
  batch per generation, best of ``--repeats`` runs, split into simulation and pygad time;
* what the kernel alone allows: one generation's batch (38 runs) on one thread, and the GA's
  simulations at that rate spread perfectly over the threads (the GA cannot go below it
  without a faster kernel or fewer simulations);
* the whole command ``arm3dof tune-pid --quiet --out DIR`` (report included), a new process
  each time, wall time, best of ``--command-repeats`` (3);
* the same GA (same seed, operators, model and horizon) driven by the plain-Python
  simulation of ``benchmarks/_pure_python.py`` (pure Python loop, ``math`` only, checked
  against the kernel in ``tests/test_benchmarks_baseline.py``) for a few generations,
  extrapolated to the default run's number of simulations, and the ratio.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _pure_python

from arm3dof import PIDController, simulate_batch
from arm3dof.tuning.pid import PIDObjective, TunePIDConfig, tune


class TimedObjective(PIDObjective):
    """The batch cost, timing the simulations."""

    seconds = 0.0

    def __call__(self, genes):
        t0 = time.perf_counter()
        try:
            return super().__call__(genes)
        finally:
            self.seconds += time.perf_counter() - t0


class PlainPythonObjective(PIDObjective):
    """The same cost with each candidate simulated by the plain-Python loop, one at a time."""

    seconds = 0.0

    def __call__(self, genes):
        t0 = time.perf_counter()
        genes = np.asarray(genes, dtype=np.float64).reshape(-1, 9)
        cost = np.array(
            [
                _pure_python.iae_pid(g[0:3], g[3:6], g[6:9], seconds=self.config.horizon, dt=self.config.dt)
                for g in genes
            ]
        )
        self.simulations += len(genes)
        self.seconds += time.perf_counter() - t0
        return cost


def _seconds(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def _time_command(repeats: int) -> None:
    walls = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        for _ in range(repeats):
            t0 = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "arm3dof.cli", "tune-pid", "--quiet", "--out", str(out)],
                check=True,
                capture_output=True,
            )
            walls.append(time.perf_counter() - t0)
        t = json.loads((out / "result.json").read_text())["timing"]
    print(
        f"whole command `arm3dof tune-pid --quiet --out DIR`: {min(walls):.2f} s "
        f"(runs: {', '.join(f'{w:.2f}' for w in walls)} s); its last run: GA {t['ga_seconds']:.2f} s, "
        f"report {t['report_seconds']:.2f} s, before the GA and after the report "
        f"{walls[-1] - t['ga_seconds'] - t['report_seconds']:.2f} s (interpreter, imports, kernel load, writing)"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3, help="runs of the numba GA (best is reported)")
    ap.add_argument("--python-generations", type=int, default=2, help="generations of the plain-Python GA")
    ap.add_argument("--command-repeats", type=int, default=3, help="runs of the whole command (best is reported)")
    ap.add_argument("--skip-command", action="store_true", help="do not time the whole command")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    simulate_batch([PIDController()], seconds=1e-3)
    print(f"kernel load (numba cache) in this process: {time.perf_counter() - t0:.2f} s")

    config = TunePIDConfig()
    runs = []
    for _ in range(max(1, args.repeats)):
        obj = TimedObjective(config)
        res = tune(config, objective=obj)
        runs.append((res.ga_seconds, obj.seconds, res))
    ga_s, sim_s, res = min(runs, key=lambda r: r[0])
    print(
        f"numba GA, default run: {res.simulations} simulations in {ga_s:.2f} s "
        f"(runs: {', '.join(f'{r[0]:.2f}' for r in runs)} s); simulation {sim_s:.2f} s, pygad + Python "
        f"{ga_s - sim_s:.2f} s ({1e3 * (ga_s - sim_s) / config.generations:.1f} ms per generation); "
        f"IAE {res.fitness:.5f}"
    )
    print(f"  target <= 1.2 s (issue 16): {'met' if ga_s <= 1.2 else 'NOT met'} on this machine now")

    import numba

    obj = PIDObjective(config)
    genes = np.random.default_rng(config.seed).uniform(
        config.lower, config.upper, (config.population - config.elitism, 9)
    )
    previous = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        one = min(_seconds(lambda: obj.simulate(genes)) for _ in range(5)) / len(genes)
    finally:
        numba.set_num_threads(previous)
    print(
        f"one generation's batch on one thread: {1e3 * one:.3f} ms per simulation; {res.simulations} simulations over "
        f"{previous} threads: {one * res.simulations / previous:.2f} s at best (GA above: {ga_s:.2f} s)"
    )

    if not args.skip_command:
        _time_command(max(1, args.command_repeats))

    g = max(1, args.python_generations)
    py_config = TunePIDConfig(generations=g)
    py_obj = PlainPythonObjective(py_config)
    py_res = tune(py_config, objective=py_obj)
    per_sim = py_obj.seconds / py_obj.simulations
    pygad_per_gen = (py_res.ga_seconds - py_obj.seconds) / g
    extrapolated = per_sim * res.simulations + pygad_per_gen * config.generations
    check = np.max(np.abs(np.asarray(py_res.history_best) - np.asarray(res.history_best[: g + 1])))
    print(
        f"plain-Python GA: {g} generations, {py_obj.simulations} simulations in {py_res.ga_seconds:.1f} s "
        f"({1e3 * per_sim:.0f} ms per simulation); its best cost per generation matches the numba GA's "
        f"to {check:.1e}"
    )
    print(f"  extrapolated to the default run's {res.simulations} simulations: {extrapolated:.0f} s")
    print(f"ratio plain Python / numba batch: {extrapolated / ga_s:.0f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
