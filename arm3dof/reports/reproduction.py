"""Thesis reproduction: every table the thesis prints, "thesis" / "ours" / "difference".

Differences beyond 3 % carry a one-line reason. The closed loops of both controllers are
*linear* once feedback linearization cancels the (same) model exactly, so most of the
thesis's step figures can be checked against closed-form second- and third-order
responses; where the printed number is not what its own equations give, we say so.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof import thesis_values as TV
from arm3dof._format import fmt, md_table
from arm3dof._io import atomic_write_text, write_json
from arm3dof.control import MPCController, PIDController, mpc_parameters
from arm3dof.experiments import run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.model import ArmParams, fk
from arm3dof.reports.common import plt_agg, rel_diff, save_figure

JOINTS = (1, 2, 3)
NOISE_SEED = 100  # the thesis's Band-Limited White Noise seed (our stream differs from MATLAB's)


def second_order_overshoot(xi: float) -> float:
    return 100.0 * math.exp(-math.pi * xi / math.sqrt(1.0 - xi * xi))


def _reason(key: str, ours: float, thesis: float, ctx: dict[str, Any]) -> str:
    """One line explaining a difference above 3 %."""
    xi = ctx["xi"]
    reasons = {
        "mpc.overshoot": (
            f"exact feedback linearization leaves alpha/(s^2+beta s+alpha) with xi = {xi}: overshoot "
            f"exp(-pi xi/sqrt(1-xi^2)) = {second_order_overshoot(xi):.2f} %, not the printed 0.275 %"
        ),
        "mpc.settling_time": (
            "a xi = 0.74 second-order response overshoots 3.1 %, beyond the 2 % band, so it cannot settle "
            "by the printed time; the printed value is consistent only with the (also unreachable) 0.275 % overshoot"
        ),
        "mpc.rise_time": "stepinfo 10-90 % rise of alpha/(s^2+beta s+alpha) at omega0 = 7.5, xi = 0.74; the thesis logged Simulink's variable-step output",
        "pid.overshoot": (
            "with exact cancellation each joint is the linear loop (Kp s + Ki)/(s^3 + Kd s^2 + Kp s + Ki) of the "
            "printed gains; its overshoot is what 'ours' shows"
        ),
        "pid.rise_time": "same linear third-order loop of the printed (4-decimal) gains; the thesis's figure is not what it gives",
        "pid.settling_time": "same linear third-order loop of the printed gains; slow Ki mode decides when the 2 % band is held",
        "pid.amplitude": "min/max of the torque over the run of the linear loop; the thesis's traces are from Simulink's variable-step solver",
        "mpc.amplitude": "min/max of the torque over the run; the thesis's traces are from Simulink's variable-step solver",
        "pid.peak": (
            "the printed joint-1 peak exceeds the printed starting torque by 1.09 N m; on the linearized loop the torque "
            "after t = 0 is smooth and peaks near its start (likely Simulink zero-crossing spikes of sign() in the "
            "Coulomb term, which our held-sign integration does not produce)"
        ),
        "mpc.peak": "signed peak of the torque over the run",
        "pid.final_error": "printed to 4 decimals from a run of unknown length; ours is e(5 s)",
        "dist.settling_time": (
            f"the pulse ends at 5.5 s and the response re-enters the 2 % band after it; noise seed {NOISE_SEED} cannot "
            "replay MATLAB's stream, and stepinfo's band differs from ours once the pulse is in the record"
        ),
        "dist.overshoot": (
            "FL does not cancel tau_d, so the pulse drives qdd = chi + M^-1 tau_d: at the target a steady 8 N m would "
            f"deflect the loop by M^-1 tau_d / alpha = {ctx['pulse_deflection']} rad (joints 1-3); the printed "
            "overshoots imply a much smaller effective pulse"
        ),
        "dist.rise_time": "the rise happens before the pulse: it is the undisturbed MPC rise time",
        "params.p": "eq. 4.29 gives c/omega0 = 0.13915; the thesis printed 0.13925",
        "table41": "extreme reached after t = 0: depends on the solver and logging of the whole run",
    }
    return reasons.get(key, "see the notes above the table")


def _rows(label: str, key: str, thesis: tuple, ours: list, ctx, absolute: bool = False) -> list[list[Any]]:
    rows = []
    for j in range(3):
        t, o = float(thesis[j]), float(ours[j])
        if absolute or t == 0:
            d = o - t
            diff_txt = f"{fmt(d)} (abs)"
            big = abs(d) > 0.03 * max(abs(t), 1e-3) and abs(d) > 5e-4
        else:
            d = rel_diff(o, t)
            diff_txt = f"{d:+.2f} %" if math.isfinite(d) else "NaN"
            big = not math.isfinite(d) or abs(d) > 3.0
        rows.append([f"{label} joint {j + 1}", fmt(t), fmt(o), diff_txt, _reason(key, o, t, ctx) if big else ""])
    return rows


def _overlay_figures(out: Path, runs: dict[str, Any]) -> list[str]:
    plt = plt_agg()
    names = []
    mpc, pid = runs["mpc"], runs["pid"]
    panels = [
        ("angles", "joint angle q [rad]", lambda r: r.q, True),
        ("torques", "applied torque [N m]", lambda r: r.tau, False),
        ("chi", "synthetic control chi [rad/s^2]", lambda r: r.chi, False),
        ("velocities", "joint rate qd [rad/s]", lambda r: r.qd, False),
        ("errors", "error e = r - q [rad]", lambda r: r.error, False),
    ]
    for name, ylabel, get, with_ref in panels:
        fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
        for j, ax in enumerate(axes):
            ax.plot(mpc.t, get(mpc)[:, j], label="MPC (omega0 = 7.5)")
            ax.plot(pid.t, get(pid)[:, j], "--", label="PIDGA (Table 5.1 gains)")
            if with_ref:
                ax.plot(mpc.t, mpc.reference[:, j], ":", color="k", label="reference")
            ax.set_ylabel(f"joint {j + 1}")
            ax.grid(alpha=0.3)
        axes[0].set_title(f"Step response: {ylabel}")
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        save_figure(fig, out / f"step_{name}.png")
        names.append(f"step_{name}.png")
    fig, axes = plt.subplots(1, 3, figsize=(10, 3.4))
    for j, ax in enumerate(axes):
        ax.plot(mpc.qd[:, j], mpc.tau[:, j], label="MPC")
        ax.plot(pid.qd[:, j], pid.tau[:, j], "--", label="PIDGA")
        ax.set_xlabel(f"qd{j + 1} [rad/s]")
        ax.set_ylabel(f"tau{j + 1} [N m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Torque against velocity (step)")
    fig.tight_layout()
    save_figure(fig, out / "torque_vs_velocity.png")
    names.append("torque_vs_velocity.png")
    for exp in ("sine", "ramp"):
        r = runs[f"mpc_{exp}"]
        fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
        for j, ax in enumerate(axes):
            ax.plot(r.t, r.reference[:, j], color="r", label="reference")
            ax.plot(r.t, r.q[:, j], color="b", label="MPC")
            ax.set_ylabel(f"q{j + 1} [rad]")
            ax.grid(alpha=0.3)
        axes[0].set_title(f"MPC {exp} tracking (cf. thesis Fig. {'5.20' if exp == 'sine' else '5.21'})")
        axes[0].legend(fontsize=8)
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        save_figure(fig, out / f"{exp}_tracking.png")
        names.append(f"{exp}_tracking.png")
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for j in range(3):
        for r, style, lab in ((runs["mpc_dist"], "-", "MPC"), (runs["pid_dist"], "--", "PIDGA")):
            axes[j, 0].plot(r.t, r.q[:, j], style, label=lab)
            axes[j, 1].plot(r.t, r.tau[:, j], style, label=lab)
        axes[j, 0].plot(r.t, r.reference[:, j], ":", color="k")
        axes[j, 0].set_ylabel(f"q{j + 1} [rad]")
        axes[j, 1].set_ylabel(f"tau{j + 1} [N m]")
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("Disturbance case: angles (pulse 5-5.5 s + noise)")
    axes[0, 1].set_title("Disturbance case: torques")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    save_figure(fig, out / "disturbance_case.png")
    names.append("disturbance_case.png")
    return names


def build_thesis(
    out: Path, ga_gains: dict | None = None, ga_fitness: float | None = None, sweep: list | None = None
) -> dict:
    """Write ``out/README.md``, ``out/results.json`` and the figures; return the results."""
    out.mkdir(parents=True, exist_ok=True)
    xi = 0.74
    mpc = MPCController(7.5, xi)
    pid = PIDController()
    runs = {
        "mpc": run_experiment(mpc, "step"),
        "pid": run_experiment(pid, "step"),
        "mpc_dist": run_experiment(mpc, "step", disturbance="both", seed=NOISE_SEED),
        "pid_dist": run_experiment(pid, "step", disturbance="both", seed=NOISE_SEED),
        "mpc_sine": run_experiment(mpc, "sine"),
        "mpc_ramp": run_experiment(mpc, "ramp"),
    }
    m = {k: compute_metrics(v) for k, v in runs.items()}
    from arm3dof.model import ThesisModel
    from arm3dof.model.reference import THESIS_TARGET

    M_t = ThesisModel().inertia(THESIS_TARGET)
    deflection = np.linalg.solve(M_t, np.full(3, 8.0)) / mpc.alpha
    ctx = {"xi": xi, "pulse_deflection": ", ".join(f"{v:.3f}" for v in deflection)}
    par = mpc_parameters(7.5, xi)
    sections: list[str] = []
    results: dict[str, Any] = {
        "config": {
            "model": "thesis",
            "dt": 1e-3,
            "step_seconds": 5.0,
            "disturbed_seconds": 10.0,
            "noise_seed": NOISE_SEED,
            "mpc": {"omega0": 7.5, "xi": xi},
            "pid_gains": "thesis Table 5.1",
        },
        "mpc_parameters": {k: getattr(par, k) for k in ("c", "p", "w", "alpha", "beta")},
    }

    # Parameters and DH
    p = ArmParams()
    sections.append("## Robot parameters (Tables 3.1, 3.2)\n")
    sections.append(
        md_table(
            ["DH link", "a(i-1) [m]", "alpha(i-1)", "d(i) [m]", "theta(i)"],
            [
                ["1", "0", "90 deg", fmt(p.d1), "theta1"],
                ["2", fmt(p.a2), "0", "0", "theta2"],
                ["3", fmt(p.a3), "0", "0", "theta3"],
            ],
        )
    )
    sections.append(
        "\n"
        + md_table(
            ["parameter", "thesis", "ours"],
            [
                [name, fmt(v), fmt(getattr(p, name))]
                for name, v in (
                    ("d1", 0.15),
                    ("a2", 0.5),
                    ("a3", 0.5),
                    ("m1", 0.5),
                    ("m2", 0.5),
                    ("m3", 0.5),
                    ("r1", 0.075),
                    ("g", 9.81),
                    ("viscous", 2.66),
                    ("coulomb", 0.04),
                    ("torque_limit", 40.0),
                )
            ],
        )
    )
    # FK checks
    fk_rows = []
    for label, q in (
        ("(pi/2, -pi/6, -pi/4)", (math.pi / 2, -math.pi / 6, -math.pi / 4)),
        ("(0, 0, 0)", (0.0, 0.0, 0.0)),
    ):
        pos = fk(q)[:3, 3]
        for axis, t_val, o_val in zip("xyz", TV.FK_POSES[label]["position"], pos):
            fk_rows.append([f"{label} {axis}", fmt(t_val), fmt(o_val), fmt(o_val - t_val) + " (abs)", ""])
    results["fk"] = {
        label: fk(q)[:3, 3].tolist()
        for label, q in (("pose", (math.pi / 2, -math.pi / 6, -math.pi / 4)), ("zero", (0, 0, 0)))
    }
    sections.append("\n## Forward kinematics checks (chapter 5)\n")
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], fk_rows))

    # Table 5.2
    rows = []
    for k in ("p", "w", "alpha", "beta"):
        t_val, o_val = TV.MPC_PARAMETERS[k], getattr(par, k)
        d = rel_diff(o_val, t_val)
        rows.append(
            [
                k,
                fmt(t_val),
                fmt(o_val, 5),
                f"{d:+.3f} %",
                _reason("params.p", o_val, t_val, ctx) if k == "p" else "",
            ]
        )
    sections.append("\n## MPC parameters at omega0 = 7.5 rad/s, xi = 0.74 (Table 5.2, eqs. 4.21-4.29)\n")
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Table 4.1
    if sweep:
        rows = []
        for entry in sweep:
            w0 = float(entry["omega0"])
            if w0 not in TV.TABLE_4_1:
                continue
            printed = TV.TABLE_4_1[w0]
            ours = [
                entry["tau_min"][0],
                entry["tau_max"][0],
                entry["tau_min"][1],
                entry["tau_max"][1],
                entry["tau_min"][2],
                entry["tau_max"][2],
            ]
            for name, t_val, o_val in zip(
                ("tau1 min", "tau1 max", "tau2 min", "tau2 max", "tau3 min", "tau3 max"), printed, ours
            ):
                d = rel_diff(o_val, t_val)
                rows.append(
                    [
                        f"omega0 = {fmt(w0, 1)} {name}",
                        fmt(t_val),
                        fmt(o_val),
                        f"{d:+.2f} %",
                        _reason("table41", o_val, t_val, ctx) if abs(d) > 3 else "",
                    ]
                )
        sections.append("\n## Table 4.1: torque range over the step response against omega0 (xi = 0.74)\n")
        sections.append(
            "Extremes reached at t = 0 are fixed by tau(0) = M(0) chi(0) + G(0) and match; the others depend on the whole run. "
            "The full sweep and the omega0 search are in [../tune-mpc/report.md](../tune-mpc/report.md).\n\n"
        )
        sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Table 5.1
    sections.append("\n## Table 5.1: PIDGA gains\n")
    if ga_gains is not None:
        rows = []
        for k in ("kp", "ki", "kd"):
            for j in range(3):
                t_val, o_val = TV.PIDGA_GAINS[k][j], ga_gains[k][j]
                rows.append(
                    [
                        f"{k.capitalize()}{j + 1}",
                        fmt(t_val),
                        fmt(o_val),
                        f"{rel_diff(o_val, t_val):+.1f} %",
                        "a GA optimum: see ../tune-pid/report.md" if abs(rel_diff(o_val, t_val)) > 3 else "",
                    ]
                )
        iae_thesis_gains = m["pid"]["iae"]
        rows.append(
            [
                "best fitness (IAE)",
                fmt(TV.PIDGA_FITNESS),
                fmt(ga_fitness),
                f"{rel_diff(ga_fitness, TV.PIDGA_FITNESS):+.2f} %",
                f"IAE of the printed gains on the printed equations is {fmt(iae_thesis_gains)}; no gains in the bounds reach 0.5607 (see ../tune-pid/report.md)",
            ]
        )
        sections.append(md_table(["gain", "thesis", "ours (tune-pid default)", "difference", "reason"], rows))
        results["pidga"] = {"gains": ga_gains, "fitness": ga_fitness, "iae_of_thesis_gains": iae_thesis_gains}

    # Tables 5.3-5.5
    sections.append("\n## Tables 5.3-5.5: step response (stepinfo: rise 10-90 %, settling 2 %, overshoot % of step)\n")
    sections.append(
        f"Both controllers act on exactly linearized joints, so MPC is alpha/(s^2+beta s+alpha) (overshoot "
        f"{second_order_overshoot(xi):.3f} % for xi = {xi}) and PIDGA is (Kp s+Ki)/(s^3+Kd s^2+Kp s+Ki) per joint.\n\n"
    )
    rows = []
    for ctrl in ("pid", "mpc"):
        for q in ("rise_time", "settling_time", "overshoot"):
            ours = [m[ctrl]["joints"][j][q] for j in range(3)]
            rows += _rows(
                f"{'PIDGA' if ctrl == 'pid' else 'MPC'} {q}", f"{ctrl}.{q}", TV.STEP_METRICS[ctrl][q], ours, ctx
            )
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Tables 5.6-5.8
    sections.append("\n## Tables 5.6-5.8: joint torques [N m] and synthetic control chi(0) [rad/s^2]\n")
    rows = []
    for ctrl in ("pid", "mpc"):
        lab = "PIDGA" if ctrl == "pid" else "MPC"
        for q in ("start", "amplitude", "peak"):
            rows += _rows(f"{lab} torque {q}", f"{ctrl}.{q}", TV.TORQUES[ctrl][q], m[ctrl]["torque"][q], ctx)
        rows += _rows(f"{lab} chi(0)", f"{ctrl}.chi", TV.CHI_START[ctrl], m[ctrl]["chi_start"], ctx)
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Table 5.9
    sections.append("\n## Table 5.9: final error e(5 s) [rad]\n")
    rows = []
    for ctrl in ("pid", "mpc"):
        ours = runs[ctrl].error[-1].tolist()
        rows += _rows(
            f"{'PIDGA' if ctrl == 'pid' else 'MPC'} final error",
            f"{ctrl}.final_error",
            TV.FINAL_ERROR[ctrl],
            ours,
            ctx,
            absolute=True,
        )
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))

    # Disturbance case
    sections.append(
        f"\n## Section 5.3: MPC with payload pulse (8 N m, 5-5.5 s) and vibration noise (seed {NOISE_SEED}), 10 s\n"
    )
    rows = []
    for q in ("rise_time", "settling_time", "overshoot"):
        ours = [m["mpc_dist"]["joints"][j][q] for j in range(3)]
        rows += _rows(f"MPC disturbed {q}", f"dist.{q}", TV.DISTURBANCE_CASE[q], ours, ctx)
    sections.append(md_table(["quantity", "thesis", "ours", "difference", "reason"], rows))
    recovered = [float(np.max(np.abs(runs["mpc_dist"].error[runs["mpc_dist"].t >= 7.0, j]))) for j in range(3)]
    sections.append(
        f"\nAfter the pulse the arm returns to steady operation: max |e| over 7-10 s = "
        f"{', '.join(fmt(v) for v in recovered)} rad (joints 1-3), against a step of "
        f"{fmt(math.pi / 2)}, {fmt(math.pi / 6)}, {fmt(math.pi / 4)} rad.\n"
    )

    figs = _overlay_figures(out, runs)
    sections.append("\n## Figures (cf. thesis Figs. 5.4-5.30)\n\n" + "\n".join(f"![{f}]({f})" for f in figs) + "\n")
    results["metrics"] = m
    results["disturbance_recovery_max_error"] = recovered
    header = (
        "# Thesis reproduction\n\n"
        "Every table the thesis prints, next to what its own equations give here (thesis model, exact feedback "
        "linearization, fixed-step RK4 at 1 ms, 5 s step from rest to (pi/2, -pi/6, -pi/4)). 'difference' is "
        "(ours - thesis)/|thesis|; every difference beyond 3 % has a reason. Regenerate with "
        "`arm3dof report --only thesis`.\n\n"
    )
    atomic_write_text(out / "README.md", header + "".join(sections))
    write_json(out / "results.json", results)
    return results
