"""The tournament's rows: every design, where it comes from, what it cost, and its ablations.

A row is one design (the thesis's MPC at omega0 = 7.5 and its PIDGA gains, the edge MPC of
``tune-mpc``, the constrained MPC's defaults, the nominal and robust PID of ``tune-pid``, the
robust MPC and cmpc of ``tune-mpc --plants`` and the RL policies), each read from the file its
tuner or trainer wrote. A design whose file is not there is listed with the reason and never
made up. An RL row holds one policy per training seed; every other row one design.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arm3dof._io import read_json
from arm3dof.agents.policy import load_policy
from arm3dof.control import ConstrainedMPC, MPCController, PIDController, load_pid_design, pid_from_design
from arm3dof.reports.inputs import DEFAULT_OUT, _ga_result, _mpc_result
from arm3dof.tuning import mpc as tuning_mpc

__all__ = ["RL_ROWS", "Row", "rows"]

#: the RL rows: label -> (policy folder pattern under reports/rl/tournament/, seeds)
RL_ROWS = {
    "RL nominal (PPO)": ("ppo_nominal_seed{}", (0, 1, 2)),
    "RL randomized (PPO)": ("ppo_plants_seed{}", (0, 1, 2)),
    "RL randomized (SAC)": ("sac_plants_seed{}", (0,)),
}
#: the shipped policy that stands in for "RL nominal" while the tournament's policies are not trained
RL_FALLBACK = "ppo_fl"
#: the robust tuners' results (``tune-mpc --plants``, ``tune-mpc --controller cmpc --plants``)
ROBUST_PID = "robust-tuning-pid-budget/result.json"
ROBUST_MPC = "robust-tuning-mpc/result.json"
ROBUST_CMPC = "robust-tuning-cmpc/result.json"
#: the robust tuners' further GA seeds: the shipped run's command with ``--seed N`` (the same tuning
#: plants and budget), under reports/robust-tuning-seeds/; the shipped run is seed 0
GA_SEEDS = (1, 2)
SEED_RUN = "robust-tuning-seeds/{tuner}-seed{seed}/result.json"


@dataclass
class Row:
    """One design of the table: its controllers (one per seed), cost and ablations."""

    label: str
    kind: str  #: "mpc", "pid", "cmpc" or "rl"
    members: dict[str, Any] = field(default_factory=dict)  #: seed label -> controller
    cost: dict[str, Any] = field(default_factory=dict)  #: {"text", "simulations", "seconds"}
    source: str = ""
    note: str = ""
    missing: str = ""  #: why the design is absent (empty: present)
    ablations: dict[str, Any] = field(default_factory=dict)  #: ablation name -> controller

    @property
    def tuned(self) -> bool:
        """Tell whether the row is a tuned design (it has ablations)."""
        return bool(self.ablations)


def _shipped(ctx: dict, rel: str) -> Path:
    path = ctx["committed"] / rel
    return path if path.exists() else DEFAULT_OUT / rel


def _timing(doc: dict) -> dict[str, Any]:
    t = doc.get("timing")
    if not isinstance(t, dict):
        t = {}
    seconds = next((t[k] for k in ("ga_seconds", "tune_seconds", "total_seconds", "seconds") if k in t), None)
    sims = t.get("simulations")
    return {"simulations": sims, "seconds": seconds}


def _cost_text(cost: dict[str, Any], what: str) -> str:
    parts = [what]
    if cost.get("simulations") is not None:
        parts.append(f"{int(cost['simulations'])} simulations")
    if cost.get("seconds") is not None:
        parts.append(f"{float(cost['seconds']):.0f} s")
    return ", ".join(parts)


def _seed_runs(shipped: Path, tuner: str) -> dict[int, Path]:
    """Find the further GA seeds' ``result.json`` of ``tuner`` beside the shipped run ``shipped``, by seed.

    They are read from the reports folder that holds the shipped run (seed 0), never mixed
    with another folder's.
    """
    root = shipped.parents[1]
    paths = {s: root / SEED_RUN.format(tuner=tuner, seed=s) for s in GA_SEEDS}
    return {s: p for s, p in paths.items() if p.exists()}


def _with_seeds(row: Row, runs: dict[int, Path], load: Callable[[Path], Any], plants: Any) -> Row:
    """Make ``row`` (the shipped run, seed 0) a row of several GA seeds: a member per seed, costs summed.

    ``runs`` maps a further seed to its ``result.json``; ``load`` makes its controller;
    ``plants`` is the tuning plant count, for the cost's text. The ablations stay those of
    seed 0, the shipped design.
    """
    if not runs:
        return row
    row.members = {"seed 0": row.members[""]}
    costs = [row.cost]
    for seed, path in sorted(runs.items()):
        row.members[f"seed {seed}"] = load(path)
        costs.append(_timing(read_json(path)))
    total: dict[str, Any] = {}
    for key in ("simulations", "seconds"):
        values = [c.get(key) for c in costs]
        total[key] = None if None in values else sum(values)
    row.cost = {**total, "text": _cost_text(total, f"{len(costs)} GA seeds x {plants} tuning plants, in all")}
    row.source += (
        f" (seed 0) + reports/{SEED_RUN.format(tuner=row.kind, seed='N')} (seeds {', '.join(map(str, sorted(runs)))})"
    )
    return row


def _pid_rows(ctx: dict) -> list[Row]:
    out = [
        Row(
            "PIDGA (Table 5.1)",
            "pid",
            {"": PIDController()},
            {"text": "the thesis's GA (cost not stated)"},
            source="thesis Table 5.1",
        )
    ]
    # the committed run, not one regenerated beside this section: its gains are the same bits, but its
    # wall time (the row's cost) is not, and a check regenerating tune-pid too would see it differ
    ga = _ga_result({"committed": ctx["committed"]})
    cost = _timing(ga)
    out.append(
        Row(
            "nominal PID (tune-pid)",
            "pid",
            {"": pid_from_design(dict(ga["gains"]))},
            {**cost, "text": _cost_text(cost, "tune-pid defaults, nominal plant")},
            source="reports/tune-pid/result.json",
            note="our GA's nominal gains (the thesis's Table 5.1 gains are their own row)",
        )
    )
    out.append(_robust_pid(ctx, ROBUST_PID, "robust PID (tune-pid --plants)", with_ga_ablations=False, with_seeds=True))
    out.append(
        _robust_pid(
            ctx, "robust-tuning/result.json", "robust PID, full budget", with_ga_ablations=True, with_seeds=False
        )
    )
    return out


def _robust_pid(ctx: dict, rel: str, label: str, *, with_ga_ablations: bool, with_seeds: bool) -> Row:
    """Build a ``tune-pid --plants`` design's row with its ablations (and its GA seeds); absent: the reason."""
    path = _shipped(ctx, rel)
    if not path.exists():
        return Row(label, "pid", missing=f"not yet tuned (file missing: reports/{rel})")
    doc = read_json(path)
    design = load_pid_design(path)
    cost = _timing(doc)
    row = Row(
        label,
        "pid",
        {"": pid_from_design(design)},
        {**cost, "text": _cost_text(cost, f"{doc['robust']['plants']} tuning plants")},
        source=f"reports/{rel}",
    )
    if with_seeds:
        row = _with_seeds(
            row, _seed_runs(path, "pid"), lambda p: pid_from_design(load_pid_design(p)), doc["robust"]["plants"]
        )
    row.ablations["friction fraction 1 (full cancellation)"] = pid_from_design({**design, "friction_fraction": 1.0})
    row.ablations["no integrator clamp"] = pid_from_design({**design, "integrator_limit": math.inf})
    ablation = path.parent / "ablation.json"
    if with_ga_ablations and ablation.exists():  # tools/robust_ablation.py's GA runs: thesis vs wide bounds
        runs = {r["name"]: r for r in read_json(ablation)["runs"]}
        for name, ablation_label in (
            ("+ integrator clamp", "narrow (thesis) gain bounds, small GA"),
            ("+ wider gain bounds", "widened gain bounds, small GA"),
        ):
            if name in runs:
                r = runs[name]
                lim = r["design"]["integrator_limit"]
                d = {**r["gains"], "friction_fraction": r["design"]["friction_fraction"]}
                d["integrator_limit"] = math.inf if lim is None else lim
                row.ablations[ablation_label] = pid_from_design(d)
    return row


def _tuned_mpc(ctx: dict, rel: str, label: str, kind: str) -> Row:
    """Build a ``tune-mpc --plants`` design through its loader, with its ablations; absent: the reason."""
    path = _shipped(ctx, rel)
    if not path.exists():
        return Row(label, kind, missing=f"not yet tuned (file missing: reports/{rel})")
    load = getattr(tuning_mpc, "controller_from_design", None)
    if load is None:
        return Row(label, kind, missing=f"reports/{rel} is there but arm3dof.tuning.mpc.controller_from_design is not")
    doc = read_json(path)
    cost = _timing(doc)
    plants = (doc.get("robust") or {}).get("plants", "?")
    row = Row(
        label,
        kind,
        {"": load(doc)},
        {**cost, "text": _cost_text(cost, f"{plants} tuning plants")},
        source=f"reports/{rel}",
    )
    row = _with_seeds(row, _seed_runs(path, kind), lambda p: load(read_json(p)), plants)
    changes = {"friction fraction 1 (full cancellation)": {"friction_fraction": 1.0}}
    if kind == "cmpc":
        changes["observer gain 0"] = {"observer_gain": 0.0}
    for name, change in changes.items():
        variant = copy.deepcopy(doc)
        variant["design"].update(change)
        try:
            row.ablations[name] = load(variant)
        except ValueError as exc:  # an ablation the loader refuses is reported, not hidden
            row.ablations[name] = f"refused by the loader: {exc}"
    return row


def _rl_rows(ctx: dict) -> list[Row]:
    out = []
    for label, (pattern, seeds) in RL_ROWS.items():
        row = Row(label, "rl", source="reports/rl/tournament/")
        seconds, episodes = [], []
        for seed in seeds:
            sub = pattern.format(seed)
            path = _shipped(ctx, f"rl/tournament/{sub}")
            if (path / "policy.npz").exists():
                row.members[f"seed {seed}"] = load_policy(path)
                if (path / "training.json").exists():
                    t = read_json(path / "training.json")
                    seconds.append(float(t["wall_seconds"]))
                    episodes.append(int(t.get("episodes", 0)))
        if not row.members and label == "RL nominal (PPO)":
            path = _shipped(ctx, f"rl/{RL_FALLBACK}")
            row.members["seed 0"] = load_policy(path)
            t = read_json(path / "training.json")
            seconds, episodes = [float(t["wall_seconds"])], [int(t.get("episodes", 0))]
            row.source = f"reports/rl/{RL_FALLBACK}"
            row.note = (
                f"fallback: the tournament's nominal policies (rl/tournament/{pattern.format('N')}) are not trained "
                f"yet, so this row is the shipped `{RL_FALLBACK}` (one seed, PPO via feedback linearization, 5 s "
                "episodes on the nominal plant that never see the payload pulse)"
            )
        if not row.members:
            row.missing = f"not yet trained (policies missing: reports/rl/tournament/{pattern.format('N')})"
        else:
            row.cost = {
                "simulations": sum(episodes),
                "seconds": sum(seconds),
                "text": f"{len(seconds)} training run(s): {sum(episodes)} episodes, {sum(seconds):.0f} s",
            }
        out.append(row)
    return out


def rows(ctx: dict) -> list[Row]:
    """Every row of the table, in its order (absent designs included, with the reason)."""
    out = [Row("MPC 7.5 (thesis)", "mpc", {"": MPCController(7.5, 0.74)}, {"text": "hand-set (thesis)"})]
    mpc = _mpc_result(ctx)
    if mpc and mpc.get("omega0"):
        out.append(
            Row(
                f"edge MPC (omega0 = {mpc['omega0']:.3f})",
                "mpc",
                {"": MPCController(float(mpc["omega0"]), 0.74)},
                {"text": f"tune-mpc: {len(mpc['sweep'])}-point sweep + bracketing search (count not recorded)"},
                source="reports/tune-mpc/result.json",
            )
        )
    else:
        out.append(Row("edge MPC", "mpc", missing="tune-mpc found no edge or its result is missing"))
    out.append(_tuned_mpc(ctx, ROBUST_MPC, "robust MPC (tune-mpc --plants)", "mpc"))
    out.append(Row("cmpc (defaults)", "cmpc", {"": ConstrainedMPC()}, {"text": "hand-set defaults"}))
    out.append(_tuned_mpc(ctx, ROBUST_CMPC, "robust cmpc (tune-mpc --controller cmpc --plants)", "cmpc"))
    pid = _pid_rows(ctx)
    out.insert(1, pid[0])
    out += pid[1:]
    out += _rl_rows(ctx)
    return out
