"""Robustness beyond the thesis: model error and disturbance, which it claims but never tests.

(a) Controllers whose feedback linearization uses the thesis model, run on the physically
    consistent rigid-body plant (step and disturbance case).
(b) Monte Carlo: ``n_plants`` thesis-model plants per controller with link masses and the
    payload pulse amplitude each scaled by U(0.7, 1.3), viscous and Coulomb friction by
    U(0.5, 1.5), payload pulse + vibration noise on (one noise realisation per plant), all
    drawn from one seed; every controller sees the same plants and noise (common random
    numbers). The nominal model of every controller stays the thesis's default. Spec v1 is
    judged with the disturbance at the joint torques and again at chi.
(c) Spec v2 on the same plants, at both injection points (:mod:`arm3dof.reports.spec_v2`).
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from arm3dof._io import atomic_write_text, write_json
from arm3dof.distributed import LocalExecutor
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.model import ThesisModel
from arm3dof.reports.common import cdf_figure, fmt, md_table, save_figure, summary_stats
from arm3dof.reports.spec_v2 import VISCOUS_BINS, build_spec_v2
from arm3dof.reports.viscous_sweep import block_gain, sweep
from arm3dof.robust import evaluate_over_plants
from arm3dof.robust.evaluate import controller_chunks, outcomes, run_kernel_chunk
from arm3dof.robust.plants import SPEC, SPEC_TEXT, PlantSample, draw_plants


def _classical(ctrl) -> bool:
    """Tell whether ``ctrl`` is an MPC, PID or open-loop description (a frozen dataclass with a compiled law).

    For these a nominal model of None stands for the plant's.
    """
    return hasattr(ctrl, "kernel_law") and dataclasses.is_dataclass(ctrl)


def monte_carlo(
    controllers: dict[str, Any],
    n_plants: int = 1000,
    seed: int = 2022,
    q0: np.ndarray | None = None,
    drawn: PlantSample | None = None,
    disturbance_at: str = "torque",
) -> dict[str, dict]:
    """Run every controller on the same ``n_plants`` plants (:func:`arm3dof.robust.evaluate_over_plants`).

    ``q0`` (n_plants, 3): perturbed initial angles.
    ``drawn``: the ``draw_plants(n_plants, seed)`` result when the caller already has it;
    ``disturbance_at``: where the plants' tables enter (``"torque"`` or ``"chi"``).
    """
    sample = draw_plants(n_plants, seed) if drawn is None else drawn
    nominal = ThesisModel()
    executor = LocalExecutor()
    out: dict[str, dict] = {}
    for name, ctrl in controllers.items():
        if _classical(ctrl) and ctrl.model is None:
            ctrl = _with_nominal(ctrl, nominal)
        ev = evaluate_over_plants(
            ctrl, n_plants, seed, sample=sample, q0=q0, disturbance_at=disturbance_at, executor=executor
        )
        out[name] = {
            key: getattr(ev, key)
            for key in (
                "iae",
                "overshoot",
                "settling_time",
                "peak_torque",
                "saturated_fraction",
                "diverged",
                "meets_spec",
            )
        }
        out[name]["viscous_factor"] = ev.draws[:, 4]
    return out


def _with_nominal(ctrl, nominal):
    return dataclasses.replace(ctrl, model=nominal)


#: [rad] standard deviation of the initial-angle perturbation of the sensitivity replicas
PERTURBATION = 1e-9
N_REPLICAS = 6
PERTURBATION_SEED = 7


def perturbations(n: int, seed: int = PERTURBATION_SEED) -> np.ndarray:
    """(n, 3) initial angles N(0, PERTURBATION^2): a change in the 9th decimal, far below any sensor."""
    return np.random.default_rng(seed).normal(0.0, PERTURBATION, size=(n, 3))


def _sensitive(values: list[float]) -> bool:
    """Tell whether a figure is sensitive: replicas a billionth of a radian apart disagree beyond rounding."""
    v = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(v)):
        return bool(np.any(np.isfinite(v)))
    return bool(v.max() - v.min() > 1e-3 + 1e-2 * abs(v[0]))


def _cell(values: list[float]) -> tuple[str, dict | None]:
    """Format the nominal value, with the replicas' range and a dagger when the figure is sensitive."""
    if not _sensitive(values):
        return fmt(values[0]), None
    finite = [x for x in values if np.isfinite(x)]
    lo, hi = (min(finite), max(finite)) if finite else (float("nan"), float("nan"))
    return f"{fmt(values[0])} [{fmt(lo)}, {fmt(hi)}]†", {"nominal": values[0], "min": lo, "max": hi}


def build_robustness(
    out: Path,
    controllers: dict[str, Any],
    n_plants: int = 1000,
    seed: int = 2022,
    mc_exclude: tuple[str, ...] = (),
    note: str = "",
) -> dict:
    """Write the robustness section into ``out``; ``note`` (Markdown) is printed under the introduction."""
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {"config": {"n_plants": n_plants, "seed": seed, "spec": SPEC, "spec_text": SPEC_TEXT}}
    # (a) model mismatch: thesis-model controllers on the rigid-body plant
    mismatch_rows = []
    mismatch = {}
    nominal = ThesisModel()
    columns = (
        ("iae", lambda m: m["iae"]),
        ("overshoot", lambda m: max(j["overshoot"] for j in m["joints"])),
        ("undershoot", lambda m: max(j["undershoot"] for j in m["joints"])),
        ("settling_time", lambda m: max(j["settling_time"] for j in m["joints"])),
        ("final_error", lambda m: max(abs(j["steady_state_error"]) for j in m["joints"])),
        ("peak_torque", lambda m: max(abs(v) for v in m["torque"]["peak"])),
    )
    sensitivity: dict[str, dict] = {}
    replicas = perturbations(N_REPLICAS)
    for name, ctrl in controllers.items():
        # a design's own nominal model (e.g. a friction fraction) is kept; None means the thesis default
        c = _with_nominal(ctrl, nominal) if _classical(ctrl) and ctrl.model is None else ctrl
        for case, dist in (("step", "none"), ("disturbance", "both")):
            for plant in ("thesis", "rigid_body"):
                m = compute_metrics(run_experiment(c, "step", plant=plant, disturbance=dist, seed=100))
                key = f"{name}/{case}/{plant}"
                mismatch[key] = m
                others = [
                    compute_metrics(run_experiment(c, "step", plant=plant, disturbance=dist, seed=100, q0=d))
                    for d in replicas
                ]
                row = [name, case, plant]
                for col, get in columns:
                    text, spread = _cell([get(m)] + [get(o) for o in others])
                    row.append(text)
                    if spread is not None:
                        sensitivity.setdefault(key, {})[col] = spread
                mismatch_rows.append(row)
    results["model_mismatch"] = mismatch
    results["sensitivity"] = {
        "perturbation_rad": PERTURBATION,
        "replicas": N_REPLICAS,
        "seed": PERTURBATION_SEED,
        "model_mismatch": sensitivity,
    }
    in_mc = {k: v for k, v in controllers.items() if k not in mc_exclude}
    drawn = draw_plants(n_plants, seed)  # once: both Monte Carlos run on the same plants and noise
    mc = monte_carlo(in_mc, n_plants, seed, drawn=drawn)
    mc_perturbed = monte_carlo(in_mc, n_plants, seed, q0=perturbations(n_plants, PERTURBATION_SEED + 1), drawn=drawn)
    rows = []
    summary = {}
    for name, r in mc.items():
        s: dict[str, Any] = {k: summary_stats(r[k]) for k in ("iae", "overshoot", "settling_time", "peak_torque")}
        s["share_meeting_spec"] = float(np.mean(r["meets_spec"]))
        s["share_saturating"] = float(np.mean(r["saturated_fraction"] > 0))
        s["diverged"] = int(np.sum(r["diverged"]))
        s["share_meeting_spec_by_viscous_bin"] = {}
        for lo, hi in itertools.pairwise(VISCOUS_BINS):
            sel = (r["viscous_factor"] >= lo) & (r["viscous_factor"] < hi)
            s["share_meeting_spec_by_viscous_bin"][f"{lo:g}-{hi:g}"] = [
                int(np.sum(r["meets_spec"][sel])),
                int(np.sum(sel)),
            ]
        rp = mc_perturbed[name]
        s["perturbed"] = {k: summary_stats(rp[k]) for k in ("iae", "overshoot", "settling_time", "peak_torque")}
        s["perturbed"]["share_meeting_spec"] = float(np.mean(rp["meets_spec"]))
        s["verdicts_changed_by_perturbation"] = int(np.sum(rp["meets_spec"] != r["meets_spec"]))
        summary[name] = s
        for k in ("iae", "overshoot", "settling_time", "peak_torque"):
            cells = []
            for q in ("p5", "median", "p95", "max"):
                text, _ = _cell([s[k][q], s["perturbed"][k][q]])
                cells.append(text)
            rows.append([name, k, *cells])
    results["monte_carlo"] = summary
    # spec v1 again with the tables entering at chi (where the thesis's diagram adds them)
    mc_chi = monte_carlo(in_mc, n_plants, seed, drawn=drawn, disturbance_at="chi")
    results["monte_carlo_chi"] = {
        name: {
            **{k: summary_stats(r[k]) for k in ("iae", "overshoot", "settling_time", "peak_torque")},
            "share_meeting_spec": float(np.mean(r["meets_spec"])),
            "share_saturating": float(np.mean(r["saturated_fraction"] > 0)),
            "diverged": int(np.sum(r["diverged"])),
        }
        for name, r in mc_chi.items()
    }
    v1_points_rows = [
        [
            name,
            f"{100 * summary[name]['share_meeting_spec']:.1f} %",
            f"{100 * c['share_meeting_spec']:.1f} %",
            f"{100 * summary[name]['share_saturating']:.1f} % / {100 * c['share_saturating']:.1f} %",
            f"{summary[name]['diverged']} / {c['diverged']}",
            f"{fmt(summary[name]['overshoot']['median'])} / {fmt(c['overshoot']['median'])}",
        ]
        for name, c in results["monte_carlo_chi"].items()
    ]

    results["spec_v2"], v2_text = build_spec_v2(out, in_mc, drawn, seed)

    kernel_ctrls = {k: v for k, v in controllers.items() if _classical(v)}
    sweep_result = sweep(kernel_ctrls, SPEC)
    gain = block_gain()
    results["viscous_sweep"] = {"block_gain": gain, **sweep_result}
    share_rows = [
        [
            n,
            f"{100 * s['share_meeting_spec']:.1f} %",
            *(f"{k} / {n}" for k, n in s["share_meeting_spec_by_viscous_bin"].values()),
            f"{100 * s['share_saturating']:.1f} %",
            str(s["diverged"]),
            f"{100 * s['perturbed']['share_meeting_spec']:.1f} % ({s['verdicts_changed_by_perturbation']})",
        ]
        for n, s in summary.items()
    ]

    # empirical CDFs, log x where a metric spans two decades or more (diverged plants' outliers)

    fig = cdf_figure(
        {name: SimpleNamespace(**r) for name, r in mc.items()},
        f"Monte Carlo over {n_plants} perturbed plants (disturbance on): empirical CDFs",
    )
    save_figure(fig, out / "monte_carlo.png")

    text = (
        "# Robustness (beyond the thesis)\n\n"
        "The thesis claims robustness but never tests it. Every classical controller linearizes with the thesis model "
        "at its default parameters; the RL policies were trained on the thesis model (the FL one linearizes with it). "
        "The RL policies run in compiled float64 code, with the policy inside the simulation loop (no torch), so "
        "every figure here is the same on every x86-64 CPU.\n\n"
        f"**Sensitivity.** A closed loop near a stability boundary turns a last-digit difference into another "
        f"settling time. The figures of (a) and (b) are therefore recomputed from initial angles perturbed by N(0, "
        f"({PERTURBATION:g} rad)^2) (seeded): {N_REPLICAS} replicas of every run in (a), where the bracket gives "
        "the range over the run and its replicas; one whole replica of the Monte Carlo in (b), where the bracket "
        "holds just the two values (the run and its replica), not a range. A figure marked † changes beyond "
        "rounding under that perturbation, and only the bracket, not the single value, is a result. Unmarked "
        "figures of (a) and (b) agree to within 0.001 + 1 % across the replicas. Spec v1 at chi and spec v2 (c) "
        "are single runs, not checked this way: their figures carry no mark either way.\n\n"
        + note
        + "## (a) Model mismatch: thesis-model controllers on the rigid-body plant\n\n"
        "Step from rest to (pi/2, -pi/6, -pi/4); 'disturbance' adds the 8 N m pulse (5-5.5 s) and noise (seed 100), 10 s.\n\n"
        + md_table(
            [
                "controller",
                "case",
                "plant",
                "IAE",
                "max overshoot [%]",
                "max undershoot [%]",
                "max settling [s]",
                "max |e(T)| [rad]",
                "peak |tau| [N m]",
            ],
            mismatch_rows,
        )
        + f"\n## (b) Monte Carlo: {n_plants} plants per controller, seed {seed}\n\n"
        + (
            f"Not in the Monte Carlo: {', '.join(mc_exclude)}, which has no compiled law (a Python loop per plant; "
            "`arm3dof robustness --controller` runs it).\n\n"
            if mc_exclude
            else ""
        )
        + "Link masses and payload pulse amplitude x U(0.7, 1.3), viscous and Coulomb friction x U(0.5, 1.5), pulse + "
        "noise on, 10 s; the same plants and noise for every controller. Overshoot and settling time are the kernel's "
        "sample-based estimates (largest excursion past the target; last sample outside the 2 % band, plus one step).\n\n"
        + md_table(["controller", "metric", "p5", "median", "p95", "max"], rows)
        + f"\nSpecification: {SPEC_TEXT}.\n\n"
        + md_table(
            [
                "controller",
                "plants meeting the spec",
                *(f"viscous factor [{lo:g}, {hi:g})" for lo, hi in itertools.pairwise(VISCOUS_BINS)),
                "plants saturating",
                "diverged",
                "meeting the spec, perturbed (verdicts changed)",
            ],
            share_rows,
        )
        + _finding(sweep_result, gain)
        + "\n![Monte Carlo: empirical CDFs (log x where a metric spans decades)](monte_carlo.png)\n\n"
        + "**Spec v1 at both injection points.** The same plants and tables, entering at the joint torques (above) "
        "and at chi (where the thesis's diagram adds them; `disturbance_at`, see (c)):\n\n"
        + md_table(
            [
                "controller",
                "meets v1, torque",
                "meets v1, chi",
                "plants saturating, torque / chi",
                "diverged, torque / chi",
                "median max overshoot [%], torque / chi",
            ],
            v1_points_rows,
        )
        + v2_text
        + "\nRegenerate with `arm3dof report --only robustness`.\n"
    )
    atomic_write_text(out / "README.md", text)
    write_json(out / "results.json", results)
    return results


def _failure_text(entry: dict, factors: list[float]) -> str:
    fails = [f for f, x in zip(factors, entry["fails"]) if x]
    if not fails:
        return "passes everywhere"
    why = []
    for key in ("diverged", "saturated", "final_error", "overshoot"):
        hit = [f for f, x in zip(factors, entry["reasons"][key]) if x]
        if hit:
            why.append(f"{key.replace('_', ' ')} at {min(hit):g}-{max(hit):g}")
    return f"fails up to {entry['largest_failing_factor']:g} ({'; '.join(why)})"


def _finding(sw: dict, gain: dict) -> str:
    factors = sw["factors"]
    rows = []
    for name, e in sw.items():
        if name == "factors":
            continue
        rows.append(
            [
                name,
                _runaway_text(e["linear_runaway_factor"]),
                _failure_text(e["no_pulse"], factors),
                _failure_text(e["pulse"], factors),
            ]
        )
    step = factors[1] - factors[0]
    mpc = next((e for k, e in sw.items() if k.startswith("MPC (omega0 = 7.5")), None)
    text = (
        "\n**Finding: where the FL-based controllers fail as friction falls, and why.** Feedback linearization "
        "cancels the *nominal* viscous torque 2.66 qd; on a plant with the factor f of it the surplus (1 - f) 2.66 qd "
        "is a torque the controller does not see, and it reaches the joints through M^-1: near the target the loop "
        "is qdd = -Kp e - (Kd - (1 - f) Fv M^-1) qd (+ Ki int e). Joints 2 and 3 are coupled (at the target m23 = "
        f"{gain['m23']:.4f} > m33 = {gain['m33']:.4f} kg m^2), so the gain that removes damping is not 1/m33 = "
        f"{gain['inv_m33']:.1f} but the largest eigenvalue of the 2x2 block of M^-1, {gain['block_eig_max']:.2f} "
        "/(kg m^2). The table gives, per controller, the factor below which that linearised 9-state loop at the target "
        "is unstable, and a sweep of f (nominal masses and Coulomb friction, 10 s, step "
        f"{step:g}; `arm3dof.reports.viscous_sweep`) with and without the 8 N m pulse at the joints, judged by the "
        "spec above:\n\n"
        + md_table(["controller", "linear runaway below f =", "sweep, no pulse", "sweep, with the pulse"], rows)
    )
    if mpc is not None:
        text += (
            f"\nWithout the pulse MPC runs away (into saturation, off target) only below about "
            f"{mpc['no_pulse']['largest_failing_factor']:g}, near its linear runaway factor "
            f"{mpc['linear_runaway_factor']:.3f} (M^-1 varies along the path). With the pulse it fails up to "
            f"{mpc['pulse']['largest_failing_factor']:g}: there the loop is stable but less damped, and the pulse "
            "response, which lower damping amplifies, drives the torque into saturation and the excursion past the "
            "spec. So no single viscous factor separates passing from failing plants in the Monte Carlo: the pass rates "
            "above are split into descriptive bins, and the failure band depends on the controller's Kd (the PIDGA "
            "rows have their own) and on whether the pulse is on. "
        )
    text += (
        "Over-estimating friction is far more dangerous than under-estimating it. Neither controller has integral "
        "action worth the name (MPC none, PIDGA Ki <= 0.3), so mass errors leave steady-state gravity errors; the "
        "spec's 0.05 rad allows for that. A raw-torque RL policy cancels nothing and is not exposed to this; a policy "
        "acting through feedback linearization inherits it, and with chi up to 300 rad/s^2 it also commands beyond "
        "the limit by design, which the spec's no-saturation clause counts against it.\n"
    )
    return text


# --------------------------------------------------------------------------- sampled (RL) controllers


def _runaway_text(factor: float) -> str:
    # NaN: the linearised loop is stable even without any plant friction (f = 0)
    return "none (stable down to f = 0)" if not np.isfinite(factor) else f"{factor:.3f}"


def monte_carlo_sampled(
    policy,
    plants,
    tables: np.ndarray,
    x0: np.ndarray | None = None,
    disturbance_at: str = "torque",
) -> dict:
    """Run the Monte Carlo of a sampled controller (an RL policy or a ``SampledLaw``) on ``plants``.

    Every plant runs with its ``tables`` and the controller inside one compiled loop, torque
    held per control period (:func:`arm3dof.robust.evaluate.run_kernel_chunk`). Each plant's
    run is independent of the others and of the thread it runs on.
    """
    N = len(plants)
    if any(p.name != "thesis" for p in plants):
        raise ValueError("monte_carlo_sampled runs thesis-model plants (arm3dof.robust.draw_plants)")
    fn, chunks = controller_chunks(policy, N, N)
    if fn is not run_kernel_chunk or not chunks[0]["law"].sampled:
        raise TypeError(f"monte_carlo_sampled runs RL policies and sampled laws, not {policy!r}")
    shared = {"params": np.stack([p.params.to_array() for p in plants]), "tables": np.ascontiguousarray(tables)}
    if x0 is not None:
        shared["q0"] = np.ascontiguousarray(x0, dtype=np.float64)
    o = outcomes(fn(shared, {**chunks[0], "disturbance_at": disturbance_at}))
    return {
        k: o[k]
        for k in ("iae", "overshoot", "settling_time", "peak_torque", "saturated_fraction", "diverged", "meets_spec")
    }
