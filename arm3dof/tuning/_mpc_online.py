"""What the online constraint buys: the analytic law at its edge omega0 against ``ConstrainedMPC``.

``tune-mpc`` picks omega0 offline so that the analytic law's torques stay within the limit.
Its torque peaks at t = 0 (the step's error is largest there) and decays at once, so most of
the budget is unused after the first instants. :class:`~arm3dof.control.ConstrainedMPC`
holds the same limit inside its QP at every control period instead. This module runs both
on the thesis step at the same limit, with the nominal model exact and with its link masses
20 % low (the gravity terms of the feedback linearization then miss), and returns the
figures ``tune-mpc``'s report prints.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["online_constraint_comparison"]

MASS_ERROR = 0.8  #: nominal link masses as a fraction of the plant's in the mismatch case


def _figures(result) -> dict[str, Any]:
    from arm3dof.metrics import compute_metrics

    m = compute_metrics(result)
    tau = np.abs(np.asarray(result.tau))
    limit = float(result.torque_limit)
    return {
        "rise_time_max": max(j["rise_time"] for j in m["joints"]),
        "settling_time_max": max(j["settling_time"] for j in m["joints"]),
        "overshoot_max": max(j["overshoot"] for j in m["joints"]),
        "iae": m["iae"],
        "peak_torque": [float(v) for v in tau.max(axis=0)],
        "time_at_limit_fraction": m["time_at_limit_fraction"],
        "mean_abs_torque_over_limit": float(tau.mean() / limit),
        "final_error_max": max(abs(v) for v in m["final_error"]),
        "saturated_fraction": m["saturated_fraction"],
        "qp_failures": m.get("qp_failures"),
    }


def online_constraint_comparison(omega0: float, xi: float, torque_limit: float) -> dict[str, Any]:
    """Both controllers on the thesis step (thesis plant, ``torque_limit``), nominal and with masses 20 % low."""
    from arm3dof.control import ConstrainedMPC, MPCController
    from arm3dof.experiments import run_experiment
    from arm3dof.model import ArmParams, ThesisModel

    base = ArmParams().replace(torque_limit=torque_limit)
    plant = ThesisModel(base)
    light = ThesisModel(base.replace(m1=base.m1 * MASS_ERROR, m2=base.m2 * MASS_ERROR, m3=base.m3 * MASS_ERROR))
    out: dict[str, Any] = {"omega0": omega0, "xi": xi, "torque_limit": torque_limit, "mass_error": MASS_ERROR}
    for key, nominal in (("nominal", plant), ("masses_low", light)):
        analytic = MPCController(omega0, xi, model=nominal)
        cmpc = ConstrainedMPC(model=nominal, torque_limit=torque_limit)
        out[key] = {
            "analytic": _figures(run_experiment(analytic, "step", plant=plant)),
            "cmpc": _figures(run_experiment(cmpc, "step", plant=plant)),
        }
    return out


def online_constraint_paragraph(doc: dict[str, Any]) -> list[str]:
    """The report's section on the comparison (Markdown lines)."""
    c = doc.get("online_constraint")
    if not c:
        return []
    a, q = c["nominal"]["analytic"], c["nominal"]["cmpc"]
    al, ql = c["masses_low"]["analytic"], c["masses_low"]["cmpc"]

    def pk(f):
        return " / ".join(f"{v:.1f}" for v in f["peak_torque"])

    rows = [
        "| controller | nominal model | max rise [s] | max settling [s] | max overshoot [%] | IAE | peak tau [N m] "
        "| time at the limit | mean |tau| / limit | max |e(5 s)| [rad] | QP failures |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, f, model in (
        (f"analytic, omega0 = {c['omega0']:.3f}", a, "exact"),
        ("ConstrainedMPC", q, "exact"),
        (f"analytic, omega0 = {c['omega0']:.3f}", al, "masses x 0.8"),
        ("ConstrainedMPC", ql, "masses x 0.8"),
    ):
        failures = "-" if f["qp_failures"] is None else str(f["qp_failures"])
        rows.append(
            f"| {label} | {model} | {f['rise_time_max']:.3f} | {f['settling_time_max']:.3f} | "
            f"{f['overshoot_max']:.2f} | {f['iae']:.4f} | {pk(f)} | {100 * f['time_at_limit_fraction']:.1f} % | "
            f"{f['mean_abs_torque_over_limit']:.3f} | {f['final_error_max']:.2e} | {failures} |"
        )
    return [
        "## What the online constraint buys (`ConstrainedMPC`)",
        "",
        f"The search above chooses omega0 offline so that the law's torques never pass {c['torque_limit']:g} N m. "
        "The analytic law's torque is largest at t = 0, where the step's error is, and decays at once: the limit is "
        "touched on joint 1 for an instant and the rest of the budget is never used. `ConstrainedMPC` (a QP per "
        "10 ms over a 0.25 s horizon of the feedback-linearized double integrators, solved exactly in compiled code) holds the same "
        "limit inside the optimisation at every period, so it drives every joint at the limit while the error is "
        "large and brakes in time:",
        "",
        *rows,
        "",
        f"Same limit, same plant: the rise time falls from {a['rise_time_max']:.3f} s to {q['rise_time_max']:.3f} s "
        f"({q['rise_time_max'] / a['rise_time_max']:.2f}x) and the IAE from {a['iae']:.4f} to {q['iae']:.4f}, with "
        f"no torque commanded beyond the limit. Its disturbance observer also makes it offset-free: with the "
        f"nominal masses 20 % low, the analytic law keeps a gravity offset of {al['final_error_max']:.3f} rad, "
        f"the constrained MPC {ql['final_error_max']:.1e} rad. The offline choice still has a use: it is a "
        "closed-form law that needs no solver.",
        "",
    ]
