"""Building ``reports/`` (``arm3dof report``): every section regenerated from the library, or checked.

Sections (``--only NAME``, repeatable):

* ``tune-pid``   the default ``tune-pid`` run (thesis PIDGA reproduction) -> ``tune-pid/``
* ``tune-mpc``   the default ``arm3dof tune-mpc`` run (omega0 search) -> ``tune-mpc/``
* ``thesis``     every thesis table, thesis / ours / difference -> ``thesis/``
* ``comparison`` MPC, PIDGA (thesis and our gains) and RL on step, ramp, sine, disturbance -> ``comparison/``
* ``robustness`` model mismatch and a >= 1000-plant Monte Carlo per controller -> ``robustness/``
* ``robust-tuning`` the shipped ``tune-pid --plants`` design (``robust-tuning/``) beside nominal PID, MPC and RL
  on held-out plants -> ``robust-tuning-evaluation/``
* ``index``      ``README.md`` with the headline table

``--check`` regenerates into a temporary folder and compares every number of every JSON and
Markdown file with the committed ones (relative tolerance 1e-9; ``timing``, ``versions``
and ``commit`` entries are provenance, not results, and are skipped); exit 1 on a difference.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from arm3dof._format import fmt, md_table
from arm3dof._io import atomic_write_text, write_json
from arm3dof.reports.common import git_commit, versions

SECTIONS = ("tune-pid", "tune-mpc", "thesis", "comparison", "rl", "robustness", "robust-tuning", "index")
DEFAULT_OUT = Path(__file__).resolve().parents[2] / "reports"
SKIP_KEYS = {"timing", "versions", "commit", "elapsed", "wall_s", "seconds_wall", "duration"}
REL_TOL = 1e-9


# --------------------------------------------------------------------------- sections


def _write_files(out: Path, files: dict[str, bytes]) -> None:
    out.mkdir(parents=True, exist_ok=True)  # a staging folder: the section is swapped in whole later
    for name, data in files.items():
        (out / name).write_bytes(data)


def section_tune_pid(out: Path, ctx: dict) -> dict:
    from arm3dof.tuning.pid import TunePIDConfig, tune_pid_outputs

    files = tune_pid_outputs(TunePIDConfig()).files  # the defaults of `tune-pid`
    _write_files(out, files)
    return json.loads(files["result.json"])


def section_tune_mpc(out: Path, ctx: dict) -> dict:
    from arm3dof.tuning.mpc import OUTPUT_FILES, TuneConfig, tune_mpc_outputs

    doc, files = tune_mpc_outputs(TuneConfig())  # the defaults of `arm3dof tune-mpc`
    _write_files(out, {name: files[name] for name in OUTPUT_FILES})
    if doc["omega0"] is None:
        raise RuntimeError(f"tune-mpc found no edge: {doc['metrics']['search']['message']}")
    return json.loads(files["result.json"])


def _number(doc: Any, path: Path, field: str, *, optional: bool = False) -> None:
    ok = isinstance(doc, (int, float)) and not isinstance(doc, bool) and math.isfinite(doc)
    if not ok and not (optional and doc is None):
        raise ValueError(f"{str(path)!r}: {field} must be a finite number, got {doc!r}")


def read_ga_result(path: Path) -> dict:
    """A committed ``tune-pid/result.json``, checked (gains kp/ki/kd of 3 numbers, fitness); ValueError."""
    from arm3dof._io import read_json

    doc = read_json(path)
    gains = doc.get("gains") if isinstance(doc, dict) else None
    if not isinstance(gains, dict):
        raise ValueError(f"{str(path)!r}: 'gains' must be an object with kp, ki, kd, got {gains!r}")
    for key in ("kp", "ki", "kd"):
        v = gains.get(key)
        if not (isinstance(v, list) and len(v) == 3):
            raise ValueError(f"{str(path)!r}: gains.{key} must be 3 numbers, got {v!r}")
        for x in v:
            _number(x, path, f"gains.{key}")
    _number(doc.get("fitness"), path, "fitness")
    return doc


def read_mpc_result(path: Path) -> dict:
    """A committed ``tune-mpc/result.json``, checked (omega0, sweep); ValueError."""
    from arm3dof._io import read_json

    doc = read_json(path)
    if not isinstance(doc, dict):
        raise ValueError(f"{str(path)!r} must hold a JSON object, got {type(doc).__name__}")
    _number(doc.get("omega0"), path, "omega0", optional=True)
    if not isinstance(doc.get("sweep", []), (list, dict)):
        raise ValueError(f"{str(path)!r}: sweep must be a list, got {doc.get('sweep')!r}")
    return doc


def check_inputs(committed: Path, only: list[str]) -> None:
    """Before any work: the committed results that the chosen sections read, and the section folders.

    A section folder that is a symbolic link is refused (the swap would replace the link, not
    the folder it points to); ``tune-pid/result.json`` and ``tune-mpc/result.json`` are checked
    when a chosen section reads them and their own section is not regenerated first.
    """
    for name in only:
        if name != "index" and (committed / SECTION_DIRS.get(name, name)).is_symlink():
            sub = committed / SECTION_DIRS.get(name, name)
            raise ValueError(f"--out section folder {str(sub)!r} is a symbolic link; replace it with a folder")
    readers = {"thesis", "comparison", "robustness", "index"} & set(only)
    if readers and "tune-pid" not in only:
        path = committed / "tune-pid" / "result.json"
        if not path.exists():
            raise ValueError(f"section needs {path}: run `arm3dof report --only tune-pid` first")
        read_ga_result(path)
    path = committed / "tune-mpc" / "result.json"
    if readers and "tune-mpc" not in only and path.exists():
        read_mpc_result(path)


def _ga_result(ctx: dict) -> dict:
    if "tune-pid" not in ctx:
        path = ctx["committed"] / "tune-pid" / "result.json"
        if not path.exists():
            raise ValueError(f"section needs {path}: run `arm3dof report --only tune-pid` first")
        ctx["tune-pid"] = read_ga_result(path)
    return ctx["tune-pid"]


def _mpc_result(ctx: dict) -> dict | None:
    if "tune-mpc" not in ctx:
        path = ctx["committed"] / "tune-mpc" / "result.json"
        ctx["tune-mpc"] = read_mpc_result(path) if path.exists() else None
    return ctx["tune-mpc"]


def section_thesis(out: Path, ctx: dict) -> dict:
    from arm3dof.reports.reproduction import build_thesis

    ga = _ga_result(ctx)
    mpc = _mpc_result(ctx)
    return build_thesis(out, ga_gains=ga["gains"], ga_fitness=ga["fitness"], sweep=mpc["sweep"] if mpc else None)


#: the constrained MPC's label (online torque constraint, OSQP; arm3dof.control.ConstrainedMPC)
CMPC_LABEL = "cmpc (OSQP, 40 N m online)"
#: [s] the RL policies' control period: the classical laws sampled at it (torque held) compare like for like
SAMPLED_PERIOD = 0.01
#: the continuous classical laws that also run sampled (label suffix SAMPLED_SUFFIX)
SAMPLED_LAWS = ("MPC (omega0 = 7.5)", "PIDGA (thesis gains)")
SAMPLED_SUFFIX = ", sampled 10 ms"
#: a PID with integral action and anti-windup: the shipped robust design (tune-pid --plants), Ki 3-10, clamp
INTEGRAL_LABEL = "PID + integral, anti-windup (robust GA)"


def _robust_design_path(ctx: dict) -> Path:
    path = ctx["committed"] / "robust-tuning" / "result.json"
    return path if path.exists() else DEFAULT_OUT / "robust-tuning" / "result.json"


def _not_kernel(ctrls: dict[str, Any]) -> tuple[str, ...]:
    """Labels run in Python loops (cmpc's QP, the sampled laws): too slow for 1000-plant Monte Carlos."""
    return tuple(k for k in ctrls if k == CMPC_LABEL or k.endswith(SAMPLED_SUFFIX))


def _controllers(ctx: dict, with_rl: bool = True) -> dict[str, Any]:
    from arm3dof.control import (
        ConstrainedMPC,
        MPCController,
        PIDController,
        SampledLaw,
        load_pid_design,
        pid_from_design,
    )

    doc = _ga_result(ctx)
    # a robust result (tune-pid --plants) carries its clamp and friction fraction in "design"
    design = {k: v for k, v in (doc.get("design") or {}).items() if k in ("friction_fraction", "integrator_limit")}
    ctrls: dict[str, Any] = {"MPC (omega0 = 7.5)": MPCController(7.5, 0.74)}
    mpc = _mpc_result(ctx)
    if mpc and mpc.get("omega0"):
        # The analytic law at the largest omega0 whose torques stay within 40 N m (tune-mpc):
        # the same torque budget as cmpc and the RL policies.
        ctrls[f"MPC (edge omega0 = {mpc['omega0']:.3f})"] = MPCController(float(mpc["omega0"]), 0.74)
    ctrls["PIDGA (thesis gains)"] = PIDController()
    ctrls["PIDGA (our GA gains)"] = pid_from_design(
        {**doc["gains"], **{k: v for k, v in design.items() if v is not None}}
    )
    robust = _robust_design_path(ctx)
    if robust.exists():
        ctrls[INTEGRAL_LABEL] = pid_from_design(load_pid_design(robust))
    ctrls[CMPC_LABEL] = ConstrainedMPC()
    for name in SAMPLED_LAWS:
        ctrls[name + SAMPLED_SUFFIX] = SampledLaw(ctrls[name], SAMPLED_PERIOD)
    if with_rl:
        ctrls.update(_rl_controllers(ctx))
    return ctrls


#: shipped policies (``reports/rl/<dir>``, written by ``arm3dof train-rl``) and their labels
RL_POLICIES = {"ppo_torque": "RL PPO, raw torque", "ppo_fl_chi300": "RL PPO via FL (chi <= 300)"}


def _rl_controllers(ctx: dict) -> dict[str, Any]:
    from arm3dof.agents.policy import load_policy

    out = {}
    for sub, label in RL_POLICIES.items():
        path = ctx["committed"] / "rl" / sub
        if not (path / "model.zip").exists():  # a custom --out: use the repository's shipped policies
            path = DEFAULT_OUT / "rl" / sub
        if (path / "model.zip").exists():
            out[label] = load_policy(path)
    return out


EXPERIMENTS = (
    ("step", "step", "none"),
    ("ramp", "ramp", "none"),
    ("sine", "sine", "none"),
    ("disturbance", "step", "both"),
)
COMPARE_KEYS = (
    ("rise_time", "max rise [s]"),
    ("settling_time", "max settling [s]"),
    ("overshoot", "max overshoot [%]"),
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
        "iae": m["iae"],
        "peak_torque": max(abs(v) for v in m["torque"]["peak"]),
        "rms_torque": sum(m["torque"]["rms"]) / 3.0,
        "saturated_fraction": m["saturated_fraction"],
        "time_at_limit_fraction": m["time_at_limit_fraction"],
    }


def section_comparison(out: Path, ctx: dict) -> dict:
    from arm3dof.experiments import run_experiment
    from arm3dof.metrics import compute_metrics

    out.mkdir(parents=True, exist_ok=True)
    ctrls = _controllers(ctx)
    results: dict[str, Any] = {"config": {"experiments": [list(e) for e in EXPERIMENTS], "noise_seed": 100, "dt": 1e-3}}
    parts = [
        "# Comparison: MPC, PIDGA and RL on the same experiments\n\n",
        "Thesis plant and nominal model, 1 ms RK4; step 5 s, ramp and sine 10 s, disturbance = step + 8 N m pulse "
        "(5-5.5 s) + vibration noise (seed 100), 10 s. Per-joint figures are the worst joint; step metrics of the "
        "ramp and sine runs are not defined (NaN).\n\n",
        "The ramp (r = target t / 10 s) and the sine ((0.5, 0.25, 0.25) rad at 0.2 Hz) are this project's choices: "
        "the thesis defines neither. The thesis ran ramp, sine and the disturbance case with MPC only; the PIDGA and "
        "RL rows on them are ours. The disturbance here enters at the joint torques (`--disturbance-at torque`); the "
        "thesis's section 6.1 figures are reproduced with it at chi instead (see ../thesis/README.md).\n\n",
    ]
    runs: dict[str, dict[str, Any]] = {}
    for exp_name, exp, dist in EXPERIMENTS:
        results[exp_name] = {}
        rows = []
        for name, c in ctrls.items():
            run = run_experiment(c, exp, disturbance=dist, seed=100)
            runs.setdefault(exp_name, {})[name] = run
            m = compute_metrics(run)
            s = _summary(m)
            results[exp_name][name] = {"summary": s, "metrics": m}
            rows.append([name] + [_shown(k, s[k]) for k, _ in COMPARE_KEYS])
        parts.append(f"## {exp_name}\n\n" + md_table(["controller"] + [lab for _, lab in COMPARE_KEYS], rows) + "\n")
    # "MPC outperforms PIDGA", metric by metric (lower is better for all of them)
    verdict_rows = []
    verdict = {}
    for exp_name, _, _ in EXPERIMENTS:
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
    parts.append(_sampling_note(results))
    n_yes = sum(1 for v in verdict.values() if v)
    parts.append(
        '## Does "MPC outperforms PIDGA" hold? (lower is better for every metric)\n\n'
        f"MPC is better on {n_yes} of {len(verdict)} comparisons.\n\n"
        + md_table(["experiment", "against", "metric", "MPC", "PIDGA", "MPC better?"], verdict_rows)
    )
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


def _sampling_note(results: dict) -> str:
    """Why sampling at 10 ms changes MPC's overshoot, checked on a plant without viscous friction.

    The sampled law holds tau = M(q) chi + h(q, qd) for 10 ms, so the feedback linearization's
    viscous compensation Fv qd (Fv = 2.66 N m s/rad) is held too while qd changes. With Fv = 0 in
    plant and nominal model alike, the held torque loses that term; what is left is the hold of
    chi itself. Writes the result into ``results["sampling"]``.
    """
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


def section_rl(out: Path, ctx: dict) -> dict:
    from arm3dof.experiments import run_experiment
    from arm3dof.metrics import compute_metrics

    out.mkdir(parents=True, exist_ok=True)
    policies = _rl_controllers(ctx)
    results: dict[str, Any] = {"available": sorted(policies)}
    parts = [
        "# RL baseline: evaluation of the shipped policies\n\n",
        "The shipped PPO policies (`reports/rl/<dir>/`, trained by the commands in "
        "[../rl/README.md](../rl/README.md), with their training curves and wall times) run deterministically "
        "through the same experiment code as the classical controllers (sampled every 10 ms, torque held).\n\n",
    ]
    if not policies:
        parts.append("No shipped policy was found under `reports/rl/`.\n")
    for label, policy in policies.items():
        rows = []
        results[label] = {}
        for exp_name, exp, dist in EXPERIMENTS:
            m = compute_metrics(run_experiment(policy, exp, disturbance=dist, seed=100))
            results[label][exp_name] = m
            s_ = _summary(m)
            final = max(abs(j["steady_state_error"]) for j in m["joints"])
            rows.append([exp_name] + [_shown(k, s_[k]) for k, _ in COMPARE_KEYS] + [fmt(final)])
        parts.append(
            f"## {label}\n\n"
            + md_table(["experiment"] + [lab for _, lab in COMPARE_KEYS] + ["max |e(T)| [rad]"], rows)
            + "\n"
        )
    atomic_write_text(out / "README.md", "".join(parts))
    write_json(out / "results.json", results)
    return results


def section_robustness(out: Path, ctx: dict) -> dict:
    from arm3dof.reports.robustness import build_robustness

    # cmpc solves one QP per 10 ms in Python (about 1 s per 10 s run) and the sampled laws step
    # their law in Python every 10 ms: they join the model-mismatch table but not the Monte Carlo.
    ctrls = _controllers(ctx)
    return build_robustness(out, ctrls, n_plants=ctx.get("n_plants", 1000), mc_exclude=_not_kernel(ctrls))


def section_robust_tuning(out: Path, ctx: dict) -> dict:
    from arm3dof.reports.robust_tuning import build_robust_tuning

    shipped = ctx["committed"] / "robust-tuning"
    if not (shipped / "result.json").exists():  # a custom --out: use the repository's shipped run
        shipped = DEFAULT_OUT / "robust-tuning"
    # Every controller of the comparison (MPC at 7.5 and at the torque edge, PID, RL), but cmpc and
    # the sampled laws (Python loops: cmpc about 20 minutes for 1000 plants) and the integral PID,
    # which is the shipped robust design this section evaluates already.
    ctrls = _controllers(ctx)
    skip = set(_not_kernel(ctrls)) | {INTEGRAL_LABEL}
    ctrls = {k: v for k, v in ctrls.items() if k not in skip}
    return build_robust_tuning(out, shipped, ctrls, n_plants=ctx.get("n_plants", 1000))


def section_index(out: Path, ctx: dict) -> dict:
    root = out.parent if out.name == "_index" else out
    comp = ctx.get("comparison")
    if comp is None:
        path = ctx["committed"] / "comparison" / "results.json"
        comp = json.loads(path.read_text()) if path.exists() else None
    ga = _ga_result(ctx)
    mpc = _mpc_result(ctx)
    lines = [
        "# arm3dof reports\n\n",
        "Everything here is generated by `arm3dof report` (about a minute on 2 cores; `arm3dof report --check` "
        "regenerates into a temporary folder and compares every number with these files).\n\n",
        "| report | what it shows |\n|---|---|\n",
        "| [thesis/](thesis/README.md) | every table of the thesis: thesis / ours / difference, with reasons |\n",
        "| [tune-pid/](tune-pid/report.md) | the default `tune-pid` run (PIDGA reproduction) |\n",
        "| [tune-mpc/](tune-mpc/report.md) | the omega0 search under the torque constraint, Table 4.1 |\n",
        "| [comparison/](comparison/README.md) | MPC vs PIDGA vs RL on step, ramp, sine, disturbance |\n",
        "| [rl/](rl/README.md), [rl-evaluation/](rl-evaluation/README.md) | the shipped RL policy, its curve and metrics |\n",
        "| [robustness/](robustness/README.md) | model mismatch and a 1000-plant Monte Carlo per controller |\n\n",
        "## Headline\n\n",
        f"- PIDGA: `tune-pid` defaults find IAE {fmt(ga['fitness'])} (thesis printed 0.5607) with Kp "
        f"{', '.join(fmt(v) for v in ga['gains']['kp'])}, Ki {', '.join(fmt(v) for v in ga['gains']['ki'])}, "
        f"Kd {', '.join(fmt(v) for v in ga['gains']['kd'])}.\n",
    ]
    if mpc:
        lines.append(
            f"- MPC: the largest omega0 under the 40 N m limit is {fmt(mpc['omega0'])} rad/s (thesis chose 7.5 by hand).\n"
        )
    if comp:
        lines.append(
            "\n| step | " + " | ".join(lab for _, lab in COMPARE_KEYS) + " |\n|---|" + "---|" * len(COMPARE_KEYS) + "\n"
        )
        for name, r in comp["step"].items():
            lines.append(f"| {name} | " + " | ".join(_shown(k, r["summary"][k]) for k, _ in COMPARE_KEYS) + " |\n")
    atomic_write_text(root / "README.md", "".join(lines))
    return {}


RUNNERS = {
    "tune-pid": section_tune_pid,
    "tune-mpc": section_tune_mpc,
    "thesis": section_thesis,
    "comparison": section_comparison,
    "rl": section_rl,
    "robustness": section_robustness,
    "robust-tuning": section_robust_tuning,
    "index": section_index,
}
SECTION_DIRS = {"rl": "rl-evaluation", "robust-tuning": "robust-tuning-evaluation"}


def _stamp(target: Path, name: str) -> None:
    """Record the project's commit and package versions in the section's JSON (skipped by --check)."""
    for fname in ("results.json", "result.json"):
        path = target / fname
        if name != "index" and path.exists():
            doc = json.loads(path.read_text())
            doc["commit"] = git_commit()
            doc.setdefault("versions", versions())
            write_json(path, doc)


def build(out: Path, only: list[str], committed: Path, n_plants: int = 1000, quiet: bool = False) -> dict[str, float]:
    """Regenerate ``only`` sections into ``out``; return the seconds each took."""
    ctx: dict[str, Any] = {"committed": committed, "n_plants": n_plants}
    timing: dict[str, float] = {}
    for name in SECTIONS:
        if name not in only:
            continue
        t0 = time.perf_counter()
        target = out if name == "index" else out / SECTION_DIRS.get(name, name)
        ctx[name] = RUNNERS[name](target, ctx)
        _stamp(target, name)
        timing[name] = time.perf_counter() - t0
        if not quiet:
            print(f"report: {name} done in {timing[name]:.1f} s", file=sys.stderr)
    return timing


# --------------------------------------------------------------------------- check

_NUM = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _compare_json(a: Any, b: Any, path: str, diffs: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in SKIP_KEYS:
                continue
            if k not in a or k not in b:
                diffs.append(f"{path}.{k}: present in only one of the two")
                continue
            _compare_json(a[k], b[k], f"{path}.{k}", diffs)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            diffs.append(f"{path}: length {len(a)} != {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _compare_json(x, y, f"{path}[{i}]", diffs)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if not math.isclose(a, b, rel_tol=REL_TOL, abs_tol=1e-12):
            diffs.append(f"{path}: {b!r} (committed) != {a!r} (regenerated)")
    elif a != b:
        diffs.append(f"{path}: {b!r} (committed) != {a!r} (regenerated)")


def _compare_md(new: str, old: str, path: str, diffs: list[str]) -> None:
    new_lines, old_lines = new.splitlines(), old.splitlines()
    if len(new_lines) != len(old_lines):
        diffs.append(f"{path}: {len(old_lines)} lines committed, {len(new_lines)} regenerated")
    for i, (a, b) in enumerate(zip(new_lines, old_lines)):
        if a != b and _NUM.sub("#", a) == _NUM.sub("#", b):
            for x, y in zip(_NUM.findall(a), _NUM.findall(b)):
                if not math.isclose(float(x), float(y), rel_tol=REL_TOL, abs_tol=1e-12):
                    diffs.append(f"{path}:{i + 1}: {y} (committed) != {x} (regenerated)")
        elif a != b:
            diffs.append(f"{path}:{i + 1}: text differs: {b!r} -> {a!r}")


def compare_trees(new_root: Path, old_root: Path, only: list[str]) -> list[str]:
    diffs: list[str] = []
    for name in only:
        if name == "index":
            files = [Path("README.md")]
        else:
            sub = Path(SECTION_DIRS.get(name, name))
            files = sorted(p.relative_to(new_root) for p in (new_root / sub).rglob("*") if p.suffix in (".json", ".md"))
        for rel in files:
            new_p, old_p = new_root / rel, old_root / rel
            if not old_p.exists():
                diffs.append(f"{rel}: not committed")
                continue
            if rel.suffix == ".json":
                _compare_json(json.loads(new_p.read_text()), json.loads(old_p.read_text()), str(rel), diffs)
            else:
                _compare_md(new_p.read_text(), old_p.read_text(), str(rel), diffs)
    return diffs


# --------------------------------------------------------------------------- check and write


def check_reports(out: Path, only: list[str], n_plants: int = 1000, quiet: bool = False) -> list[str]:
    """Regenerate ``only`` into a temporary folder and compare it with ``out``; the differences."""
    if not out.exists():
        raise ValueError(f"--out {str(out)!r} does not exist: nothing to check against")
    with tempfile.TemporaryDirectory(prefix="arm3dof-report-") as tmp:
        build(Path(tmp), only, committed=out, n_plants=n_plants, quiet=quiet)
        return compare_trees(Path(tmp), out, only)


def write_reports(
    out: Path, only: list[str], n_plants: int = 1000, quiet: bool = False, written: list[str] | None = None
) -> dict[str, float]:
    """Regenerate ``only`` into ``out`` and record ``provenance.json``; the seconds each section took.

    Every section is built in a staging folder inside ``out`` (``.report.stage-PID-XXXX``);
    once all are built, each section folder is swapped in whole by one rename
    (:func:`arm3dof._io.commit`, under the lock on ``out``; a section folder is the
    section's result and is replaced as a whole), so a signal at any point leaves each
    section old or new, never missing or mixed. ``written`` (if given) receives the names
    of the sections swapped in. Leftovers of killed runs are removed first, and reported.
    """
    from arm3dof._io import commit, discard_stage, locked, new_stage, recover

    check_inputs(out, only)
    out.mkdir(parents=True, exist_ok=True)
    with locked(out / "report"):
        lines = recover(out / "report")
        for entry in sorted(out.glob(".report-*")):  # staging folders of versions before the swap
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
                lines.append(f"removed {entry.name!r}, left in {str(out)!r} by an interrupted run")
    for line in lines:
        print(f"arm3dof: {line}", file=sys.stderr)
    tmp_root = new_stage(out / "report")
    written = [] if written is None else written
    try:
        timing = build(tmp_root, only, committed=out, n_plants=n_plants, quiet=quiet)
        for name in only:
            if name == "index":
                atomic_write_text(out / "README.md", (tmp_root / "README.md").read_text(encoding="utf-8"))
            else:
                sub = SECTION_DIRS.get(name, name)
                commit(tmp_root / sub, out / sub)
            written.append(name)
    finally:
        discard_stage(tmp_root)
    write_json(out / "provenance.json", {"commit": git_commit(), "versions": versions(), "timing": timing})
    return timing
