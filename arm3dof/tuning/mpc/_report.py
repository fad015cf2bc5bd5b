"""``tune-mpc``'s report: ``report.md`` and ``peak_torque.png`` from the ``result.json`` document.

The report explains the edge that :func:`arm3dof.tuning.mpc.tune` found. For a step from
rest the binding torque is usually a joint's start torque tau_j(0) = alpha sum_k M_jk(0)
e_k(0) + G_j(0), so the edge is also the alpha at which that line reaches the bound
(:func:`_start_edge`); with the PIDGA bound, it says why the thesis chose 7.5 rad/s (the
largest of its five grid values within PIDGA's torques). It ends with the 30 entries of
Table 4.1 next to ours (:mod:`arm3dof.tuning.mpc._table41`). Every file is returned as
bytes, so the caller writes them (``peak_torque.png``, ``report.md``, then ``result.json``).

What the online constraint buys (:func:`online_constraint_comparison`, the report's
paragraph): the analytic law's torque peaks at t = 0 (the step's error is largest there)
and decays at once, so most of the torque budget is unused after the first instants.
:class:`~arm3dof.control.ConstrainedMPC` holds the same limit inside its QP at every
control period instead. Both run on the thesis step at the same limit, with the nominal
model exact and with its link masses 20 % low (the gravity terms of the feedback
linearization then miss).
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from arm3dof import thesis_values as TV
from arm3dof._io import dumps_json
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.model import ThesisModel
from arm3dof.model.dynamics import make_model
from arm3dof.model.params import ArmParams
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.tuning.mpc._table41 import format_table_4_1

__all__ = ["THESIS_PIDGA_PEAK", "online_constraint_comparison", "report_files"]


#: Thesis's own numbers for the pidga comparison: PIDGA peak |tau| (Tables 5.6-5.8)
THESIS_PIDGA_PEAK = tuple(abs(v) for v in TV.TORQUES["pid"]["peak"])


def report_files(doc: dict[str, Any], table41: list[dict[str, Any]]) -> dict[str, bytes]:
    """``peak_torque.png``, ``report.md`` and ``result.json`` of a ``tune-mpc`` document, as bytes."""
    return {
        "peak_torque.png": _plot(doc),
        "report.md": _report(doc, table41).encode("utf-8"),
        "result.json": dumps_json(doc).encode("utf-8"),
    }


def _plot(doc: dict[str, Any]) -> bytes:
    """PNG: peak |tau_i| against omega0 (sweep and search probes), the bound, the edge."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    probes = doc["metrics"]["search"]["probes"]
    om = np.array([p["omega0"] for p in probes])
    pk = np.array([p["peak"] for p in probes]).reshape(-1, 3)
    order = np.argsort(om)
    om, pk = om[order], pk[order]
    keep = om <= max(max(doc["config"]["grid"]), doc["omega0"] or 0.0) * 1.05
    om, pk = om[keep], pk[keep]
    grid = np.array([r["omega0"] for r in doc["sweep"]])
    gpk = np.array([np.maximum(np.abs(r["tau_min"]), np.abs(r["tau_max"])) for r in doc["sweep"]])
    budget = doc["budget"]
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=110)
    colors = ("tab:blue", "tab:orange", "tab:green")
    for j in range(3):
        ax.plot(om, pk[:, j], "-", color=colors[j], lw=1.4, label=f"joint {j + 1} peak |tau|")
        ax.plot(grid, gpk[:, j], "o", color=colors[j], ms=4)
        ax.axhline(budget[j], color=colors[j], ls="--", lw=1.0, label=f"bound joint {j + 1} ({budget[j]:.4g} N m)")
    if doc["omega0"] is not None:
        ax.axvline(doc["omega0"], color="k", ls=":", lw=1.0)
        at = doc["metrics"]["torque"]
        peak_at = np.maximum(np.abs(at["min"]), np.abs(at["max"]))
        ax.plot([doc["omega0"]] * 3, peak_at, "k*", ms=9, label=f"chosen omega0 = {doc['omega0']:.4g} rad/s")
    ax.set_xlabel("omega0 [rad/s]")
    ax.set_ylabel("peak applied |tau_i| [N m]")
    ax.set_title(f"MPC law, xi = {doc['xi']:g}: peak torque over the {doc['config']['reference']} response")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _fmt(v: float | None, digits: int = 4) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _start_edge(doc: dict[str, Any]) -> float | None:
    """omega0 at which the binding joint's start torque reaches its bound (step only), or None.

    For a step from rest tau_j(0) = alpha sum_k M_jk(0) e_k(0) + G_j(0) (chi(0) = alpha e(0)),
    so it reaches the bound b_j at alpha = (+-b_j - G_j(0)) / sum_k M_jk(0) e_k(0). With a
    PID budget set by PID's own start torque (chi(0) = Kp e(0)), that alpha is the
    M(0)-row-weighted mean of the Kp gains.
    """
    cfg = doc["config"]
    joint = doc["metrics"]["search"]["binding_joint"]
    if cfg["reference"] != "step" or cfg["disturbance"] != "none" or joint is None:
        return None
    model = make_model(cfg["model"], ArmParams().replace(torque_limit=cfg["torque_limit"]))
    q0 = np.zeros(3)
    slope = float(model.inertia(q0)[joint - 1] @ np.asarray(THESIS_TARGET))
    grav = float(model.bias(q0, q0)[joint - 1])
    if slope == 0:
        return None
    bound = doc["budget"][joint - 1]
    alpha = (math.copysign(bound, slope) - grav) / slope
    return math.sqrt(alpha) if alpha > 0 else None


def _start_edge_line(doc: dict[str, Any]) -> list[str]:
    star = _start_edge(doc)
    if star is None or doc["omega0"] is None or abs(star - doc["omega0"]) > 2.0 * doc["config"]["tol"]:
        return []
    joint = doc["metrics"]["search"]["binding_joint"]
    text = (
        f"- The binding torque is joint {joint}'s start torque tau(0) = M(0) chi(0) + G(0), chi(0) = alpha e(0): "
        f"it reaches the bound at alpha = {star**2:.4f}, omega0 = {star:.4f} rad/s"
    )
    if doc["config"]["budget"] == "limit":
        text += (
            ". 'About 10 rad/s' is this project's result, not the thesis's: the thesis never names the torque-limit "
            "edge; it chose 7.5 rad/s because it 'is bounded by PIDGA output' (section 6.1), although its own Table "
            f"4.1 has tau1 max = {TV.TABLE_4_1[10.0][1]} N m at 10 rad/s, just inside the 40 N m limit."
        )
    elif _pid_peak_is_start(doc, joint):
        text += (
            ". PID starts from the same formula with chi(0) = Kp e(0), so the edge is where alpha equals the "
            "M(0)-row-weighted mean of its Kp gains (the thesis's alpha = 56.25 is below it); the Coulomb step at "
            "t = 0+ adds the same 0.04 N m to both."
        )
    else:
        text += "."
    return [text]


def _pid_peak_is_start(doc: dict[str, Any], joint: int) -> bool:
    """Tell whether the PID budget on ``joint`` is PID's own start torque |M(0) Kp e(0) + G(0)|."""
    cfg = doc["config"]
    gains = cfg.get("budget_gains")
    if not gains:
        return False
    model = make_model(cfg["model"], ArmParams().replace(torque_limit=cfg["torque_limit"]))
    q0 = np.zeros(3)
    tau0 = model.inertia(q0) @ (np.asarray(gains["kp"]) * np.asarray(THESIS_TARGET)) + model.bias(q0, q0)
    b = doc["budget"][joint - 1]
    return abs(abs(float(tau0[joint - 1])) - b) <= 1e-6 * b


def _why_not_7_5(doc: dict[str, Any]) -> list[str]:
    om = doc["omega0"]
    search = doc["metrics"]["search"]
    if om is None:
        return []
    joint = search["binding_joint"]
    lines = [
        f"**The edge under the PIDGA bound is omega0 = {om:.3f} rad/s** (joint {joint} binds), "
        + ("close to" if abs(om - 7.5) < 0.5 else "not near")
        + " the thesis's 7.5 rad/s.",
        "",
        "- It differs from 7.5 because the thesis only compared its five grid values (1, 4, 7, 7.5, 10): 7.5 is "
        "the largest of them within PIDGA's torques, while this search finds the continuous edge to 1e-3 rad/s.",
    ]
    lines += _start_edge_line(doc)
    ok_75 = all(abs(v) <= p for v, p in zip((22.909, 8.4806, 6.3164), THESIS_PIDGA_PEAK))
    lines.append(
        "- With the thesis's own printed numbers the same holds: its MPC extremes at 7.5 (22.909, -8.4806, -6.3164) "
        f"are {'within' if ok_75 else 'not within'} its PIDGA peaks {list(THESIS_PIDGA_PEAK)} and those at 10 are "
        "not, so on its grid 7.5 is the answer."
    )
    lines.append(
        f"- The bound here is our PID run's peak |tau| {np.round(doc['budget'], 4).tolist()} N m, not the printed "
        f"{list(THESIS_PIDGA_PEAK)}: the thesis's runs are not exact feedback linearization (see the Table 4.1 notes)."
    )
    return lines


def _report(doc: dict[str, Any], table41: list[dict[str, Any]]) -> str:
    cfg = doc["config"]
    search = doc["metrics"]["search"]
    out = [
        "# tune-mpc: MPC natural frequency under the torque bound",
        "",
        f"Experiment: {cfg['reference']} on the {cfg['model']} model, disturbance {cfg['disturbance']}, "
        f"{cfg['horizon']:g} s at dt = {cfg['dt']:g} s; xi = {doc['xi']:g}; torque limit {cfg['torque_limit']:g} N m; "
        f"budget `{cfg['budget']}` = {np.round(doc['budget'], 4).tolist()} N m (peak |tau_i| per joint).",
        "",
        f"Search: **{search['status']}**. {search['message']}.",
        "",
        *(f"Note: {w}." for w in search["warnings"]),
        *([""] if search["warnings"] else []),
    ]
    if doc["omega0"] is not None:
        m = doc["metrics"]
        out += [
            "| omega0 [rad/s] | p [s] | w | alpha | beta |",
            "|---|---|---|---|---|",
            f"| {doc['omega0']:.3f} | {doc['p']:.6g} | {doc['w']:.6g} | {doc['alpha']:.6g} | {doc['beta']:.6g} |",
            "",
            "Step metrics at the chosen omega0 (`arm3dof.metrics.compute_metrics`):",
            "",
            "| joint | rise time [s] | settling time [s] | overshoot [%] | steady-state error [rad] | peak \\|tau\\| [N m] |",
            "|---|---|---|---|---|---|",
        ]
        for j, jm in enumerate(m["joints"]):
            pk = max(abs(m["torque"]["min"][j]), abs(m["torque"]["max"][j]))
            out.append(
                f"| {j + 1} | {_fmt(jm['rise_time'])} | {_fmt(jm['settling_time'])} | {_fmt(jm['overshoot'], 3)} | "
                f"{jm['steady_state_error']:.2e} | {pk:.4f} |"
            )
        out += [
            "",
            f"IAE = {m['iae']:.4f}; commanded torque beyond the limit {100 * m['saturated_fraction']:.2f} % and "
            f"applied torque at the limit {100 * m['time_at_limit_fraction']:.2f} % of the samples.",
            "",
        ]
    if cfg["budget"] == "pidga":
        out += [*_why_not_7_5(doc), ""]
    elif _start_edge_line(doc):
        out += [*_start_edge_line(doc), ""]

    out += online_constraint_paragraph(doc)
    out += [
        "![peak torque per joint against omega0](peak_torque.png)",
        "",
        "## Sweep (thesis Table 4.1 columns)",
        "",
        "| omega0 | alpha | beta | p [s] | w | tau1 min | tau1 max | tau2 min | tau2 max | tau3 min | tau3 max |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["sweep"]:
        taus = " | ".join(f"{r[k][j]:.4f}" for j in range(3) for k in ("tau_min", "tau_max"))
        out.append(f"| {r['omega0']:g} | {r['alpha']:.4g} | {r['beta']:.4g} | {r['p']:.5f} | {r['w']:.4e} | {taus} |")
    out += [
        "",
        "## Next to the thesis's Table 4.1",
        "",
        "The thesis experiment (step from rest, no disturbance, 5 s, xi = 0.74, the thesis model with its 40 N m "
        "limit), whatever the options above. `where`: `t=0` extremes are tau(0) = M(0) chi(0) + G(0), fixed "
        "exactly by the equations; `t=0+` ones are the right limit tau(0) + Fs sgn(chi(0)) where the Coulomb "
        "term switches on (`exact`); our fixed-step run holds sgn(qd(0)) = 0 over its first step and samples "
        "them one step late.",
        "",
    ]
    out.append(format_table_4_1(table41))
    out += [_table_summary(table41), ""]
    return "\n".join(out)


def _table_summary(table41: Sequence[dict[str, Any]]) -> str:
    def name(e):
        return f"tau{e['joint']} {e['extreme']} at {e['omega0']:g}"

    t0 = [e for e in table41 if e["where"] == "t=0"]
    ok = [e for e in t0 if _sig4(e["computed"], e["printed"])]
    t0p = [e for e in table41 if e["where"] == "t=0+"]
    okp = [e for e in t0p if _sig4(e["exact"], e["printed"])]
    far = [e for e in table41 if e["reason"]]
    text = (
        f"{len(ok)} of the {len(t0)} t = 0 extremes match the printed values to 4 significant digits. "
        f"Of the {len(t0p)} t = 0+ ones, {len(okp)} match with their exact right limit "
        f"({', '.join(map(name, okp)) or 'none'})"
    )
    rest = [e for e in t0p if e not in okp]
    if rest:
        text += f"; the thesis's run goes further for {', '.join(map(name, rest))}"
    return text + f". {len(far)} of the 30 entries are more than 3 % off; each has its reason above."


def _sig4(a: float, b: float) -> bool:
    """Tell whether a and b agree to 4 significant digits (half a unit in the 4th digit of b)."""
    return abs(a - b) <= 0.5 * 10.0 ** (math.floor(math.log10(abs(b))) - 3) + 1e-12


MASS_ERROR = 0.8  #: nominal link masses as a fraction of the plant's in the mismatch case


def _figures(result) -> dict[str, Any]:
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
    # lazy: imports scipy.sparse and osqp, needed by a constrained-MPC run only
    from arm3dof.control import ConstrainedMPC, MPCController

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
    """Write the report's section on the online-constraint comparison (Markdown lines)."""
    c = doc.get("online_constraint")
    if not c:
        return []
    a, q = c["nominal"]["analytic"], c["nominal"]["cmpc"]
    al, ql = c["masses_low"]["analytic"], c["masses_low"]["cmpc"]

    def pk(f):
        return " / ".join(f"{v:.1f}" for v in f["peak_torque"])

    rows = [
        "| controller | nominal model | max rise [s] | max settling [s] | max overshoot [%] | IAE | peak tau [N m] "
        "| time at the limit | mean \\|tau\\| / limit | max \\|e(5 s)\\| [rad] | QP failures |",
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
        "10 ms over a 0.25 s horizon of the feedback-linearized double integrators, solved exactly in compiled code) "
        "holds the same "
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
