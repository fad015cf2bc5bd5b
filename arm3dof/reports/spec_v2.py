"""The robustness report's spec v2 part: tracking and rejection judged apart, at both injection points.

Runs :func:`arm3dof.robust.evaluate_spec_v2` for every Monte Carlo controller on the plants
the spec v1 Monte Carlo uses (same draws, same noise), with the disturbance at the joint
torques and at chi, and writes the tables, the empirical CDFs and a computed explanation of
why the two injection points differ (:func:`joint_pulse_response`).
"""

from __future__ import annotations

import io
import itertools
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from arm3dof._io import dumps_json
from arm3dof.model import ThesisModel
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.reports.common import cdf_figure, fmt, md_table, save_figure
from arm3dof.robust.plants import DRAW_COLUMNS, PlantSample
from arm3dof.robust.spec_v2 import SPEC_V2, SPEC_V2_TEXT, SpecV2Result, evaluate_spec_v2, worst_joint

__all__ = ["POINTS", "VISCOUS_BINS", "build_spec_v2", "joint_pulse_response", "spec_v2_files", "spec_v2_summary"]

#: the injection points, in the order the report lists them
POINTS = ("torque", "chi")
#: viscous-factor bins of the Monte Carlo pass rates (descriptive quarters of U(0.5, 1.5), not boundaries)
VISCOUS_BINS = (0.5, 0.75, 1.0, 1.25, 1.5)
_CDF_LABELS = {
    "overshoot": "tracking: max overshoot [%]",
    "settling_time": "tracking: max settling time [s]",
    "peak_deflection": "rejection: max peak deflection [rad]",
    "recovery_time": "rejection: max recovery time [s]",
}


def _quantile(values: np.ndarray, q: float) -> float:
    """Return an observed value at percentile ``q`` (inverted CDF, no interpolation): +inf stays visible."""
    return float(np.percentile(values, q, method="inverted_cdf"))


def joint_pulse_response(omega0: float = 7.5) -> dict[str, Any]:
    """Show why the injection point matters, at the target on the nominal arm.

    The acceleration an 8 N m joint pulse gives, M^-1 (8, 8, 8), against the 8 rad/s^2 at
    chi, and the static deflections a / omega0^2 of MPC's loop
    (qdd = -omega0^2 e - 2 xi omega0 qd + a).
    """
    M = ThesisModel().inertia(np.asarray(THESIS_TARGET, dtype=np.float64))
    # M is block diagonal (m11; the 2x2 block of joints 2-3): the kernel's block solve, written out
    det = M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1]
    accel = np.array([8.0 / M[0, 0], (M[2, 2] * 8.0 - M[1, 2] * 8.0) / det, (M[1, 1] * 8.0 - M[2, 1] * 8.0) / det])
    return {
        "omega0": omega0,
        "accel_from_torque": accel.tolist(),
        "accel_at_chi": [8.0, 8.0, 8.0],
        "static_deflection_torque": (accel / omega0**2).tolist(),
        "static_deflection_chi": [8.0 / omega0**2] * 3,
    }


def spec_v2_summary(r: SpecV2Result) -> dict[str, Any]:
    """Return ``r``'s ``--spec v2 --json`` document plus the worst joint's median and p95 of each metric."""
    doc = r.summary()
    doc["worst_joint_quantiles"] = {
        key: {q: _quantile(worst_joint(getattr(r, key)), p) for q, p in (("median", 50), ("p95", 95))}
        for key in ("overshoot", "settling_time", "tracking_error", "peak_deflection", "recovery_time", "final_error")
    }
    return doc


def _rows(results: dict[str, SpecV2Result], docs: dict[str, dict]) -> list[list[str]]:
    """Build the table rows from each controller's :func:`spec_v2_summary` (and its per-plant time at the limit)."""
    rows = []
    for name, r in results.items():
        d = docs[name]
        q = d["worst_joint_quantiles"]
        rows.append(
            [
                name,
                f"{100 * d['pass_rate']:.1f} %",
                f"{100 * d['tracking_pass_rate']:.1f} %",
                f"{100 * d['rejection_pass_rate']:.1f} %",
                *(f"{fmt(q[k]['median'])} / {fmt(q[k]['p95'])}" for k in _CDF_LABELS),
                str(d["saturated_plants"]),
                str(d["at_limit_plants"]),
                f"{100 * _quantile(r.time_at_limit_fraction, 50):.2f} %",
                str(d["diverged_plants"]),
            ]
        )
    return rows


def build_spec_v2(out: Path, controllers: dict[str, Any], sample: PlantSample, seed: int) -> tuple[dict, str]:
    """Evaluate, write the CDF figures into ``out``; returns (results.json part, README text)."""
    results: dict[str, dict[str, SpecV2Result]] = {
        at: {name: evaluate_spec_v2(c, sample=sample, seed=seed, disturbance_at=at) for name, c in controllers.items()}
        for at in POINTS
    }
    n = len(sample.plants)
    for at in POINTS:
        worst = {
            name: SimpleNamespace(**{k: worst_joint(getattr(r, k)) for k in _CDF_LABELS})
            for name, r in results[at].items()
        }
        fig = _cdf(worst, f"Spec v2 over {n} plants, disturbance at {at}: empirical CDFs (worst joint)")
        save_figure(fig, out / f"spec_v2_{at}.png")
    pulse = joint_pulse_response()
    head = [
        "controller",
        "meets v2",
        "tracking",
        "rejection",
        "max overshoot [%] p50 / p95",
        "max settling [s] p50 / p95",
        "max peak deflection [rad] p50 / p95",
        "max recovery [s] p50 / p95",
        "plants commanding > limit",
        "plants at the limit",
        "time at limit, median",
        "diverged",
    ]
    tr, rj = SPEC_V2["tracking"], SPEC_V2["rejection"]
    text = (
        f"\n## (c) Spec v2: step tracking and disturbance rejection judged apart, at both injection points\n\n"
        "Spec v1 (above, unchanged for comparability) judges one disturbed step: its overshoot mixes the step "
        "response with the pulse response and is normalised by the step size (joint 2's is 0.52 rad), and any "
        "commanded torque beyond 40 N m fails it. Spec v2 (`arm3dof.robust.spec_v2`) runs two experiments on the "
        "same plants and the same disturbance tables:\n\n"
        f"- **tracking**: the step from rest, {tr['seconds']:g} s, the plant's noise only (the pulse starts at 5 s). "
        "Overshoot and settling time (2 % band) are python-control's `step_info` of each joint's response about its "
        "own final value, as MATLAB's `stepinfo(y, t)`; the error left at 5 s against the target is judged apart. "
        "A response still moving at 5 s settles, by that definition, only at its last samples, so it fails the "
        "settling bound;\n"
        f"- **rejection**: at rest at the target, holding it, {rj['seconds']:g} s, the plant's pulse (x its payload "
        "factor, 5-5.5 s) and noise. From the pulse onset: the peak deflection |q - q(5 s)| in rad, the recovery "
        f"time until the arm stays within {rj['recovery_band']:g} rad of q(5 s), and |e(10 s)| against the target.\n\n"
        f"Spec v2: {SPEC_V2_TEXT}. The thresholds are this project's choice (the thesis states none): about twice "
        "the nominal designs' settling time, and a deflection and recovery that the nominal designs meet with "
        "margin when the pulse enters at chi. Saturation is not judged: the plant clips the torque, and every "
        "controller's commanded excess and time at the limit are counted the same way (`arm3dof.metrics`).\n\n"
        "**Injection points.** 'torque' adds the table to the joint torques, as the thesis's eq. 3.75 says; 'chi' "
        "adds it to the synthetic control, where the thesis's diagram adds it (it reproduces section 6.1; see "
        "../thesis/README.md), so that under exact linearization qdd = chi + d. Both run on every plant, for every "
        "controller; for a raw-torque policy 'chi' means the torque M_nom(q) d of the thesis's nominal model. "
        f"Why they differ so much: at the target, M^-1 (8, 8, 8) N m = "
        f"({', '.join(fmt(a) for a in pulse['accel_from_torque'])}) rad/s^2, against 8 rad/s^2 on every joint at "
        f"chi; MPC's loop at omega0 = {pulse['omega0']:g} turns them into static deflections of "
        f"({', '.join(fmt(a) for a in pulse['static_deflection_torque'])}) rad against "
        f"{fmt(pulse['static_deflection_chi'][0])} rad. The wrist (m33 = {fmt(ThesisModel().inertia(np.asarray(THESIS_TARGET))[2, 2])} "
        "kg m^2) is what an 8 N m joint pulse throws furthest.\n\n"
    )
    docs = {at: {name: spec_v2_summary(r) for name, r in results[at].items()} for at in POINTS}
    for at in POINTS:
        text += f"### Disturbance at {at}\n\n" + md_table(head, _rows(results[at], docs[at]))
        text += f"\n![Spec v2, disturbance at {at}: empirical CDFs](spec_v2_{at}.png)\n\n"
    text += _findings(results)
    text += _viscous_table(results["torque"], np.asarray(sample.draws)[:, 4])
    doc = {
        "spec": {**SPEC_V2, "text": SPEC_V2_TEXT},
        "pulse_response": pulse,
        **docs,
    }
    return doc, text


def _viscous_table(results: dict[str, SpecV2Result], viscous: np.ndarray) -> str:
    """Tracking pass counts per viscous-factor bin: where the FL loop's damping goes (see the v1 finding)."""
    bins = list(itertools.pairwise(VISCOUS_BINS))
    rows = []
    for name, r in results.items():
        cells = []
        for lo, hi in bins:
            sel = (viscous >= lo) & (viscous < hi)
            cells.append(f"{int(np.sum(r.meets_tracking[sel]))} / {int(np.sum(sel))}")
        rows.append([name, *cells])
    head = ["controller", *(f"viscous factor [{lo:g}, {hi:g})" for lo, hi in bins)]
    return (
        "\n**Tracking by viscous factor** (plants passing the tracking part / plants in the bin, disturbance at the "
        "torque). The feedback linearization cancels the nominal 2.66 qd: a plant with less friction is left with "
        "less damping (overshoot, and no settling where it runs away), one with more is overdamped and settles "
        "slowly; and a mass error leaves a gravity error that only integral action removes (the |e(5 s)| bound). "
        "So the laws without integral action pass mostly near the nominal factor:\n\n" + md_table(head, rows)
    )


def _cdf(worst: dict[str, Any], title: str):
    return cdf_figure(worst, title, labels=_CDF_LABELS)


def _findings(results: dict[str, dict[str, SpecV2Result]]) -> str:
    """Write computed sentences: who passes which part where (no number is written by hand)."""
    lines = []
    for at in POINTS:
        best_rej = max(results[at].items(), key=lambda kv: float(np.mean(kv[1].meets_rejection)))
        best_trk = max(results[at].items(), key=lambda kv: float(np.mean(kv[1].meets_tracking)))
        lines.append(
            f"- At {at}: the best rejection is {best_rej[0]}'s ({100 * np.mean(best_rej[1].meets_rejection):.1f} % of "
            f"plants), the best tracking {best_trk[0]}'s ({100 * np.mean(best_trk[1].meets_tracking):.1f} %)."
        )
    torque, chi = results["torque"], results["chi"]
    for name in torque:
        t_trk, c_trk = np.mean(torque[name].meets_tracking), np.mean(chi[name].meets_tracking)
        t_rej, c_rej = np.mean(torque[name].meets_rejection), np.mean(chi[name].meets_rejection)
        lines.append(
            f"- {name}: tracking {100 * t_trk:.1f} % / {100 * c_trk:.1f} % (torque / chi), rejection "
            f"{100 * t_rej:.1f} % / {100 * c_rej:.1f} %."
        )
    return (
        "**What spec v2 shows.** Tracking barely depends on the injection point (before 5 s only the noise acts); "
        "rejection depends on it entirely.\n\n" + "\n".join(lines) + "\n"
    )


def spec_v2_files(r: SpecV2Result, draws: np.ndarray, title: str) -> dict[str, bytes]:
    """Return the files of one spec v2 evaluation as bytes, as ``arm3dof robustness --spec v2 --out`` writes them.

    ``robustness.json`` (the ``--spec v2 --json`` document), ``plants.csv`` (per plant and
    joint) and ``cdf.png``.
    """
    import matplotlib.pyplot as plt

    per_joint = ("overshoot", "settling_time", "tracking_error", "peak_deflection", "recovery_time", "final_error")
    head = ["plant", *(f"{k}_{j + 1}" for k in per_joint for j in range(3))]
    head += ["saturated_fraction", "time_at_limit_fraction", "diverged", "meets_tracking", "meets_rejection"]
    head += [f"factor_{c}" for c in DRAW_COLUMNS]
    lines = [",".join(head)]
    for i in range(r.n_plants):
        row = [str(i)] + [repr(float(getattr(r, k)[i, j])) for k in per_joint for j in range(3)]
        row += [repr(float(r.saturated_fraction[i])), repr(float(r.time_at_limit_fraction[i]))]
        row += [str(int(x)) for x in (r.diverged[i], r.meets_tracking[i], r.meets_rejection[i])]
        row += [repr(float(x)) for x in draws[i]]
        lines.append(",".join(row))
    worst = SimpleNamespace(**{k: worst_joint(getattr(r, k)) for k in _CDF_LABELS})
    fig = _cdf({title: worst}, f"Spec v2 over {r.n_plants} plants (seed {r.seed}), disturbance at {r.disturbance_at}")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    return {
        "robustness.json": dumps_json(spec_v2_summary(r)).encode(),
        "plants.csv": ("\n".join(lines) + "\n").encode(),
        "cdf.png": buf.getvalue(),
    }
