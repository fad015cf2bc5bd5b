"""The thesis section's figures, MPC against PIDGA.

The step (angles, torques, chi, rates, errors), torque against velocity (cf. Fig. 5.19), ramp
and sine tracking (Figs. 5.20-5.21), the disturbance case at chi (the run that reproduces
section 6.1) and the disturbance signals (Figs. 3.10-3.12).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from arm3dof.model.disturbance import PayloadPulse
from arm3dof.reports.common import plt_agg, save_figure


def overlay_figures(out: Path, runs: dict[str, Any]) -> list[str]:
    """Draw the thesis section's figures from ``runs`` (the recorded runs by name) into ``out``; return the names."""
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
    # the run that reproduces section 6.1: pulse and noise added to chi (qdd = chi + d)
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for j in range(3):
        for r, style, lab in ((runs["mpc_dist_chi"], "-", "MPC"), (runs["pid_dist_chi"], "--", "PIDGA")):
            axes[j, 0].plot(r.t, r.q[:, j], style, label=lab)
            axes[j, 1].plot(r.t, r.tau[:, j], style, label=lab)
        axes[j, 0].plot(r.t, r.reference[:, j], ":", color="k")
        axes[j, 0].set_ylabel(f"q{j + 1} [rad]")
        axes[j, 1].set_ylabel(f"tau{j + 1} [N m]")
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("Disturbance at chi (section 6.1): angles", fontsize=10)
    axes[0, 1].set_title("Disturbance at chi (section 6.1): torques", fontsize=10)
    fig.suptitle("Pulse 5-5.5 s + noise (seed 100) added to the synthetic control chi (cf. Figs. 5.22-5.30)")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.tight_layout()
    save_figure(fig, out / "disturbance_case.png")
    names.append("disturbance_case.png")
    names.append(_disturbance_signals(plt, out, runs["mpc_dist_chi"]))
    return names


def _disturbance_signals(plt, out: Path, run) -> str:
    """Figs. 3.10-3.12: the payload pulse, the vibration noise and their sum d(t), per joint."""
    pulse = PayloadPulse()(run.t)
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    for ax, (label, sig) in zip(
        axes,
        (
            ("payload pulse 8 u(t - 5) - 8 u(t - 5.5)", pulse),
            ("vibration noise (band-limited white noise, power 2e-6, seed 100)", run.disturbance - pulse),
            ("their sum d(t)", run.disturbance),
        ),
    ):
        for j in range(3):
            ax.plot(run.t, sig[:, j], lw=0.7, label=f"joint {j + 1}")
        ax.set_title(label, fontsize=10)
        ax.set_ylabel("d [N m or rad/s^2]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle("Disturbance signals of section 3.6.4 (cf. thesis Figs. 3.10-3.12)")
    fig.tight_layout()
    save_figure(fig, out / "disturbance_signals.png")
    return "disturbance_signals.png"
