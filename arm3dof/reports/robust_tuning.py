"""Robust PID tuning, re-evaluated: the shipped robust gains beside the nominal ones, MPC and RL.

The ``robust-tuning`` section of ``arm3dof report`` reads the shipped run
(``reports/robust-tuning/result.json``, written by the ``tune-pid --plants`` command recorded
in it, and ``ablation.json``, the design-variable ablation, each with its command) and
evaluates on the **same held-out plants** (seed :data:`HELD_OUT_SEED`, never used in
tuning; 1000 plants of the default distribution, disturbance on, 10 s):

* the robust design (its gains, friction fraction and integrator clamp),
* the nominal GA gains (``reports/tune-pid``) and the thesis's Table 5.1 gains,
* MPC at omega0 = 7.5 (the thesis's choice) and at the torque edge 10.036 (``tune-mpc``),
* the shipped RL policies;

and, for every PID design, the nominal thesis step (5 s, no disturbance): IAE and
saturation. :func:`write_evaluation` is also what ``arm3dof robustness --out`` writes:
the summary JSON, the per-plant CSV and empirical CDFs (log axes where the values span
decades).
"""

from __future__ import annotations

import dataclasses
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof._io import atomic_write_bytes, atomic_write_text, dumps_json, read_json, write_json
from arm3dof.control import PIDController, load_pid_design, pid_from_design
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.reports.common import cdf_figure, fmt, md_table, save_figure
from arm3dof.reports.robustness import PERTURBATION, PERTURBATION_SEED, _cell, perturbations
from arm3dof.robust import evaluate_over_plants
from arm3dof.robust.plants import DRAW_COLUMNS
from arm3dof.tuning.pid import RobustPIDObjective, TunePIDConfig, TunePIDResult, report

__all__ = ["HELD_OUT_SEED", "build_robust_tuning", "cdf_figure", "evaluation_files", "write_evaluation"]

#: seed of the held-out plants (tuning uses --plant-seed 1 and smaller; the robustness report 2022)
HELD_OUT_SEED = 7


def _csv(ev) -> str:
    cols = ["iae", "overshoot", "settling_time", "peak_torque", "saturated_fraction", "diverged", "meets_spec"]

    head = ["plant", *cols, "e1_final", "e2_final", "e3_final", *(f"factor_{c}" for c in DRAW_COLUMNS)]
    lines = [",".join(head)]
    for i in range(ev.n_plants):
        row = [str(i)]
        row += [repr(float(getattr(ev, c)[i])) for c in cols[:5]]
        row += [str(int(ev.diverged[i])), str(int(ev.meets_spec[i]))]
        row += [repr(float(x)) for x in ev.final_error[i]] + [repr(float(x)) for x in ev.draws[i]]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def evaluation_files(ev, title: str) -> dict[str, bytes]:
    """``robustness.json`` (the ``--json`` document), ``plants.csv`` and ``cdf.png`` of one evaluation, as bytes."""
    fig = cdf_figure({title: ev}, f"Empirical CDFs over {ev.n_plants} plants (seed {ev.seed})")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return {
        "robustness.json": dumps_json(ev.summary()).encode(),
        "plants.csv": _csv(ev).encode(),
        "cdf.png": buf.getvalue(),
    }


def write_evaluation(out: Path, ev, title: str) -> list[Path]:
    """Write :func:`evaluation_files` into ``out`` (inside a report's staged tree)."""
    out.mkdir(parents=True, exist_ok=True)
    files = evaluation_files(ev, title)
    for name, data in files.items():
        atomic_write_bytes(out / name, data)
    return [out / name for name in files]


#: the shipped robust design's name in this section
ROBUST_LABEL = "robust GA (tune-pid --plants)"
#: perturbed replicas of the held-out evaluation (initial angles N(0, (1e-9 rad)^2), as the robustness section)
N_REPLICAS = 2


def shipped_report(result_path: Path) -> tuple[bytes, dict[str, Any]]:
    """``report.md`` of the shipped ``tune-pid --plants`` run, re-rendered from its ``result.json``.

    Its GA (about 15 minutes on 2 cores) is not rerun: the settings, gains, design and cost
    history are read back. What is cheap is recomputed: the design's outcome and cost on its
    own tuning plants (which must equal the recorded best cost: a ``RuntimeError`` if not),
    the Table 5.1 gains' baseline on the same plants, the nominal responses and the gap to
    the thesis. Returns the report's bytes and the recomputed numbers.
    """
    doc = read_json(result_path)
    fields = {f.name for f in dataclasses.fields(TunePIDConfig)}
    kwargs: dict[str, Any] = {
        k: tuple(v) if isinstance(v, list) else v for k, v in doc["config"].items() if k in fields
    }
    cfg = TunePIDConfig(**kwargs)
    lim = doc["design"].get("integrator_limit")
    design = {
        "friction_fraction": float(doc["design"]["friction_fraction"]),
        "integrator_limit": math.inf if lim is None else float(lim),
    }
    gains = {k: tuple(float(v) for v in doc["gains"][k]) for k in ("kp", "ki", "kd")}
    genes = np.array([*gains["kp"], *gains["ki"], *gains["kd"], *(design[n] for n in cfg.design_genes)])
    objective = RobustPIDObjective(cfg)
    fitness = float(objective(genes[None])[0])
    if not math.isclose(fitness, doc["fitness"], rel_tol=1e-9):
        raise RuntimeError(
            f"{result_path}: the design's cost on its tuning plants is {fitness!r}, result.json records "
            f"{doc['fitness']!r}"
        )
    robust = objective.summary(genes)
    timing = doc["timing"]
    result = TunePIDResult(
        config=cfg,
        gains=gains,  # type: ignore[arg-type]
        fitness=fitness,
        history_best=list(doc["history"]["best"]),
        history_mean=list(doc["history"]["mean"]),
        simulations=int(timing["simulations"]),
        ga_seconds=float(timing["ga_seconds"]),
        warmup_seconds=float(timing.get("kernel_load_seconds", 0.0)),
        best=None,  # type: ignore[arg-type]  # the report does not read the GA's last batch
        violation=0.0,
        design=design,
        robust=robust,
        threads=int(timing["workers"]),
        backend=timing.get("backend"),
    )
    return report(result)["report.md"], {"fitness": fitness, "robust": robust}


def build_robust_tuning(
    out: Path, shipped: Path, controllers: dict[str, Any], n_plants: int = 1000, note: str = ""
) -> dict:
    """Evaluate ``controllers`` and the shipped robust design(s) on the held-out plants; write the section.

    Every evaluation is repeated :data:`N_REPLICAS` times from initial angles perturbed by
    ``PERTURBATION`` rad (:func:`arm3dof.reports.robustness.perturbations`, one seed per
    replica), so that a figure that a last-digit change moves is shown with its range and a
    dagger, as in the robustness section. ``note`` (Markdown) goes under the introduction.
    """
    out.mkdir(parents=True, exist_ok=True)
    result_path = shipped / "result.json"
    if not result_path.exists():
        raise ValueError(f"section needs {result_path}: the shipped `tune-pid --plants` run")
    robust_doc = read_json(result_path)
    designs = {ROBUST_LABEL: pid_from_design(load_pid_design(result_path))}
    ablation_doc = read_json(shipped / "ablation.json") if (shipped / "ablation.json").exists() else None
    ctrls = {**designs, **controllers}

    evaluations = {name: evaluate_over_plants(c, n_plants, HELD_OUT_SEED) for name, c in ctrls.items()}
    replicas = [
        {
            name: evaluate_over_plants(
                c, n_plants, HELD_OUT_SEED, q0=perturbations(n_plants, PERTURBATION_SEED + 10 + k)
            )
            for name, c in ctrls.items()
        }
        for k in range(N_REPLICAS)
    ]
    results: dict[str, Any] = {
        "config": {"n_plants": n_plants, "held_out_seed": HELD_OUT_SEED, "mass_spread": 0.3, "friction_spread": 0.5},
        "held_out": {name: e.summary() for name, e in evaluations.items()},
        "nominal_step": {},
        "robust_result": {k: robust_doc[k] for k in ("gains", "design", "robust", "command") if k in robust_doc},
        "sensitivity": {
            "perturbation_rad": PERTURBATION,
            "replicas": N_REPLICAS,
            "seeds": [PERTURBATION_SEED + 10 + k for k in range(N_REPLICAS)],
            "held_out": {name: [r[name].summary() for r in replicas] for name in evaluations},
        },
    }

    def cell(name: str, *keys: str) -> str:
        def get(doc):
            for k in keys:
                doc = doc[k]
            return float(doc)

        text, _ = _cell([get(results["held_out"][name])] + [get(r) for r in results["sensitivity"]["held_out"][name]])
        return text

    def share(name: str) -> str:
        values = [100 * results["held_out"][name]["pass_rate"]] + [
            100 * r["pass_rate"] for r in results["sensitivity"]["held_out"][name]
        ]
        if max(values) - min(values) < 0.05:
            return f"{values[0]:.1f} %"
        return f"{values[0]:.1f} % [{min(values):.1f}, {max(values):.1f}]†"

    rows = []
    for name in evaluations:
        s = results["held_out"][name]
        nominal = ""
        sat = ""
        if isinstance(ctrls[name], PIDController) or name in designs:
            m = compute_metrics(run_experiment(ctrls[name], "step"))
            results["nominal_step"][name] = {"iae": m["iae"], "saturated_fraction": m["saturated_fraction"]}
            nominal, sat = fmt(m["iae"]), fmt(m["saturated_fraction"])
        rows.append(
            [
                name,
                share(name),
                cell(name, "iae", "median"),
                cell(name, "iae", "p95"),
                cell(name, "overshoot", "p95"),
                cell(name, "peak_torque", "max"),
                str(s["saturated_plants"]),
                str(s["diverged_plants"]),
                nominal,
                sat,
            ]
        )
    save_figure(
        cdf_figure(evaluations, f"{n_plants} held-out plants (seed {HELD_OUT_SEED}), disturbance on, 10 s"),
        out / "cdf.png",
    )
    ablation_rows = []
    if ablation_doc is not None:
        results["ablation"] = ablation_doc
        for entry in ablation_doc["runs"]:
            ablation_rows.append(
                [
                    entry["name"],
                    f"{100 * entry['held_out']['pass_rate']:.1f} %",
                    fmt(entry["held_out"]["iae"]["median"]),
                    fmt(entry["nominal_step"]["iae"]),
                    fmt(entry["nominal_step"]["saturated_fraction"]),
                    fmt(entry["design"]["friction_fraction"]),
                    fmt(entry["design"]["integrator_limit"]),
                ]
            )
    robust = robust_doc.get("robust", {})
    text = (
        "# Robust PID tuning (beyond the thesis)\n\n"
        "The thesis tuned PID on one plant; the robustness report shows such gains meet spec v1 on about a third "
        "of sampled plants. `tune-pid --plants N` scores every candidate on N plants from the same distribution "
        "(common random numbers: the same plants and noise for every candidate and generation), with optional "
        "design variables: the fraction of the nominal viscous friction the feedback linearization cancels, and "
        "the integrator clamp.\n\n"
        f"Shipped run: `{robust_doc.get('command', '?')}` ({robust.get('plants', '?')} tuning plants, "
        f"plant seed {robust.get('plant_seed', '?')}, objective {robust.get('objective', '?')}).\n\n"
        f"## Held-out plants: {n_plants}, seed {HELD_OUT_SEED} (never used in tuning)\n\n"
        "Link masses and payload pulse x U(0.7, 1.3), viscous and Coulomb friction x U(0.5, 1.5), pulse + noise on, "
        "10 s. 'nominal IAE' is the thesis step (5 s, no disturbance) on the nominal plant. Every evaluation is "
        f"repeated {N_REPLICAS} times from initial angles perturbed by N(0, ({PERTURBATION:g} rad)^2) (seeded); a "
        "figure marked † changes beyond rounding (0.001 + 1 %) under that perturbation, and the bracket gives the "
        f"range over the run and its {N_REPLICAS} replicas: only the bracket is a result. The counts of saturated "
        "and diverged plants are the unperturbed run's.\n\n"
        + note
        + md_table(
            [
                "controller",
                "meets spec v1",
                "IAE median",
                "IAE p95",
                "overshoot p95 [%]",
                "peak |tau| max [N m]",
                "saturated",
                "diverged",
                "nominal IAE",
                "nominal saturated",
            ],
            rows,
        )
        + "\n![Empirical CDFs](cdf.png)\n\n"
    )
    if ablation_doc is not None and ablation_rows:  # rows only from an ablation.json
        text += (
            "## Ablation: what each design variable contributes\n\n"
            f"{ablation_doc.get('note', '')}\n\n"
            + md_table(
                [
                    "design variables",
                    "held-out spec v1",
                    "held-out IAE median",
                    "nominal IAE",
                    "nominal saturated",
                    "friction fraction",
                    "integrator clamp",
                ],
                ablation_rows,
            )
            + "\n"
        )
    text += "Regenerate with `arm3dof report --only robust-tuning`.\n"
    atomic_write_text(out / "README.md", text)
    # the shipped run's own report.md, re-rendered from its result.json (check.EXTRA_FILES); a
    # design file without a run's record (settings, cost history) has no report to re-render
    if {"config", "history", "fitness", "timing", "versions"} <= robust_doc.keys():
        report, recomputed = shipped_report(result_path)
        results["shipped_recomputed"] = recomputed
        (out.parent / "robust-tuning").mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(out.parent / "robust-tuning" / "report.md", report)
    write_json(out / "results.json", results)
    return results
