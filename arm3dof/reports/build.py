"""Building ``reports/`` (``arm3dof report``): every section regenerated from the library, or checked.

Sections (``--only NAME``, repeatable):

* ``tune-pid``   the default ``tune-pid`` run (thesis PIDGA reproduction) -> ``tune-pid/``
* ``tune-mpc``   the default ``arm3dof tune-mpc`` run (omega0 search) -> ``tune-mpc/``
* ``thesis``     every thesis table, thesis / ours / difference -> ``thesis/``
* ``comparison`` MPC, PIDGA (thesis and our gains) and RL on step, ramp, sine and the disturbance case at
  the torques and at chi -> ``comparison/``
* ``rl``         the shipped policies on the same experiments -> ``rl-evaluation/``, and each policy's
  ``rl/<dir>/metrics.json`` as ``arm3dof evaluate`` writes it
* ``robustness`` model mismatch, a >= 1000-plant Monte Carlo per controller (spec v1, v2, both
  injection points) -> ``robustness/``
* ``robust-tuning`` the shipped ``tune-pid --plants`` design (``robust-tuning/``) beside nominal PID, MPC and RL
  on held-out plants -> ``robust-tuning-evaluation/``, and the shipped run's ``robust-tuning/report.md``
  re-rendered from its ``result.json`` (the GA is not rerun; its cost on the tuning plants is recomputed)
* ``tournament`` every design (the thesis's MPC and PIDGA, the edge, robust and constrained MPC, nominal and
  robust PID, RL nominal and randomized) on held-out plants and several references, spec v1 and v2 at both
  injection points with intervals, their threshold sensitivity and the ablations -> ``tournament/``
* ``index``      ``README.md`` with the headline table

``--check`` regenerates into a temporary folder and compares every number of every JSON and
Markdown file with the committed ones (relative tolerance 1e-9; ``timing``, ``versions`` and
``commit`` entries are provenance, not results, and are skipped); exit 1 on a difference. What
each section compares is ``check.compared_files``; the committed files that no section rebuilds
are listed, each with its reason, in ``check.NOT_REGENERATED``.
"""

from __future__ import annotations

import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from arm3dof._format import fmt, md_table
from arm3dof._io import (
    atomic_write_bytes,
    atomic_write_text,
    commit,
    discard_stage,
    dumps_json,
    locked,
    new_stage,
    read_json,
    recover,
    write_json,
)
from arm3dof.reports.check import EXTRA_FILES, SECTION_DIRS, compare_trees
from arm3dof.reports.common import git_commit, versions
from arm3dof.reports.comparison import COMPARE_KEYS, EXPERIMENTS, _shown, _summary, section_comparison
from arm3dof.reports.controllers import (
    INTEGRAL_LABEL,
    SAMPLED_SUFFIX,
    _controllers,
    _not_kernel,
    _rl_controllers,
    robust_design_note,
)
from arm3dof.reports.inputs import DEFAULT_OUT, _ga_result, _mpc_result, read_ga_result, read_mpc_result

SECTIONS = (
    "tune-pid",
    "tune-mpc",
    "thesis",
    "comparison",
    "rl",
    "robustness",
    "robust-tuning",
    "tournament",
    "index",
)


# --------------------------------------------------------------------------- sections


def _write_files(out: Path, files: dict[str, bytes]) -> None:
    out.mkdir(parents=True, exist_ok=True)  # a staging folder: the section is swapped in whole later
    for name, data in files.items():
        (out / name).write_bytes(data)


def section_tune_pid(out: Path, ctx: dict) -> dict:
    """Build section tune-pid: the default ``tune-pid`` run and its report; return its ``result.json``."""
    # lazy: a section's modules load when it runs: report --help and its checks load no numba
    from arm3dof.tuning import pid

    files = pid.report(pid.tune(pid.TunePIDConfig()))  # the defaults of `tune-pid`
    _write_files(out, files)
    return json.loads(files["result.json"])


def section_tune_mpc(out: Path, ctx: dict) -> dict:
    """Build section tune-mpc: the default omega0 search and its report; return its ``result.json``."""
    # lazy: a section's modules load when it runs: report --help and its checks load no numba
    from arm3dof.tuning import mpc

    result = mpc.tune(mpc.TuneConfig())  # the defaults of `arm3dof tune-mpc`
    files = mpc.report(result)
    _write_files(out, {name: files[name] for name in mpc.OUTPUT_FILES})
    if result.omega0 is None:
        raise RuntimeError(f"tune-mpc found no edge: {result.search.message}")
    return json.loads(files["result.json"])


def check_inputs(committed: Path, only: list[str]) -> None:
    """Check, before any work, the committed results that the chosen sections read, and the section folders.

    A section folder that is a symbolic link is refused (the swap would replace the link, not
    the folder it points to); ``tune-pid/result.json`` and ``tune-mpc/result.json`` are checked
    when a chosen section reads them and their own section is not regenerated first.
    """
    for name in only:
        if name != "index" and (committed / SECTION_DIRS.get(name, name)).is_symlink():
            sub = committed / SECTION_DIRS.get(name, name)
            raise ValueError(f"--out section folder {str(sub)!r} is a symbolic link; replace it with a folder")
    readers = {"thesis", "comparison", "robustness", "tournament", "index"} & set(only)
    if readers and "tune-pid" not in only:
        path = committed / "tune-pid" / "result.json"
        if not path.exists():
            raise ValueError(f"section needs {path}: run `arm3dof report --only tune-pid --out {committed}` first")
        read_ga_result(path)
    path = committed / "tune-mpc" / "result.json"
    if readers and "tune-mpc" not in only and path.exists():
        read_mpc_result(path)


def section_thesis(out: Path, ctx: dict) -> dict:
    """Build section thesis: every table of the thesis against ours, with the tune-pid and tune-mpc results."""
    # lazy: a section's modules load when it runs: report --help and its checks load no numba
    from arm3dof.reports.reproduction import build_thesis

    ga = _ga_result(ctx)
    mpc = _mpc_result(ctx)
    return build_thesis(out, ga_gains=ga["gains"], ga_fitness=ga["fitness"], sweep=mpc["sweep"] if mpc else None)


def section_rl(out: Path, ctx: dict) -> dict:
    """Build section rl: the shipped policies on every experiment, and their ``metrics.json``."""
    # lazy: a section's modules load when it runs: report --help and its checks load no numba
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
        for exp_name, exp, dist, at in EXPERIMENTS:
            m = compute_metrics(run_experiment(policy, exp, disturbance=dist, seed=100, disturbance_at=at))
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
    _policy_metrics(out.parent, ctx)
    return results


def _policy_metrics(root: Path, ctx: dict) -> None:
    """Write ``rl/<dir>/metrics.json`` of every shipped policy, as ``arm3dof evaluate --policy DIR`` writes it.

    The defaults of ``evaluate`` (every experiment, noise seed 0, dt 1 ms, the plant the policy
    was trained on), written under ``root`` beside the section's folder (``EXTRA_FILES``).
    """
    # lazy: a section's modules load when it runs: report --help and its checks load no numba
    from arm3dof.agents.evaluate import evaluate_policy
    from arm3dof.agents.policy import load_policy, read_policy_config

    shipped = ctx["committed"] / "rl"
    for path in sorted(shipped.glob("*/policy.npz")):
        config = read_policy_config(path.parent)
        doc, _ = evaluate_policy(load_policy(path.parent), plant=config["env_kwargs"].get("model", "thesis"), seed=0)
        target = root / "rl" / path.parent.name
        target.mkdir(parents=True, exist_ok=True)
        (target / "metrics.json").write_text(dumps_json(doc), encoding="utf-8")


def section_robustness(out: Path, ctx: dict) -> dict:
    """Build section robustness: model mismatch and the Monte Carlo of every controller of the comparison."""
    # lazy: a section's modules load when it runs: report --help and its checks load no numba
    from arm3dof.reports.robustness import build_robustness

    # every controller has a compiled law (cmpc's QP, the sampled laws, the policies): all are in the Monte Carlo
    ctrls = _controllers(ctx)
    return build_robustness(
        out, ctrls, n_plants=ctx.get("n_plants", 1000), mc_exclude=_not_kernel(ctrls), note=robust_design_note(ctx)
    )


def section_robust_tuning(out: Path, ctx: dict) -> dict:
    """Build section robust-tuning: the shipped robust GA design against the others on held-out plants."""
    # lazy: a section's modules load when it runs: report --help and its checks load no numba
    from arm3dof.reports.robust_tuning import ROBUST_LABEL, build_robust_tuning

    shipped = ctx["committed"] / "robust-tuning"
    if not (shipped / "result.json").exists():  # a custom --out: use the repository's shipped run
        shipped = DEFAULT_OUT / "robust-tuning"
    # Every controller of the comparison (MPC at 7.5 and at the torque edge, PID, cmpc, RL), but the sampled
    # laws (the robustness section has them) and the robust GA design, which this section evaluates already
    # under its own name.
    ctrls = _controllers(ctx)
    skip = set(_not_kernel(ctrls)) | {k for k in ctrls if k.endswith(SAMPLED_SUFFIX)} | {INTEGRAL_LABEL}
    ctrls = {k: v for k, v in ctrls.items() if k not in skip}
    return build_robust_tuning(
        out, shipped, ctrls, n_plants=ctx.get("n_plants", 1000), note=robust_design_note(ctx, ROBUST_LABEL)
    )


def section_tournament(out: Path, ctx: dict) -> dict:
    """Build section tournament: every design on held-out plants and seven references."""
    # lazy: a section's modules load when it runs: report --help and its checks load no numba
    from arm3dof.reports.tournament import build_tournament

    return build_tournament(out, ctx, n_plants=ctx.get("n_plants", 1000))


def section_index(out: Path, ctx: dict) -> dict:
    """Build ``reports/README.md``: what each section shows, and the headline numbers of the others."""
    root = out.parent if out.name == "_index" else out
    comp = ctx.get("comparison")
    if comp is not None:  # as results.json holds it (sorted keys), so that a check without comparison agrees
        comp = json.loads(dumps_json(comp))
    else:
        path = ctx["committed"] / "comparison" / "results.json"
        comp = json.loads(path.read_text()) if path.exists() else None
    ga = _ga_result(ctx)
    mpc = _mpc_result(ctx)
    lines = [
        "# arm3dof reports\n\n",
        "Everything here is generated by `arm3dof report` (a few minutes on 2 cores; `arm3dof report --check` "
        "regenerates into a temporary folder and compares every number with these files), except the trained RL "
        "policies (`rl/`, by `arm3dof train-rl`; their `metrics.json` are regenerated) and the shipped robust GA run "
        "(`robust-tuning/`, by the `tune-pid --plants` command it records; its `report.md` is re-rendered from its "
        "`result.json`).\n\n",
        md_table(
            ["report", "what it shows"],
            [
                ["[thesis/](thesis/README.md)", "every table of the thesis: thesis / ours / difference, with reasons"],
                ["[tune-pid/](tune-pid/report.md)", "the default `tune-pid` run (PIDGA reproduction)"],
                ["[tune-mpc/](tune-mpc/report.md)", "the omega0 search under the torque constraint, Table 4.1"],
                [
                    "[comparison/](comparison/README.md)",
                    "MPC vs PIDGA vs RL on step, ramp, sine, disturbance (at the torques and at chi)",
                ],
                [
                    "[rl/](rl/README.md), [rl-evaluation/](rl-evaluation/README.md)",
                    "the shipped RL policies, their curves and metrics",
                ],
                [
                    "[robustness/](robustness/README.md)",
                    "model mismatch and a 1000-plant Monte Carlo per controller: spec v1 and v2 (tracking and "
                    "rejection apart), the disturbance at the torques and at chi",
                ],
                [
                    "[robust-tuning/](robust-tuning/report.md), "
                    "[robust-tuning-evaluation/](robust-tuning-evaluation/README.md)",
                    "the shipped `tune-pid --plants` design (robust GA) and its evaluation on held-out plants, "
                    "with the ablation of its design variables",
                ],
                [
                    "[tournament/](tournament/README.md)",
                    "which controller for the uncertain arm: every design on held-out plants and several references, "
                    "spec v1 and v2 with intervals, threshold sensitivity, ablations",
                ],
            ],
        )
        + "\n",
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
            "\n"
            + md_table(
                ["step"] + [lab for _, lab in COMPARE_KEYS],
                [[name] + [_shown(k, r["summary"][k]) for k, _ in COMPARE_KEYS] for name, r in comp["step"].items()],
            )
        )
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
    "tournament": section_tournament,
    "index": section_index,
}


def _stamp(target: Path, name: str) -> None:
    """Record the project's commit and package versions in the section's JSON (skipped by --check)."""
    for fname in ("results.json", "result.json"):
        path = target / fname
        if name != "index" and path.exists():
            doc = json.loads(path.read_text())
            doc["commit"] = git_commit()
            doc.setdefault("versions", versions())
            write_json(path, doc)


def build(
    out: Path,
    only: list[str],
    committed: Path,
    n_plants: int = 1000,
    quiet: bool = False,
    spot: int | None = None,
    diffs: list[str] | None = None,
) -> dict[str, float]:
    """Regenerate ``only`` sections into ``out``; return the seconds each took.

    ``spot`` (a check only): the tournament re-runs that many seeded plants per reference and
    rebuilds its text from the committed per-plant outcomes; what the re-run finds different
    is appended to ``diffs``.
    """
    ctx: dict[str, Any] = {"committed": committed, "n_plants": n_plants}
    if spot is not None:
        ctx["spot"] = spot
    timing: dict[str, float] = {}
    for name in SECTIONS:
        if name not in only:
            continue
        if not quiet:  # a section runs for seconds to minutes: say which one is running
            print(f"report: {name} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        target = out if name == "index" else out / SECTION_DIRS.get(name, name)
        ctx[name] = RUNNERS[name](target, ctx)
        _stamp(target, name)
        timing[name] = time.perf_counter() - t0
        if not quiet:
            print(f"report: {name} done in {timing[name]:.1f} s", file=sys.stderr)
    if diffs is not None:
        diffs.extend(ctx.get("diffs", []))
    return timing


# --------------------------------------------------------------------------- check and write


def check_reports(
    out: Path, only: list[str], n_plants: int = 1000, quiet: bool = False, spot: int | None = None
) -> list[str]:
    """Regenerate ``only`` into a temporary folder and compare it with ``out``; the differences.

    ``spot``: the tournament's spot check (:func:`build`) instead of its full re-run.
    """
    if not out.exists():
        raise ValueError(f"--out {str(out)!r} does not exist: nothing to check against")
    diffs: list[str] = []
    with tempfile.TemporaryDirectory(prefix="arm3dof-report-") as tmp:
        build(Path(tmp), only, committed=out, n_plants=n_plants, quiet=quiet, spot=spot, diffs=diffs)
        return diffs + compare_trees(Path(tmp), out, only)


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
    check_inputs(out, only)
    out.mkdir(parents=True, exist_ok=True)
    with locked(out / "report"):
        lines = recover(out / "report") + recover(out / "provenance.json")  # a killed run's temporary files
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
            for pattern in EXTRA_FILES.get(name, ()):  # single files beside other commands' outputs
                for path in sorted(tmp_root.glob(pattern)):
                    rel = path.relative_to(tmp_root)
                    (out / rel).parent.mkdir(parents=True, exist_ok=True)
                    atomic_write_bytes(out / rel, path.read_bytes())
            written.append(name)
    finally:
        discard_stage(tmp_root)
    # a partial run (--only) keeps the other sections' timings from the last run that made them
    previous: dict = {}
    try:
        old = read_json(out / "provenance.json")
        previous = old.get("timing", {}) if isinstance(old, dict) and isinstance(old.get("timing"), dict) else {}
    except (OSError, ValueError):
        previous = {}
    merged = {**{k: v for k, v in previous.items() if k in SECTIONS and k not in timing}, **timing}
    write_json(out / "provenance.json", {"commit": git_commit(), "versions": versions(), "timing": merged})
    return timing
