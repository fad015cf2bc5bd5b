"""Which controller for the uncertain arm: every design on the same held-out plants and references.

The ``tournament`` section of ``arm3dof report`` (``reports/tournament/``). Every row of
:func:`arm3dof.reports.tournament_designs.rows` runs on plants drawn from
:data:`HELD_OUT_SEED`, which no tuner (plant seed 1) and no other report (robustness 2022,
robust-tuning 7) uses: the thesis step on all ``n_plants`` (1000), each other reference of
:func:`arm3dof.robust.references.reference_set` (the step x1.1, five random targets drawn
from :data:`REFERENCE_SEED`) on the first ``min(n_plants, N_EXTRA)`` of them; spec v1 and
spec v2 at the joint torques and at chi (:func:`arm3dof.robust.tournament.evaluate_designs`).
A plant passes "on all references" when it passes on each of them, so that rate is over the
plants that ran every reference. Every rate has its Clopper-Pearson interval; a row with
several seeds (RL training seeds, the robust tuners' GA seeds) gives the median, the range and the interquartile mean with its
bootstrap interval (:mod:`arm3dof.robust.stats`).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof._io import write_json
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.reports.tournament_common import DEFLECTION_GRID, IQM_SEED, RECOVERY_GRID, TARGET, aggregate
from arm3dof.reports.tournament_designs import rows
from arm3dof.reports.tournament_text import write_text
from arm3dof.robust import draw_plants
from arm3dof.robust.plants import PlantSample
from arm3dof.robust.references import reference_set
from arm3dof.robust.stats import pass_rate_interval
from arm3dof.robust.tournament import POINTS, STEP_FLOOR, Outcome, evaluate_designs, spec_v2_pass

__all__ = [
    "FIELDS",
    "HELD_OUT_SEED",
    "N_EXTRA",
    "OUTCOMES",
    "REFERENCE_SEED",
    "SPECS",
    "SPOT_SEED",
    "build_tournament",
    "read_outcomes",
    "spot_check",
    "spot_plants",
]

HELD_OUT_SEED = 2026  #: the held-out plants' seed (no tuner, no training run and no other report uses it)
REFERENCE_SEED = 2026  #: the random targets' seed (its own generator, :func:`reference_set`)
N_EXTRA = 200  #: plants per reference other than the thesis step
SPECS = ("v1", "tracking", "rejection", "v2")  #: the verdicts of every pass rate, in report order
OUTCOMES = "outcomes.npz"  #: the per-plant outcomes of every design, reference and injection point
#: the per-plant arrays of :func:`arm3dof.robust.tournament.run_tournament_chunk` kept in :data:`OUTCOMES`
FIELDS = ("v1", "iae", "peak_torque", "saturated", "tracking", "rejection_rest", "deflection", "recovery")
SPOT_SEED = 20261  #: which plants a spot check re-runs (its own generator)


def _key(i: int, j: int, at: str, field: str) -> str:
    return f"d{i}_r{j}_{at}_{field}"


def write_outcomes(path: Path, outcomes: dict[str, Outcome], names: list[str]) -> None:
    """Write every design's per-plant arrays: compiled float64 and bool results, compared exactly by a check."""
    arrays: dict[str, Any] = {"designs": np.array(list(outcomes)), "references": np.array(names)}
    for i, o in enumerate(outcomes.values()):
        for j, r in enumerate(names):
            for at in POINTS:
                for f in FIELDS:
                    arrays[_key(i, j, at, f)] = np.asarray(o.runs[(r, at)][f])
    with open(path, "wb") as fh:  # a staging folder: the section is swapped in whole later
        np.savez_compressed(fh, **arrays)


def _with_verdicts(part: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    tracking, rejection = spec_v2_pass(part)
    return {**part, "rejection": rejection, "v2": tracking & rejection}


def read_outcomes(
    path: Path, designs: list[str], names: list[str], counts: list[int], every: bool = True
) -> dict[str, Outcome]:
    """Read :data:`OUTCOMES` as :func:`evaluate_designs` returns it; ValueError naming the file if it does not fit.

    The file is data (``allow_pickle=False``): its references and array lengths must be those
    of this section's configuration, and its designs ``designs`` (``every``: exactly those,
    in that order; else at least those).
    """
    where = str(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            data = {k: f[k] for k in f.files}
    except (OSError, ValueError, KeyError) as exc:
        raise ValueError(f"{where}: cannot read the tournament's outcomes ({exc})") from exc
    stored = [str(d) for d in data.get("designs", [])]
    fits = stored == designs if every else set(designs) <= set(stored)
    if not fits or [str(r) for r in data.get("references", [])] != names:
        raise ValueError(f"{where}: its designs or references are not this section's (regenerate the section)")
    out = {}
    for d in designs:
        i = stored.index(d)
        runs = {}
        for j, (r, k) in enumerate(zip(names, counts)):
            for at in POINTS:
                part = {}
                for f in FIELDS:
                    a = data.get(_key(i, j, at, f))
                    if a is None or a.shape != (k,) or a.dtype.kind not in "bf":
                        raise ValueError(f"{where}: {_key(i, j, at, f)} is missing or not {k} numbers")
                    part[f] = a
                runs[(r, at)] = _with_verdicts(part)
        out[d] = Outcome(d, runs)
    return out


def spot_plants(n_plants: int, k: int) -> np.ndarray:
    """Pick the ``k`` plants (sorted indices) a spot check re-runs: seeded, among those that ran every reference."""
    n_all = min(n_plants, N_EXTRA)
    return np.sort(np.random.default_rng(SPOT_SEED).choice(n_all, size=min(k, n_all), replace=False))


def spot_check(
    committed: dict[str, Outcome], designs: dict[str, Any], sample: Any, refs: list, k: int
) -> tuple[list[str], list[int]]:
    """Re-run ``k`` seeded plants of every reference and compare them bit for bit with ``committed``.

    The plants are drawn from :data:`SPOT_SEED` among those that ran every reference; each
    re-run's per-plant arrays must equal the committed ones at those plants exactly (a run's
    result does not depend on its batch). Returns the differences and the plants re-run.
    """
    idx = spot_plants(len(sample.plants), k)
    sub = PlantSample([sample.plants[i] for i in idx], sample.tables[idx], sample.draws[idx])
    again = evaluate_designs(designs, sub, refs, [idx.size] * len(refs))
    diffs = []
    for d, o in again.items():
        for (r, at), part in o.runs.items():
            for f in FIELDS:
                new, old = np.asarray(part[f]), np.asarray(committed[d].runs[(r, at)][f])[idx]
                if new.dtype != old.dtype or new.tobytes() != old.tobytes():
                    bad = [int(p) for p, a, b in zip(idx, new, old) if a.tobytes() != b.tobytes()]
                    diffs.append(
                        f"tournament/{OUTCOMES}: {d} / {r} / {at} / {f}: plants {bad} re-run differ from the committed"
                    )
    return diffs, [int(i) for i in idx]


def _rate(b: np.ndarray) -> dict[str, Any]:
    k, n = int(np.sum(b)), int(np.size(b))
    lo, hi = pass_rate_interval(k, n)
    return {"passed": k, "n": n, "rate": k / n, "ci": [lo, hi]}


def _all(o: Outcome, refs: list[str], at: str, key: str, n: int) -> np.ndarray:
    out = np.ones(n, dtype=bool)
    for r in refs:
        out &= np.asarray(o.runs[(r, at)][key][:n], dtype=bool)
    return out


def _summary(o: Outcome, refs: list[str], n_all: int) -> dict[str, Any]:
    """Summarise one design's rates.

    Per reference, on all references (the first n_all plants), the sensitivity curves, and the
    share of spec v1 failures that commanded beyond the torque limit.
    """
    doc: dict[str, Any] = {"per_reference": {}, "all_references": {}, "sensitivity": {}, "failures_saturating": {}}
    for r in refs:
        doc["per_reference"][r] = {at: {s: _rate(o.runs[(r, at)][s]) for s in SPECS} for at in POINTS}
        doc["failures_saturating"][r] = {}
        for at in POINTS:
            run = o.runs[(r, at)]
            fail = ~np.asarray(run["v1"], dtype=bool)
            doc["failures_saturating"][r][at] = [int(np.sum(fail & (run["saturated"] > 0))), int(np.sum(fail))]
    for at in POINTS:
        doc["all_references"][at] = {s: _rate(_all(o, refs, at, s, n_all)) for s in SPECS}
        curves = {}
        for name, grid, kw in (
            ("recovery", RECOVERY_GRID, "recovery_max"),
            ("deflection", DEFLECTION_GRID, "deflection_max"),
        ):
            rates = []
            for x in grid:
                ok = np.ones(n_all, dtype=bool)
                for r in refs:
                    part = {k: v[:n_all] for k, v in o.runs[(r, at)].items()}
                    tracking, rejection = spec_v2_pass(part, **{kw: x})
                    ok &= tracking & rejection
                rates.append(float(np.mean(ok)))
            curves[name] = rates
        doc["sensitivity"][at] = curves
    thesis = o.runs[(refs[0], "torque")]
    doc["held_out_peak_torque"] = {
        "p95": float(np.percentile(thesis["peak_torque"], 95)),
        "max": float(np.max(thesis["peak_torque"])),
    }
    return doc


def _nominal(ctrl: Any, larger: tuple[float, float, float]) -> dict[str, float]:
    """Run the nominal plant without disturbance.

    Returns the thesis step, ramp and sine IAE, and the peak commanded |tau| on the step and on
    the step x1.1.
    """
    step = run_experiment(ctrl, "step")
    big = run_experiment(ctrl, "custom", target=larger)
    return {
        "iae": compute_metrics(step)["iae"],
        "ramp_iae": compute_metrics(run_experiment(ctrl, "ramp"))["iae"],
        "sine_iae": compute_metrics(run_experiment(ctrl, "sine"))["iae"],
        "peak_command": float(np.max(np.abs(step.tau_command))),
        "peak_command_larger_step": float(np.max(np.abs(big.tau_command))),
    }


def build_tournament(out: Path, ctx: dict, n_plants: int = 1000) -> dict[str, Any]:
    """Evaluate every row and ablation, write ``README.md``, ``results.json`` and the figures into ``out``."""
    t0 = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    table = rows(ctx)
    refs = reference_set(REFERENCE_SEED)
    names = [r.name for r in refs]
    n_extra = min(n_plants, N_EXTRA)
    counts = [n_plants] + [n_extra] * (len(refs) - 1)
    designs: dict[str, Any] = {}
    for row in table:
        for m, c in row.members.items():
            designs[f"{row.label} [{m}]"] = c
        for a, c in row.ablations.items():
            if not isinstance(c, str):
                designs[f"{row.label} | {a}"] = c
    sample = draw_plants(n_plants, HELD_OUT_SEED)
    t1 = time.perf_counter()
    spot = ctx.get("spot")
    if spot is None:
        outcomes = evaluate_designs(designs, sample, refs, counts)
    else:  # the committed outcomes, checked on a seeded few plants; the text is rebuilt from them in full
        outcomes = read_outcomes(ctx["committed"] / "tournament" / OUTCOMES, list(designs), names, counts)
        diffs, _ = spot_check(outcomes, designs, sample, refs, int(spot))
        ctx.setdefault("diffs", []).extend(diffs)
    seconds_eval = time.perf_counter() - t1
    write_outcomes(out / OUTCOMES, outcomes, names)
    larger = refs[1].target
    summaries = {
        k: {**_summary(o, names, n_extra), "nominal": _nominal(designs[k], larger)} for k, o in outcomes.items()
    }
    results: dict[str, Any] = {
        "config": {
            "held_out_seed": HELD_OUT_SEED,
            "reference_seed": REFERENCE_SEED,
            "plants": {r: k for r, k in zip(names, counts)},
            "plants_on_all_references": n_extra,
            "references": {r.name: list(r.target) for r in refs},
            "step_floor_rad": STEP_FLOOR,
            "recovery_grid": list(RECOVERY_GRID),
            "deflection_grid": list(DEFLECTION_GRID),
            "iqm_seed": IQM_SEED,
            "target": TARGET,
        },
        "rows": {},
        "ablations": {},
    }
    for row in table:
        members = {m: summaries[f"{row.label} [{m}]"] for m in row.members}
        entry: dict[str, Any] = {
            "kind": row.kind,
            "source": row.source,
            "note": row.note,
            "missing": row.missing,
            "cost": row.cost,
            "members": members,
        }
        if len(members) > 1:
            entry["across_seeds"] = {
                f"{scope}/{at}/{s}": aggregate(members, (scope, at, s, "rate"))
                for scope in ("all_references",)
                for at in POINTS
                for s in SPECS
            }
        results["rows"][row.label] = entry
        for a, c in row.ablations.items():
            key = f"{row.label} | {a}"
            results["ablations"][key] = {"refused": c} if isinstance(c, str) else summaries[key]
    write_text(out, table, results, names, counts)
    results["timing"] = {"evaluation_seconds": seconds_eval, "section_seconds": time.perf_counter() - t0}
    write_json(out / "results.json", results)
    return results
