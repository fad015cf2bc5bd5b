"""The files of a robust ``tune-mpc --plants`` run: ``result.json``, ``report.md`` and ``fitness.png``.

``result.json`` holds exactly ``controller``, ``design``, ``fitness``, ``history`` {best, mean},
``config``, ``seed``, ``robust`` (the design's outcome on the tuning plants), ``timing``,
``versions`` and ``command``: what the tournament report reads, and what
:func:`arm3dof.tuning.mpc.controller_from_design` turns back into the controller. The report
sets the design beside a baseline on the same tuning plants and objective (the thesis's
MPC at omega0 = 7.5, or the constrained MPC's hand-set weights at the same horizon and period)
and gives both on the nominal thesis step (5 s, no disturbance, the thesis's experiment).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from arm3dof._format import md_table
from arm3dof._io import dumps_json
from arm3dof.control import ConstrainedMPC, MPCController
from arm3dof.model import ThesisModel
from arm3dof.simulation import simulate_batch
from arm3dof.tuning._ga import finish_timing, run_timing
from arm3dof.tuning.mpc._robust import RobustMPCObjective, RobustMPCResult, build_controller
from arm3dof.tuning.pid import fitness_figure, png_bytes, versions

__all__ = ["ROBUST_OUTPUT_FILES", "baseline_controller", "robust_files", "robust_result_document"]

#: the files of a robust run, in the order they are moved into place (result.json last)
ROBUST_OUTPUT_FILES = ("fitness.png", "report.md", "result.json")
#: [s] the nominal thesis step of the report
NOMINAL_SECONDS = 5.0


def baseline_controller(result: RobustMPCResult) -> MPCController | ConstrainedMPC:
    """Return the untuned design of the same law, with the full nominal friction.

    That is the thesis's MPC (omega0 7.5, xi 0.74), or cmpc's default weights at the run's
    horizon and period.
    """
    cfg = result.config
    if cfg.controller == "mpc":
        return MPCController(7.5, 0.74, model=ThesisModel())
    steps, period = cfg.horizon_steps, cfg.control_period
    assert steps is not None and period is not None  # RobustMPCConfig fills both for cmpc
    return ConstrainedMPC(steps, period)


def robust_result_document(
    result: RobustMPCResult, timing: dict[str, Any], found_versions: dict[str, str], command: str
) -> dict[str, Any]:
    """Return the ``result.json`` document (exactly the keys of the module documentation)."""
    return {
        "controller": result.config.controller,
        "design": result.design,
        "fitness": result.fitness,
        "history": {"best": list(result.history_best), "mean": list(result.history_mean)},
        "config": result.config.to_dict(),
        "seed": result.config.seed,
        "robust": result.robust,
        "timing": timing,
        "versions": found_versions,
        "command": command,
    }


def _nominal(ctrls: list) -> list[dict[str, float]]:
    """IAE, peak |tau| and saturation of each controller on the thesis step (5 s, no disturbance)."""
    out = []
    for c in ctrls:  # one law a batch (the tuned and the baseline cmpc may differ in nothing but weights)
        res = simulate_batch([c], seconds=NOMINAL_SECONDS, dt=1e-3)
        out.append(
            {
                "iae": float(res.iae[0]),
                "peak_torque": float(res.tau_peak_abs[0].max()),
                "saturated_fraction": float(res.saturated_fraction[0]),
            }
        )
    return out


def _design_rows(result: RobustMPCResult) -> list[list[str]]:
    d = result.design
    if result.config.controller == "mpc":
        return [
            ["omega0 [rad/s] (joints 1, 2, 3)", ", ".join(f"{v:.4f}" for v in d["omega0"]), "7.5, 7.5, 7.5"],
            ["xi", f"{d['xi']:.4f}", "0.74"],
            ["friction fraction (viscous cancelled)", f"{d['friction_fraction']:.4f}", "1"],
        ]
    default = ConstrainedMPC.__init__.__kwdefaults__
    rows = [
        [f"{w.replace('_', ' ')} (joints 1, 2, 3)", ", ".join(f"{v:.4g}" for v in d[w]), f"{default[w]:g} each"]
        for w in ("position_weight", "velocity_weight", "move_weight")
    ]
    rows += [
        ["observer gain", f"{d['observer_gain']:.4f}", f"{default['observer_gain']:g}"],
        ["friction fraction (viscous cancelled)", f"{d['friction_fraction']:.4f}", "1"],
        ["horizon [periods], control period [s]", f"{d['horizon']}, {d['control_period']:g}", "the same"],
    ]
    return rows


def robust_files(result: RobustMPCResult, *, command: str, started: float | None = None) -> dict[str, bytes]:
    """Return the files of :data:`ROBUST_OUTPUT_FILES`, as bytes by name.

    ``started``: ``time.perf_counter()`` at which the caller started, for ``timing.total_seconds``
    (default: the kernel load, the GA and this report, added up).
    """
    t_report = time.perf_counter()
    cfg = result.config
    tuned = build_controller(cfg.controller, result.design)
    base = baseline_controller(result)
    objective = RobustMPCObjective(cfg)
    baseline = objective.controller_summary(base)
    nominal_tuned, nominal_base = _nominal([tuned, base])
    found = versions()
    backend = result.backend if result.backend is not None else {"backend": "local"}
    timing = run_timing(result.warmup_seconds, result.ga_seconds, result.simulations, result.threads, backend)
    label = {"mpc": "analytic MPC law (eqs. 4.17-4.30)", "cmpc": "constrained MPC (one QP per control period)"}
    base_name = "thesis MPC 7.5" if cfg.controller == "mpc" else "cmpc default weights"
    r = result.robust
    spec = {"objective": f"{cfg.robust_objective} robust", "population": cfg.population, "seed": cfg.seed}
    spec["thesis_line"] = None
    arrays = {"history_best": np.asarray(result.history_best), "history_mean": np.asarray(result.history_mean)}
    files: dict[str, bytes] = {"fitness.png": png_bytes(fitness_figure(spec, arrays))}
    text = [
        f"# tune-mpc --controller {cfg.controller} --plants {cfg.plants}: the {label[cfg.controller]}, tuned robustly",
        "",
        f"Genes {', '.join(f'`{g}`' for g in cfg.genes)}, searched by the GA of `tune-pid` (tournament k = 3, SBX "
        f"eta 30, polynomial mutation eta 20 with probability 1/{cfg.n_genes}, elite {cfg.to_dict()['ga']['keep_elitism']}"
        f"), population {cfg.population}, {cfg.generations} generations, seed {cfg.seed}. Every candidate ran on the "
        f"same {r['plants']} plants (plant seed {r['plant_seed']}; masses and pulse x U(1 -/+ {r['mass_spread']:g}), "
        f"friction x U(1 -/+ {r['friction_spread']:g}); the disturbed 10 s step of spec v1), scored with the "
        f"`{r['objective']}` objective: per plant min(IAE, C0) + C0 if it misses spec v1, C0 = "
        f"{r['penalty_per_failing_plant']:.4g}. A commanded torque beyond 40 N m at any sample fails the plant.",
        "",
        "## Design",
        "",
        md_table(["variable", "tuned", base_name], _design_rows(result)),
        "",
        f"Best cost: **{result.fitness:.5f}** ({base_name} on the same plants with the same objective: "
        f"{baseline['cost']:.5f}).",
        "",
        "## On the tuning plants and on the nominal step",
        "",
        md_table(
            ["", "tuned", base_name],
            [
                [
                    "meet spec v1 (tuning plants)",
                    f"{100 * r['tuning_pass_rate']:.1f} %",
                    f"{100 * baseline['tuning_pass_rate']:.1f} %",
                ],
                [
                    "mean IAE (tuning plants) [rad s]",
                    f"{r['tuning_mean_iae']:.5f}",
                    f"{baseline['tuning_mean_iae']:.5f}",
                ],
                [
                    "mean cost, CVaR 10 % cost",
                    f"{r['tuning_mean_cost']:.5f}, {r['tuning_cvar_cost']:.5f}",
                    f"{baseline['tuning_mean_cost']:.5f}, {baseline['tuning_cvar_cost']:.5f}",
                ],
                ["nominal step IAE (5 s) [rad s]", f"{nominal_tuned['iae']:.5f}", f"{nominal_base['iae']:.5f}"],
                [
                    "nominal step peak torque [N m]",
                    f"{nominal_tuned['peak_torque']:.4f}",
                    f"{nominal_base['peak_torque']:.4f}",
                ],
                [
                    "nominal step saturated share",
                    f"{nominal_tuned['saturated_fraction']:.4f}",
                    f"{nominal_base['saturated_fraction']:.4f}",
                ],
            ],
        ),
        "",
        "The tuning plants are not a test: the held-out evaluation is the tournament report's.",
        "",
        "## Fitness per generation",
        "",
        "![fitness per generation](fitness.png)",
        "",
        "## Work",
        "",
        f"{result.simulations} closed-loop simulations of 10 s on {result.threads} threads "
        f"(wall times in `result.json`, key `timing`).",
        "",
        f"Command: `{command}`",
        "",
    ]
    files["report.md"] = "\n".join(text).encode("utf-8")
    finish_timing(timing, t_report, started)
    files["result.json"] = dumps_json(robust_result_document(result, timing, found, command)).encode("utf-8")
    return {name: files[name] for name in ROBUST_OUTPUT_FILES}
