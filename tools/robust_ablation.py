"""The design-variable ablation of robust PID tuning: ``reports/robust-tuning/ablation.json``.

Four ``tune-pid --plants`` runs that add one design variable at a time (gains only, + the
friction fraction, + the integrator clamp, + wider gain bounds), each re-evaluated on the
held-out plants of the ``robust-tuning`` report (1000 plants, seed 7) and on the nominal
thesis step. The runs are smaller than the shipped one (population 16, 12 generations,
40 tuning plants; the shipped run: 40, 50, 100) so that the four fit in a few minutes on
two cores; the note in the JSON says so.

Run: ``python tools/robust_ablation.py [--out reports/robust-tuning/ablation.json]``.
"""

from __future__ import annotations

import argparse
import shlex
import time

from arm3dof._io import write_json
from arm3dof.control import pid_from_design
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.reports.robust_tuning import HELD_OUT_SEED
from arm3dof.robust import evaluate_over_plants
from arm3dof.tuning.pid import TunePIDConfig, tune

BUDGET = ["--plants", "40", "--plant-seed", "1", "--population", "16", "--generations", "12", "--seed", "0"]
WIDE = ["--bounds", "0", "120", "0", "10", "0", "30"]
RUNS = {
    "gains only (thesis bounds)": [],
    "+ friction fraction": ["--friction-bounds", "0", "1"],
    "+ integrator clamp": ["--friction-bounds", "0", "1", "--clamp-bounds", "0.001", "1"],
    "+ wider gain bounds": ["--friction-bounds", "0", "1", "--clamp-bounds", "0.001", "1", *WIDE],
}


def _config(extra: list[str]) -> TunePIDConfig:
    kw: dict = {"plants": 40, "plant_seed": 1, "population": 16, "generations": 12, "seed": 0}
    if "--friction-bounds" in extra:
        kw["friction_bounds"] = (0.0, 1.0)
    if "--clamp-bounds" in extra:
        kw["clamp_bounds"] = (0.001, 1.0)
    if "--bounds" in extra:
        kw.update(kp_bounds=(0.0, 120.0), ki_bounds=(0.0, 10.0), kd_bounds=(0.0, 30.0))
    return TunePIDConfig(**kw)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="reports/robust-tuning/ablation.json")
    args = p.parse_args()
    runs = []
    for name, extra in RUNS.items():
        t0 = time.perf_counter()
        result = tune(_config(extra))
        seconds = time.perf_counter() - t0
        ctrl = pid_from_design({**result.gains, **result.design})
        held = evaluate_over_plants(ctrl, 1000, HELD_OUT_SEED).summary()
        m = compute_metrics(run_experiment(ctrl, "step"))
        lim = result.design["integrator_limit"]
        runs.append(
            {
                "name": name,
                "command": shlex.join(["tune-pid", *BUDGET, *extra]),
                "gains": {k: list(v) for k, v in result.gains.items()},
                "design": {
                    "friction_fraction": result.design["friction_fraction"],
                    "integrator_limit": None if lim == float("inf") else lim,
                },
                "fitness": result.fitness,
                "tuning": result.robust,
                "held_out": held,
                "nominal_step": {"iae": m["iae"], "saturated_fraction": m["saturated_fraction"]},
                "timing": {"seconds": seconds, "simulations": result.simulations},
            }
        )
        print(f"{name}: held-out {100 * held['pass_rate']:.1f} %, nominal IAE {m['iae']:.4f} ({seconds:.0f} s)")
    note = (
        "Smaller runs than the shipped one (population 16, 12 generations, 40 tuning plants, plant seed 1, GA seed 0; "
        "the shipped run: 40, 50, 100), each adding one design variable; held-out: 1000 plants, seed "
        f"{HELD_OUT_SEED}. Regenerate with `python tools/robust_ablation.py`."
    )
    write_json(args.out, {"note": note, "runs": runs})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
