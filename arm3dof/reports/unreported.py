"""Results the thesis prints outside its tables, reproduced side by side with the reason for any gap.

The chi extremes after t = 0 (and their ratio per joint), Fig. 5.19's torque at qd1 = 3 rad/s,
Fig. 5.2's open loop, the kinematics' orientation rows and ``ikine``, and eq. 3.76 against the
appendix code's m11 coefficients.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from arm3dof import thesis_values as TV
from arm3dof._format import fmt, md_table
from arm3dof.control import MPCController, OpenLoop, mpc_parameters
from arm3dof.experiments import run_experiment
from arm3dof.metrics import step_metrics
from arm3dof.model import ThesisModel, fk, ik
from arm3dof.reports.common import rel_diff
from arm3dof.tuning.pid import mpc_printed_check


def _crossings(x: np.ndarray, y: np.ndarray, level: float) -> list[float]:
    """Interpolate y where x crosses ``level`` (in time order)."""
    out = []
    for k in np.nonzero(np.diff(np.sign(x - level)) != 0)[0]:
        f = (level - x[k]) / (x[k + 1] - x[k])
        out.append(float(y[k] + f * (y[k + 1] - y[k])))
    return out


def lagged_velocity_step(tau: float, omega0: float = 7.5, xi: float = 0.74, seconds: float = 5.0, dt: float = 1e-3):
    """Solve the MPC loop under exact linearization with its velocity measured through a first-order lag.

    Per joint and per radian of step: y'' = chi = alpha (1 - y) - beta v_f, with
    tau v_f' = y' - v_f (``tau`` = 0: no lag). chi(0) = alpha stays exact whatever the lag,
    since v_f(0) = 0. Solved exactly per step (matrix exponential of the augmented system),
    sampled every ``dt``. Returns (t, y, chi).
    """
    from scipy.linalg import expm

    par = mpc_parameters(omega0, xi)
    a, b = par.alpha, par.beta
    if tau > 0:
        A = np.array([[0.0, 1.0, 0.0], [-a, 0.0, -b], [0.0, 1.0 / tau, -1.0 / tau]])
    else:
        A = np.array([[0.0, 1.0, 0.0], [-a, -b, 0.0], [0.0, 0.0, 0.0]])
    aug = np.zeros((4, 4))
    aug[:3, :3], aug[1, 3] = A, a
    step = expm(aug * dt)
    n = int(round(seconds / dt))
    x = np.zeros(3)
    xs = [x]
    for _ in range(n):
        x = step[:3, :3] @ x + step[:3, 3]
        xs.append(x)
    orbit = np.asarray(xs)
    v = orbit[:, 2] if tau > 0 else orbit[:, 1]
    return np.arange(n + 1) * dt, orbit[:, 0], a * (1.0 - orbit[:, 0]) - b * v


def velocity_lag_check() -> dict[str, Any]:
    """Test a hypothesis for Tables 5.3-5.5's MPC figures: a lag on the measured velocity.

    The lag that gives the printed 0.275 % overshoot, and that loop's rise and settling times
    and chi extreme after t = 0 per radian of step, against the printed ones.
    """
    from scipy.optimize import brentq

    def metrics(tau: float) -> dict[str, float]:
        t, y, chi = lagged_velocity_step(tau)
        m = step_metrics(t, y, 1.0, initial=0.0)
        return {
            "rise_time": m["rise_time"],
            "settling_time": m["settling_time"],
            "overshoot": m["overshoot"],
            "chi_extreme_per_rad": float(chi[1:].min()),
            "chi0_per_rad": float(chi[0]),
        }

    printed = TV.STEP_METRICS["mpc"]["overshoot"][0]
    tau = brentq(lambda x: metrics(x)["overshoot"] - printed, 0.005, 0.05, xtol=1e-7)
    return {"tau": tau, "lagged": metrics(tau), "exact": metrics(0.0)}


def unreported_section(runs: dict[str, Any], results: dict[str, Any]) -> str:
    """Section 5.2's chi extremes, Fig. 5.19, Fig. 5.2, the kinematics checks and eq. 3.76, side by side."""
    parts = ["\n## Results the thesis prints that the tables above do not cover\n"]
    # chi extremes after t = 0
    step = np.asarray([math.pi / 2, -math.pi / 6, -math.pi / 4])
    rows, ratios = [], {}
    for ctrl, lab in (("pid", "PIDGA"), ("mpc", "MPC")):
        chi = runs[ctrl].chi[1:]
        ours = [float(chi[:, 0].min()), float(chi[:, 1].max()), float(chi[:, 2].max())]
        ratios[ctrl] = [o / t for o, t in zip(ours, TV.CHI_EXTREME_AFTER_START[ctrl])]
        for j in range(3):
            t_val = TV.CHI_EXTREME_AFTER_START[ctrl][j]
            rows.append(
                [
                    f"{lab} chi{j + 1} extreme after t = 0",
                    fmt(t_val),
                    fmt(ours[j]),
                    fmt(ratios[ctrl][j]),
                    fmt(t_val / step[j]),
                    fmt(ours[j] / step[j]),
                ]
            )
    results["chi_extreme_after_start"] = {"ratio_ours_to_thesis": ratios}
    spread = {k: max(v) - min(v) for k, v in ratios.items()}

    chk = mpc_printed_check()
    alt_xi, alt_w = chk["xi_for_printed_overshoot"], chk["omega0_matching_printed_rise"]
    alt_ext = float(run_experiment(MPCController(alt_w, alt_xi), "step").chi[1:, 0].min()) / step[0]
    parts.append("\n### Section 5.2: chi's extreme after t = 0 [rad/s^2] (Figs. 5.10-5.12)\n\n")
    parts.append(
        md_table(
            ["quantity", "thesis", "ours", "ours / thesis", "thesis per rad of step", "ours per rad of step"], rows
        )
    )
    parts.append(
        f"\nMPC: the ratio is the same on every joint (spread {spread['mpc']:.1e}), and so is the thesis's extreme per "
        "radian of step: under exact linearization chi_j = qdd_j = step_j y''(t) with one y for every joint, in the "
        "thesis's run as in ours. So the thesis's chi traces are also one linear loop for all joints, but not the "
        f"xi = 0.74, omega0 = 7.5 one (its undershoot is {1 / ratios['mpc'][0]:.3f} times ours), while chi(0) = alpha "
        "e(0) matches exactly. Which loop it was is not determined here: the xi, omega0 pair that fits Tables "
        f"5.3-5.5's overshoot and rise (xi = {alt_xi:.4f}, omega0 = {alt_w:.3f}) gives {alt_ext:.3f} rad/s^2 per rad "
        f"of step, not the thesis's {TV.CHI_EXTREME_AFTER_START['mpc'][0] / step[0]:.3f}. PIDGA: the ratios differ by joint "
        f"(spread {spread['pid']:.3f}) because each joint has its own Ki and Kd.\n"
    )
    lag = velocity_lag_check()
    results["velocity_lag_hypothesis"] = lag
    lg, ex = lag["lagged"], lag["exact"]
    parts.append(
        "\nA hypothesis that keeps chi(0) exact: the xi = 0.74, omega0 = 7.5 law with its measured velocity passed "
        f"through a first-order lag. A lag of {1e3 * lag['tau']:.1f} ms gives the printed "
        f"{TV.STEP_METRICS['mpc']['overshoot'][0]} % overshoot, and then settling {fmt(lg['settling_time'])} s "
        f"(printed {TV.STEP_METRICS['mpc']['settling_time'][0]}, exact loop {fmt(ex['settling_time'])}) and a chi "
        f"extreme of {lg['chi_extreme_per_rad']:.3f} rad/s^2 per rad of step (printed "
        f"{TV.CHI_EXTREME_AFTER_START['mpc'][0] / step[0]:.3f}, exact loop {ex['chi_extreme_per_rad']:.3f}), with "
        f"chi(0) = alpha unchanged; but its rise time is {fmt(lg['rise_time'])} s (printed "
        f"{TV.STEP_METRICS['mpc']['rise_time'][0]}, exact loop {fmt(ex['rise_time'])}). It comes closer on the "
        "settling time and the chi extreme (the overshoot is matched by construction), not on the rise time: a "
        "hypothesis, not a determination; the thesis says nothing of a velocity filter.\n"
    )
    # Fig. 5.19
    rows = []
    for ctrl, lab in (("mpc", "MPC"), ("pid", "PIDGA")):
        vals = _crossings(runs[ctrl].qd[:, 0], runs[ctrl].tau[:, 0], 3.0)
        for k, t_val in enumerate(TV.TAU1_AT_QD1_3[ctrl]):
            o_val = vals[k] if k < len(vals) else float("nan")
            rows.append(
                [
                    f"{lab} tau1 at qd1 = 3 rad/s, {('rising', 'falling')[k]}",
                    fmt(t_val),
                    fmt(o_val),
                    f"{rel_diff(o_val, t_val):+.2f} %",
                    "",
                ]
            )
    parts.append("\n### Fig. 5.19: tau1 against qd1, the values printed at qd1 = 3 rad/s [N m]\n\n")
    parts.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))
    # Fig. 5.2
    ol = run_experiment(OpenLoop(torque=(5.0, 5.0, 5.0)), "step", seconds=2.0)
    at = [0.5, 1.0, 2.0]
    rows = [[f"q at t = {t_:g} s", ", ".join(fmt(v) for v in ol.q[int(round(t_ / ol.dt))])] for t_ in at]
    parts.append("\n### Fig. 5.2: open loop, 5 N m on every joint, no controller\n\n")
    parts.append(md_table(["quantity", "ours [rad]"], rows))
    par = ThesisModel().params
    qd1 = [float(ol.qd[int(round(t_ / ol.dt)), 0]) for t_ in at]
    limit = (5.0 - par.coulomb) / par.viscous
    parts.append(
        "\nThe thesis gives only the figure and calls the arm unstable. Ours does not stay put either: joint 1 has no "
        "gravity load, so its angle grows without bound; its rate is "
        + ", ".join(fmt(v) for v in qd1)
        + " rad/s at "
        + ", ".join(f"{t_:g}" for t_ in at)
        + " s, not monotone, because m11 and the Coriolis terms change while links 2-3 swing under gravity and the "
        f"torque. Decoupled (constant inertia), it would approach the rate at which viscous and Coulomb friction "
        f"balance the torque, (5 - {par.coulomb:g}) / {par.viscous:g} = {limit:.3f} rad/s. 'Unstable' in the thesis "
        "means this: no equilibrium is held, not a growing oscillation.\n"
    )
    results["open_loop"] = {
        "t": at,
        "q": [ol.q[int(round(t_ / ol.dt))].tolist() for t_ in at],
        "qd1": qd1,
        "qd1_decoupled_limit": limit,
    }
    # Kinematics
    H = fk((math.pi / 2, -math.pi / 6, -math.pi / 4))
    rows = []
    for i, row in enumerate(TV.FK_TARGET_ROTATION):
        rows.append(
            [
                f"(pi/2, -pi/6, -pi/4) rotation row {i + 1}",
                ", ".join(fmt(v) for v in row),
                ", ".join(fmt(v) for v in H[i, :3]),
                fmt(float(np.max(np.abs(H[i, :3] - row)))) + " (abs)",
                "",
            ]
        )
    q_ik = ik(fk((0.0, 0.0, 0.0))[:3, 3])
    rows.append(
        [
            "ikine of the pose at theta = 0 [deg]",
            ", ".join(fmt(v) for v in TV.IKINE_AT_ZERO),
            ", ".join(fmt(v) for v in np.degrees(q_ik)),
            fmt(float(np.max(np.abs(np.degrees(q_ik))))) + " (abs)",
            "ours is the algebraic IK of eqs. 3.35-3.43 (position only, elbow up)",
        ]
    )
    zero = fk((0.0, 0.0, 0.0))[:3, 3]
    rows.append(
        [
            "text: 'end effector coordinates at 000'",
            ", ".join(fmt(v) for v in TV.FK_TEXT_AT_ZERO),
            ", ".join(fmt(v) for v in zero),
            fmt(float(np.max(np.abs(zero - TV.FK_TEXT_AT_ZERO)))) + " (abs)",
            "copy error in the thesis: the list repeats the target pose's position; its own matrix H above it "
            "gives (1, 0, 0.15), as ours",
        ]
    )
    parts.append("\n### Kinematics: orientation of the target pose, ikine, and the 'at 000' list\n\n")
    parts.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))
    results["kinematics"] = {"target_rotation": H[:3, :3].tolist(), "ik_of_zero_pose": q_ik.tolist()}
    # Eq. 3.76 against the appendix
    model = ThesisModel()
    rng = np.random.default_rng(0)
    qs = rng.uniform(-math.pi, math.pi, size=(64, 3))
    c2, c23 = np.cos(qs[:, 1]), np.cos(qs[:, 1] + qs[:, 2])
    basis = np.column_stack([np.ones_like(c2), c2**2, c23**2, c2 * c23])
    coef = np.linalg.lstsq(basis, model.inertia(qs)[:, 0, 0], rcond=None)[0]
    eq = TV.M11_EQ_3_76
    rows = [[k, fmt(eq[k]), fmt(float(v), 5)] for k, v in zip(("c0", "C2^2", "C23^2", "C2 C23"), coef)]
    m11_eq0 = sum(eq.values())
    m11_0 = float(model.inertia(np.zeros(3))[0, 0])
    tau_over_chi = TV.TORQUES["mpc"]["start"][0] / TV.CHI_START["mpc"][0]
    parts.append("\n### Eq. 3.76 against the appendix code: m11 = c0 + a C2^2 + b C23^2 + c C2 C23 [kg m^2]\n\n")
    parts.append(md_table(["coefficient", "eq. 3.76", "ours (fitted to our M11, = appendix fcn1)"], rows))
    parts.append(
        f"\nThe model uses the appendix code (m2 a2^2/4 + m3 a2^2 = 0.15625 and m3 a3^2/4 = 0.03125). The thesis's own "
        f"numbers decide it: at rest G1 = 0 and h1 = 0, so m11(0) = tau1(0) / chi1(0) = {TV.TORQUES['mpc']['start'][0]} "
        f"/ {TV.CHI_START['mpc'][0]} = {tau_over_chi:.4f}; the appendix gives {m11_0:.4f}, eq. 3.76 {m11_eq0:.4f}.\n"
    )
    results["m11"] = {
        "fitted": coef.tolist(),
        "m11_at_zero": m11_0,
        "eq_3_76_at_zero": m11_eq0,
        "thesis_tau_over_chi": tau_over_chi,
    }
    return "".join(parts)
