"""The tournament's ``README.md``: the tables, the sensitivity and ablation tables, and the computed answer.

Every number in it is read from the section's results (:func:`arm3dof.reports.tournament.build_tournament`);
the sentences that compare designs are computed from them, none is written by hand.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from arm3dof._io import atomic_write_text
from arm3dof.reports.common import fmt, md_table, plt_agg, save_figure
from arm3dof.reports.spec_v2 import joint_pulse_response
from arm3dof.reports.tournament_common import (
    DEFLECTION_GRID,
    DEFLECTION_TABLE,
    RECOVERY_GRID,
    RECOVERY_TABLE,
    TARGET,
    headline,
    lookup,
    num_cell,
    pct,
    rate_cell,
)
from arm3dof.reports.tournament_designs import Row
from arm3dof.robust.plants import SPEC_TEXT
from arm3dof.robust.spec_v2 import SPEC_V2_TEXT
from arm3dof.robust.stats import pass_rate_interval
from arm3dof.robust.tournament import POINTS

__all__ = ["figures", "write_text"]

_SCOPE_HEAD = [
    "spec v1, torque",
    "spec v1, chi",
    "v2 tracking, torque",
    "v2 rejection, torque",
    "v2 tracking, chi",
    "v2 rejection, chi",
]
_SCOPE_PATHS = [
    ("torque", "v1"),
    ("chi", "v1"),
    ("torque", "tracking"),
    ("torque", "rejection"),
    ("chi", "tracking"),
    ("chi", "rejection"),
]


def _main_rows(table: list[Row], results: dict) -> list[list[str]]:
    out = []
    for row in table:
        e = results["rows"][row.label]
        if row.missing:
            out.append([row.label, row.missing] + ["-"] * (len(_SCOPE_HEAD) + 4))
            continue
        m = e["members"]
        out.append(
            [
                row.label,
                num_cell(m, ("nominal", "iae")),
                num_cell(m, ("nominal", "ramp_iae")),
                num_cell(m, ("nominal", "sine_iae")),
                f"{num_cell(m, ('nominal', 'peak_command'))} / {num_cell(m, ('nominal', 'peak_command_larger_step'))}",
                *(rate_cell(m, ("all_references", at, s)) for at, s in _SCOPE_PATHS),
                e["cost"].get("text", "-"),
            ]
        )
    return out


def _scope_rows(table: list[Row], results: dict, scope: tuple) -> list[list[str]]:
    out = []
    for row in table:
        if row.missing:
            continue
        m = results["rows"][row.label]["members"]
        out.append([row.label, *(rate_cell(m, (*scope, at, s)) for at, s in [*_SCOPE_PATHS, ("chi", "v2")])])
    return out


def _per_reference_rows(table: list[Row], results: dict, names: list[str]) -> list[list[str]]:
    out = []
    for row in table:
        if row.missing:
            continue
        m = results["rows"][row.label]["members"]
        cells = []
        for r in names:
            t = np.median([x["per_reference"][r]["torque"]["v1"]["rate"] for x in m.values()])
            c = np.median([x["per_reference"][r]["chi"]["v1"]["rate"] for x in m.values()])
            cells.append(f"{pct(t)} / {pct(c)}")
        out.append([row.label, *cells])
    return out


def _curve_rows(table: list[Row], results: dict, curve: str, grid: tuple, shown: tuple) -> list[list[str]]:
    out = []
    for row in table:
        if row.missing:
            continue
        m = results["rows"][row.label]["members"]
        cells = []
        for x in shown:
            i = grid.index(x)
            t = np.median([s["sensitivity"]["torque"][curve][i] for s in m.values()])
            c = np.median([s["sensitivity"]["chi"][curve][i] for s in m.values()])
            cells.append(f"{pct(t)} / {pct(c)}")
        out.append([row.label, *cells])
    return out


def _ablation_rows(table: list[Row], results: dict) -> list[list[str]]:
    out = []
    for row in table:
        if row.missing or not row.ablations:
            continue
        base = results["rows"][row.label]["members"]
        if "seed 0" in base:  # the ablations are of the shipped design, seed 0: so is the row they are compared with
            base = {"seed 0": base["seed 0"]}
        variants = [("as tuned" if len(results["rows"][row.label]["members"]) == 1 else "as tuned (seed 0)", base)] + [
            (a, {"": results["ablations"][f"{row.label} | {a}"]}) for a in row.ablations
        ]
        for name, m in variants:
            doc = next(iter(m.values()))
            if "refused" in doc:
                out.append([row.label, name, doc["refused"], "-", "-", "-", "-"])
                continue
            out.append(
                [
                    row.label,
                    name,
                    rate_cell(m, ("all_references", "torque", "v1")),
                    rate_cell(m, ("all_references", "chi", "v1")),
                    rate_cell(m, ("all_references", "chi", "v2")),
                    rate_cell(m, ("per_reference", "thesis step", "torque", "v1")),
                    fmt(doc["nominal"]["iae"]),
                ]
            )
    return out


def _answer(table: list[Row], results: dict, names: list[str], n_all: int) -> str:  # noqa: C901  one paragraph in reading order
    """Write the computed paragraph.

    It names the best design per criterion, where no design meets a spec and why, and whether
    the acceptance target is reached.
    """
    present = [r for r in table if not r.missing]
    lines = []

    # every design on its own: a row of several seeds gives one design per seed, with its own exact interval
    singles = [
        (row, f"{row.label} [{key}]" if len(members) > 1 else row.label, m)
        for row in present
        for members in (results["rows"][row.label]["members"],)
        for key, m in members.items()
    ]

    def best(path: tuple) -> tuple[str, dict]:
        """Pick the design with the highest exact lower bound at ``path`` (ties: the higher rate, then table order)."""
        rates = [(lookup(m, path), -i, label) for i, (_, label, m) in enumerate(singles)]
        r, _, label = max(rates, key=lambda x: (x[0]["ci"][0], x[0]["rate"], x[1]))
        return label, r

    for at in ("torque", "chi"):
        for spec, what in (("v1", "spec v1"), ("v2", "spec v2 (both parts)")):
            label, top = best(("all_references", at, spec))
            lines.append(
                f"- {what} at {at}, on all references: the highest lower bound is {label}'s, {pct(top['rate'])} % "
                f"[{pct(top['ci'][0])}, {pct(top['ci'][1])}]."
            )
    # where no design meets spec v1 (95 % of plants) on a reference, and how many failures saturated
    for at in ("torque", "chi"):
        for r in names:
            rates = {
                row.label: float(
                    np.median(
                        [
                            m["per_reference"][r][at]["v1"]["rate"]
                            for m in results["rows"][row.label]["members"].values()
                        ]
                    )
                )
                for row in present
            }
            if max(rates.values()) >= 0.95:
                continue
            sat = [
                results["rows"][row.label]["members"][k]["failures_saturating"][r][at]
                for row in present
                for k in results["rows"][row.label]["members"]
            ]
            s, f = sum(x[0] for x in sat), sum(x[1] for x in sat)
            lines.append(
                f"- No design passes spec v1 on {r!r} at {at} on 95 % of the plants (best "
                f"{max(rates, key=rates.__getitem__)}, {pct(max(rates.values()))} %); of all designs' failing plants there, "
                f"{s} of {f} commanded more than 40 N m at some sample, which spec v1 fails."
            )
    # where no design reaches 95 % on all references, with the physics of the injection point
    for at in ("torque", "chi"):
        for spec, what in (("tracking", "spec v2's tracking"), ("rejection", "spec v2's rejection")):
            label, top = best(("all_references", at, spec))
            v = top["rate"]
            if v >= 0.95:
                continue
            line = (
                f"- No design passes {what} at {at} on 95 % of the plants on all references (best {label}, {pct(v)} %)"
            )
            if spec == "rejection" and at == "torque":
                a = joint_pulse_response()["accel_from_torque"]
                line += (
                    ": an 8 N m pulse at the joints accelerates the arm, at the thesis target, by M^-1 (8, 8, 8) = "
                    f"({', '.join(fmt(x) for x in a)}) rad/s^2, against 8 rad/s^2 per joint at chi; the light wrist is "
                    "thrown past the 0.2 rad deflection bound unless the loop is stiff or the plan anticipates it"
                )
            lines.append(line + ".")
    edge = [
        (
            row.label,
            float(
                np.median(
                    [m["nominal"]["peak_command_larger_step"] for m in results["rows"][row.label]["members"].values()]
                )
            ),
        )
        for row in present
        if row.kind in ("mpc", "pid")
    ]
    over = [f"{label} {fmt(p)} N m" for label, p in edge if p > 40.0]
    if over:
        lines.append(
            "- Why the larger step fails the designs at the torque edge: the analytic laws (MPC, and PID under "
            "feedback linearization) have no online torque constraint, and their commanded torque grows with the "
            "step. On the nominal arm, with no disturbance, the step x1.1 commands a peak |tau| of "
            f"{', '.join(over)}: beyond the 40 N m limit before any plant error or pulse, which spec v1 fails. The "
            "constrained MPC plans its torques within the limit."
        )
    # the acceptance target
    # judged design by design: each GA seed of a row is a design of its own (its exact interval, not
    # the seeds' spread, is what a user shipping those gains gets)
    verdicts = []
    thesis_only = []
    for row, label, x in singles:
        if row.kind == "rl":
            continue
        iae = float(x["nominal"]["iae"])
        lo = x["all_references"]["torque"]["v1"]["ci"][0]
        v2 = x["all_references"]["chi"]["v2"]["rate"]
        ok = lo >= TARGET["v1_lower_bound"] and v2 >= TARGET["v2_chi"] and iae <= TARGET["nominal_iae"]
        verdicts.append((label, ok, lo, v2, iae))
        lo = x["per_reference"][names[0]]["torque"]["v1"]["ci"][0]
        v2 = x["per_reference"][names[0]]["chi"]["v2"]["rate"]
        if lo >= TARGET["v1_lower_bound"] and v2 >= TARGET["v2_chi"] and iae <= TARGET["nominal_iae"]:
            thesis_only.append(label)
    reached = [v for v in verdicts if v[1]]
    ceiling = pass_rate_interval(n_all, n_all)[0]
    text = (
        "## Which controller for the uncertain arm\n\n"
        "Computed from the tables above (rates on all references are over the "
        f"{n_all} plants that ran every reference):\n\n" + "\n".join(lines) + "\n\n"
        f"**Target** (issue 30's acceptance): a non-RL design whose spec v1 95 % lower bound on all references is "
        f">= {pct(TARGET['v1_lower_bound'])} % (at the torque, spec v1's own injection point), whose spec v2 (both "
        f"parts, at chi, all references) passes >= {pct(TARGET['v2_chi'])} %, and whose nominal IAE is <= "
        f"{fmt(TARGET['nominal_iae'])}. "
    )
    if reached:
        text += "**Reached** by " + ", ".join(v[0] for v in reached) + ".\n\n"
    else:
        text += "**Not reached** by any design.\n\n"
    text += md_table(
        [
            "design",
            "spec v1 lower bound, torque, all references",
            "spec v2 at chi, all references",
            "nominal IAE",
            "meets the target",
        ],
        [
            [label, f"{pct(lo)} %", f"{pct(v2)} %", fmt(iae), "yes" if ok else "no"]
            for label, ok, lo, v2, iae in verdicts
        ],
    )
    each = {
        "spec v1 lower bound": [v[0] for v in verdicts if v[2] >= TARGET["v1_lower_bound"]],
        "spec v2 at chi": [v[0] for v in verdicts if v[3] >= TARGET["v2_chi"]],
        "nominal IAE": [v[0] for v in verdicts if v[4] <= TARGET["nominal_iae"]],
    }
    text += "\nCriterion by criterion: " + "; ".join(
        f"{k}: {', '.join(v) if v else 'no design'}" for k, v in each.items()
    )
    text += (
        f". On the thesis step alone ({counts0(results)} plants, the same three criteria): "
        + (("reached by " + ", ".join(thesis_only)) if thesis_only else "not reached by any design")
        + ".\n"
    )
    text += (
        f"\nWith {n_all} plants on every reference the exact lower bound cannot exceed {pct(ceiling)} % even when "
        f"all pass; a {pct(TARGET['v1_lower_bound'])} % bound needs at least "
        f"{_needed(TARGET['v1_lower_bound'])} plants on every reference with none failing.\n"
    )
    return text


def counts0(results: dict) -> int:
    """Return the thesis step's plant count."""
    return int(results["config"]["plants"]["thesis step"])


def _needed(bound: float) -> int:
    n = 1
    while pass_rate_interval(n, n)[0] < bound:
        n *= 2
    lo, hi = n // 2, n
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if pass_rate_interval(mid, mid)[0] < bound else (lo, mid)
    return hi


def write_text(out: Path, table: list[Row], results: dict[str, Any], names: list[str], counts: list[int]) -> None:
    """``README.md`` and the figures of the section (``results`` as :func:`build_tournament` fills it)."""
    cfg = results["config"]
    n_all = cfg["plants_on_all_references"]
    figures(out, table, results, names)
    refs = "; ".join(f"{r} ({', '.join(f'{x:.3f}' for x in cfg['references'][r])})" for r in names)
    notes = [f"- {row.label}: {row.note}" for row in table if row.note]
    text = (
        "# Which controller for the uncertain arm: the tournament (beyond the thesis)\n\n"
        f"Every design below runs on the same held-out plants, drawn from seed {cfg['held_out_seed']}, which no tuner "
        "(they use plant seed 1), no training run and no other report (robustness: 2022, robust-tuning: 7) uses: link "
        "masses and payload pulse x U(0.7, 1.3), viscous and Coulomb friction x U(0.5, 1.5), pulse + noise on. "
        f"References, all from rest at 0 (`arm3dof.robust.references.reference_set({cfg['reference_seed']})`, the "
        f"random targets from the environment's target box): {refs} [rad]. The thesis step runs on {counts[0]} "
        f"plants, every other reference on the first {counts[1]} of them; a plant passes a spec on all references "
        f"when it passes on each, so that rate is over those {n_all} plants, and the thesis step's own rate over "
        f"{counts[0]}.\n\n"
        f"Spec v1: {SPEC_TEXT}. Spec v2: {SPEC_V2_TEXT}. Both are judged with the disturbance at the joint torques "
        "('torque') and at the synthetic control ('chi'). On a random target a joint whose step is below "
        f"{fmt(cfg['step_floor_rad'])} rad (pi/6, the thesis step's smallest) has its overshoot and settling band "
        "taken against that floor rather than its own step (`arm3dof.robust.tournament`); on the thesis step and "
        "its x1.1 the specs are exactly those of the robustness report.\n\n"
        "Every pass rate is given with its exact (Clopper-Pearson) 95 % interval; a row with several seeds (RL "
        "training seeds; the robust tuners' GA seeds, seed 0 the shipped run, seeds 1 and 2 the same command with "
        "`--seed 1` and `--seed 2`, the same tuning plants and budget) gives the interquartile mean with its "
        f"percentile bootstrap interval (seed {cfg['iqm_seed']}), the median and the range over the seeds "
        "(`arm3dof.robust.stats`); the target below is judged seed by seed, each seed's gains being a design of "
        "its own, and the ablations are of seed 0. 'Nominal IAE', ramp and sine IAE are the nominal plant "
        "without disturbance; peak |tau| is the largest commanded torque on the nominal thesis step / its x1.1 "
        "(N m); cost is what the design's tuner or trainer recorded (a GA row: all its seeds, each timed on a "
        "machine shared with other work).\n\n"
        + ("\n".join(notes) + "\n\n" if notes else "")
        + f"## All references ({n_all} plants)\n\n"
        + md_table(
            [
                "design",
                "nominal IAE",
                "ramp IAE",
                "sine IAE",
                "peak \\|tau\\| [N m]",
                *_SCOPE_HEAD,
                "tuning / training cost",
            ],
            _main_rows(table, results),
        )
        + f"\n## Thesis step only ({counts[0]} plants)\n\n"
        + md_table(
            ["design", *_SCOPE_HEAD, "v2 both parts, chi"], _scope_rows(table, results, ("per_reference", names[0]))
        )
        + "\n## Spec v1 per reference (torque / chi, % of plants)\n\n"
        + md_table(
            ["design", *(f"{r} ({k})" for r, k in zip(names, counts))], _per_reference_rows(table, results, names)
        )
        + "\n![Held-out pass rate against nominal IAE](pass_rate_vs_iae.png)\n\n"
        "## Sensitivity of spec v2 to its thresholds\n\n"
        "Spec v2 (both parts) on all references, torque / chi (%), against the recovery time limit (the deflection "
        "bound kept at 0.2 rad) and against the peak deflection bound (the recovery limit kept at 1 s); no new "
        "simulation, the recorded per-plant metrics re-thresholded.\n\n"
        + md_table(
            ["design", *(f"recovery <= {x:g} s" for x in RECOVERY_TABLE)],
            _curve_rows(table, results, "recovery", RECOVERY_GRID, RECOVERY_TABLE),
        )
        + "\n"
        + md_table(
            ["design", *(f"deflection <= {x:g} rad" for x in DEFLECTION_TABLE)],
            _curve_rows(table, results, "deflection", DEFLECTION_GRID, DEFLECTION_TABLE),
        )
        + "\n![Spec v2 against its thresholds](sensitivity.png)\n\n"
        "## Ablations by evaluation (the same plants and references)\n\n"
        "Each tuned design with one of its freedoms taken away: the friction fraction set to 1 (the feedback "
        "linearization cancels all the nominal viscous friction), the integrator clamp removed (PID) or the "
        "disturbance observer's gain set to 0 (cmpc), and, where the tuner's results give them, GA runs with the "
        "thesis's narrow gain bounds and with widened ones at the same small budget "
        "(`reports/robust-tuning/ablation.json`, `tools/robust_ablation.py`). Not re-tuned: the tuned design's other "
        "values are kept.\n\n"
        + md_table(
            [
                "design",
                "variant",
                "spec v1, torque, all refs",
                "spec v1, chi, all refs",
                "spec v2, chi, all refs",
                "spec v1, torque, thesis step",
                "nominal IAE",
            ],
            _ablation_rows(table, results),
        )
        + "\n"
        + _answer(table, results, names, n_all)
        + "\nRegenerate with `arm3dof report --only tournament`.\n"
    )
    atomic_write_text(out / "README.md", text)


def figures(out: Path, table: list[Row], results: dict, names: list[str]) -> None:
    """Draw ``pass_rate_vs_iae.png`` and ``sensitivity.png``.

    The first has one point per design with interval bars; the second spec v2 against the
    recovery limit and the deflection bound.
    """
    plt = plt_agg()
    present = [r for r in table if not r.missing]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    for ax, (at, spec, title) in zip(
        axes, (("torque", "v1", "spec v1 at the torque"), ("chi", "v2", "spec v2 (both parts) at chi"))
    ):
        for i, row in enumerate(present):
            members = results["rows"][row.label]["members"]
            iae = float(np.median([m["nominal"]["iae"] for m in members.values()]))
            y, lo, hi = headline(members, ("all_references", at, spec))
            ax.errorbar(
                [iae],
                [100 * y],
                yerr=[[100 * (y - lo)], [100 * (hi - y)]],
                fmt="o",
                capsize=3,
                label=row.label,
                color=f"C{i % 10}",
            )
        ax.set_xscale("log")
        ax.set_xlabel("nominal IAE, thesis step [rad s] (log)")
        ax.set_ylabel("held-out pass rate on all references [%]")
        ax.set_title(title)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    save_figure(fig, out / "pass_rate_vs_iae.png")
    fig, axes = plt.subplots(2, 2, figsize=(13, 8), sharey=True)
    for j, at in enumerate(POINTS):
        for i, (curve, grid, label) in enumerate(
            (
                ("recovery", RECOVERY_GRID, "recovery time limit [s]"),
                ("deflection", DEFLECTION_GRID, "peak deflection bound [rad]"),
            )
        ):
            ax = axes[i, j]
            for k, row in enumerate(present):
                members = results["rows"][row.label]["members"]
                ys = np.median([m["sensitivity"][at][curve] for m in members.values()], axis=0)
                ax.plot(grid, 100 * ys, label=row.label, color=f"C{k % 10}")
            ax.set_xlabel(label)
            ax.set_title(f"spec v2 on all references, disturbance at {at}")
            ax.grid(alpha=0.3)
        axes[0, j].set_ylabel("pass rate [%]")
        axes[1, j].set_ylabel("pass rate [%]")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, out / "sensitivity.png")
