"""The ``comparison`` section: every controller on the thesis's step, ramp, sine and disturbance case.

Tables side by side (worst joint per metric), "MPC outperforms PIDGA" checked metric by
metric, what sampling the classical laws at 10 ms changes, and the overlaid figures
(:mod:`arm3dof.reports.figures`).
"""

from __future__ import annotations

import math
import math as _m
from pathlib import Path
from typing import Any

from arm3dof._format import fmt, md_table
from arm3dof._io import atomic_write_text, write_json
from arm3dof.reports.common import HEADLINE_COLUMNS, headline_row
from arm3dof.reports.controllers import (
    CMPC_LABEL,
    SAMPLED_LAWS,
    SAMPLED_PERIOD,
    SAMPLED_SUFFIX,
    _controllers,
    robust_design_note,
)

#: (name, experiment, disturbance, where it enters): the disturbance case at both injection
#: points, since only the one at chi reproduces the thesis's section 6.1 (../thesis/README.md)
EXPERIMENTS = (
    ("step", "step", "none", "torque"),
    ("ramp", "ramp", "none", "torque"),
    ("sine", "sine", "none", "torque"),
    ("disturbance at torque", "step", "both", "torque"),
    ("disturbance at chi", "step", "both", "chi"),
)
COMPARE_KEYS = (
    ("rise_time", "max rise [s]"),
    ("settling_time", "max settling [s]"),
    ("overshoot", "max overshoot [%]"),
    ("undershoot", "max undershoot [%]"),
    ("iae", "IAE [rad s]"),
    ("peak_torque", "peak |tau| [N m]"),
    ("rms_torque", "mean RMS tau [N m]"),
    ("saturated_fraction", "commanded > limit [%]"),
    ("time_at_limit_fraction", "at limit [%]"),
)
_PERCENT = {"saturated_fraction", "time_at_limit_fraction"}  # fractions in results.json, percentages in text


def _shown(key: str, value: float) -> str:
    return fmt(100 * value if key in _PERCENT else value)


def _summary(m: dict) -> dict[str, float]:
    def jmax(key):
        vals = [j[key] for j in m["joints"]]
        return float("nan") if any(v is None or (isinstance(v, float) and math.isnan(v)) for v in vals) else max(vals)

    return {
        "rise_time": jmax("rise_time"),
        "settling_time": jmax("settling_time"),
        "overshoot": jmax("overshoot"),
        "undershoot": jmax("undershoot"),
        "iae": m["iae"],
        "peak_torque": max(abs(v) for v in m["torque"]["peak"]),
        "rms_torque": sum(m["torque"]["rms"]) / 3.0,
        "saturated_fraction": m["saturated_fraction"],
        "time_at_limit_fraction": m["time_at_limit_fraction"],
    }


def section_comparison(out: Path, ctx: dict) -> dict:
    """Build section comparison: every controller on step, ramp, sine and the disturbance, tables and figures."""
    # lazy: not at report's start-up: --help and argument errors stay light
    from arm3dof.experiments import run_experiment
    from arm3dof.metrics import compute_metrics

    out.mkdir(parents=True, exist_ok=True)
    ctrls = _controllers(ctx)
    results: dict[str, Any] = {"config": {"experiments": [list(e) for e in EXPERIMENTS], "noise_seed": 100, "dt": 1e-3}}
    parts = [
        "# Comparison: MPC, PIDGA and RL on the same experiments\n\n",
        "Thesis plant and nominal model, 1 ms RK4; step 5 s, ramp and sine 10 s, disturbance = step + 8 N m pulse "
        "(5-5.5 s) + vibration noise (seed 100), 10 s. Per-joint figures are the worst joint; step metrics of the "
        "ramp and sine runs are not defined (NaN). Undershoot is the largest move the wrong way, in % of the step "
        "(a joint that starts away from its target before it turns).\n\n",
        "The ramp (r = target t / 10 s) and the sine ((0.5, 0.25, 0.25) rad at 0.2 Hz) are this project's choices: "
        "the thesis defines neither. The thesis ran ramp, sine and the disturbance case with MPC only; the PIDGA and "
        "RL rows on them are ours. The disturbance case runs at both injection points: at the joint torques "
        "(`--disturbance-at torque`, eq. 3.75) and at the synthetic control chi (`--disturbance-at chi`), the "
        "injection that reproduces the thesis's section 6.1 (see ../thesis/README.md).\n\n",
        robust_design_note(ctx),
    ]
    runs: dict[str, dict[str, Any]] = {}
    for exp_name, exp, dist, at in EXPERIMENTS:
        results[exp_name] = {}
        rows = []
        for name, c in ctrls.items():
            run = run_experiment(c, exp, disturbance=dist, seed=100, disturbance_at=at)
            runs.setdefault(exp_name, {})[name] = run
            m = compute_metrics(run)
            s = _summary(m)
            results[exp_name][name] = {"summary": s, "metrics": m}
            rows.append([name] + [_shown(k, s[k]) for k, _ in COMPARE_KEYS])
        parts.append(f"## {exp_name}\n\n" + md_table(["controller"] + [lab for _, lab in COMPARE_KEYS], rows) + "\n")
    # "MPC outperforms PIDGA", metric by metric (lower is better for all of them)
    verdict_rows = []
    verdict = {}
    for exp_name, *_ in EXPERIMENTS:
        a = results[exp_name]["MPC (omega0 = 7.5)"]["summary"]
        for ref_name in ("PIDGA (thesis gains)", "PIDGA (our GA gains)"):
            b = results[exp_name][ref_name]["summary"]
            for k, lab in COMPARE_KEYS:
                if not (math.isfinite(a[k]) and math.isfinite(b[k])):
                    continue
                holds = a[k] < b[k] if a[k] != b[k] else None
                verdict[f"{exp_name}/{ref_name}/{k}"] = holds
                verdict_rows.append(
                    [
                        exp_name,
                        ref_name,
                        lab,
                        _shown(k, a[k]),
                        _shown(k, b[k]),
                        "yes" if holds else ("tie" if holds is None else "no"),
                    ]
                )
    results["mpc_outperforms_pidga"] = verdict
    parts.append(
        "Why MPC loses the ramp and sine: its law chi = alpha e - beta qd (eq. 4.22) damps the joint rate itself, "
        "not the rate error, so it lags a ramp of slope v by beta v / alpha (0.031 rad on joint 1 here) and a sine "
        "by |(-w^2 + j beta w)/(alpha - w^2 + j beta w)| of its amplitude; PID's derivative acts on the error and "
        "tracks both. On the step the thesis's claim holds for overshoot and torque, not for rise time or IAE.\n\n"
    )
    parts.append(_headline_under_disturbance(results))
    parts.append(_wrong_way_note(results))
    parts.append(_sampling_note(results))
    n_yes = sum(1 for v in verdict.values() if v)
    parts.append(
        '## Does "MPC outperforms PIDGA" hold? (lower is better for every metric)\n\n'
        f"MPC is better on {n_yes} of {len(verdict)} comparisons.\n\n"
        + md_table(["experiment", "against", "metric", "MPC", "PIDGA", "MPC better?"], verdict_rows)
    )
    # lazy: not at report's start-up: --help and argument errors stay light
    from arm3dof.reports.figures import overlay_figures

    names = overlay_figures(out, runs, CMPC_LABEL)
    parts.append(
        "\n## Figures\n\nThe thesis step and the disturbance case, every controller overlaid: angles, errors and "
        "applied torques, with the +-40 N m limit and the pulse window (5-5.5 s) marked.\n\n"
        + "".join(f"![{n}]({n})\n" for n in names)
    )
    atomic_write_text(out / "README.md", "".join(parts))
    write_json(out / "results.json", results)
    return results


def _headline_under_disturbance(results: dict) -> str:
    """Check the thesis's claim "MPC outperforms PIDGA" on the disturbance case, at both injection points.

    The thesis shows the disturbance case for MPC only (section 6.1); its conclusion compares
    the two controllers. Here both run it, with the thesis's gains, at each injection point.
    """
    mpc, pid = "MPC (omega0 = 7.5)", "PIDGA (thesis gains)"
    rows = []
    for exp_name, _, _, at in EXPERIMENTS:
        if not exp_name.startswith("disturbance"):
            continue
        a, b = (results[exp_name][n]["metrics"] for n in (mpc, pid))
        rows.append(headline_row(at, a, b))
    return (
        "## The thesis's headline comparison under its own disturbance\n\n"
        "The thesis concludes that MPC outperforms PIDGA; it runs the disturbance case with MPC only. Both "
        "controllers (thesis gains, omega0 = 7.5), the same pulse and noise (seed 100), nominal plant, at each "
        "injection point (the chi row is the run that reproduces section 6.1):\n\n"
        + md_table(
            HEADLINE_COLUMNS,
            rows,
        )
        + "\n"
    )


def _wrong_way_note(results: dict) -> str:
    """Which controllers first move a joint away from its target on the step (undershoot), and by how much."""
    step = (_m.pi / 2, -_m.pi / 6, -_m.pi / 4)  # the thesis step [rad]
    items = []
    for name, r in results["step"].items():
        for j, jm in enumerate(r["metrics"]["joints"]):
            u = jm.get("undershoot")
            if u is not None and _m.isfinite(u) and u > 0.01:
                items.append(f"{name} joint {j + 1}: {fmt(u)} % ({fmt(1e3 * u / 100 * abs(step[j]))} mrad)")
    if not items:
        return ""
    return (
        "**Undershoot on the step.** A joint that first moves the wrong way (largest move away from the target, in "
        "% of the step and in mrad): " + "; ".join(items) + ". The 'max overshoot' column does not show it.\n\n"
    )


def _sampling_note(results: dict) -> str:
    """Why sampling at 10 ms changes MPC's overshoot, checked on a plant without viscous friction.

    The sampled law holds tau = M(q) chi + h(q, qd) for 10 ms, so the feedback linearization's
    viscous compensation Fv qd (Fv = 2.66 N m s/rad) is held too while qd changes. With Fv = 0 in
    plant and nominal model alike, the held torque loses that term; what is left is the hold of
    chi itself. Writes the result into ``results["sampling"]``.
    """
    # lazy: not at report's start-up: --help and argument errors stay light
    from arm3dof.control import MPCController, SampledLaw
    from arm3dof.experiments import run_experiment
    from arm3dof.metrics import compute_metrics
    from arm3dof.model import make_model

    base = make_model("thesis")
    no_fv = type(base)(base.params.replace(viscous=0.0))

    def per_joint(ctrl, plant) -> list[float]:
        return [j["overshoot"] for j in compute_metrics(run_experiment(ctrl, "step", plant=plant))["joints"]]

    name = SAMPLED_LAWS[0]
    cont = [j["overshoot"] for j in results["step"][name]["metrics"]["joints"]]
    held = [j["overshoot"] for j in results["step"][name + SAMPLED_SUFFIX]["metrics"]["joints"]]
    law = MPCController(7.5, 0.74, model=no_fv)
    cont0 = per_joint(law, no_fv)
    held0 = per_joint(SampledLaw(law, SAMPLED_PERIOD), no_fv)
    results["sampling"] = {
        "period_s": SAMPLED_PERIOD,
        "viscous": base.params.viscous,
        "mpc_overshoot_pct": {"continuous": cont, "sampled": held},
        "mpc_overshoot_pct_without_viscous": {"continuous": cont0, "sampled": held0},
    }

    def three(v):
        return " / ".join(fmt(x) for x in v)

    return (
        f"**Sampled at 10 ms.** The rows marked 'sampled 10 ms' evaluate the same law every {SAMPLED_PERIOD * 1e3:g} ms "
        "and hold the torque in between, as the RL policies do (`arm3dof.control.SampledLaw`). Holding tau = M(q) chi + "
        f"h(q, qd) also holds the feedback linearization's friction compensation {base.params.viscous:g} qd over the "
        "period, while qd changes: the loop is then no longer the exact double integrator. MPC's step overshoot per "
        f"joint goes from {three(cont)} % (continuous) to {three(held)} % (sampled). Check: on a plant, and a nominal "
        f"model, without viscous friction (Fv = 0) the continuous law gives {three(cont0)} % and the sampled one "
        f"{three(held0)} %, so most of the change comes from the held friction term, the rest from holding chi.\n\n"
    )
