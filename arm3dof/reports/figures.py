"""Comparison figures: every controller overlaid on the thesis step and the disturbance case (at both injection points).

One figure per experiment, joints in rows, and in columns the joint angle (with the
reference), the error e = r - q and the applied torque (with the +-40 N m limit drawn and
labelled). The disturbance case shades the payload pulse (5-5.5 s).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from arm3dof.reports.common import plt_agg, save_figure

__all__ = ["overlay_figures"]

#: which controllers the overlays show (label prefix), in drawing order
SHOWN = ("MPC (omega0 = 7.5)", "MPC (edge", "PIDGA (thesis gains)", "cmpc", "RL PPO, raw torque")
PULSE = (5.0, 5.5)  #: [s] the payload pulse of the disturbance case (thesis section 5.3)


def _shown(runs: dict[str, Any]) -> list[str]:
    return [name for prefix in SHOWN for name in runs if name.startswith(prefix)]


def overlay_figures(out: Path, runs: dict[str, dict[str, Any]], cmpc_label: str) -> list[str]:
    """Write ``comparison_step.png`` and ``comparison_disturbance_{torque,chi}.png``; return the file names."""
    plt = plt_agg()
    names = []
    cases = (
        ("step", "Thesis step", "step"),
        (
            "disturbance at torque",
            "Disturbance case (pulse 5-5.5 s + noise) added to the joint torques",
            "disturbance_torque",
        ),
        (
            "disturbance at chi",
            "Disturbance case (pulse 5-5.5 s + noise) added to chi (thesis section 6.1)",
            "disturbance_chi",
        ),
    )
    for exp, title, stem in cases:
        if exp not in runs:
            continue
        chosen = _shown(runs[exp])
        fig, axes = plt.subplots(3, 3, figsize=(13, 8.5), sharex=True)
        for name in chosen:
            r = runs[exp][name]
            style = "-" if name == cmpc_label or name.startswith("RL") else "--"
            for j in range(3):
                axes[j, 0].plot(r.t, r.q[:, j], style, lw=1.2, label=name)
                axes[j, 1].plot(r.t, r.error[:, j], style, lw=1.2, label=name)
                axes[j, 2].plot(r.t, r.tau[:, j], style, lw=1.0, label=name)
        any_run = runs[exp][chosen[0]]
        limit = float(any_run.torque_limit)
        for j in range(3):
            axes[j, 0].plot(any_run.t, any_run.reference[:, j], ":", color="k", label="reference")
            for ax in axes[j, 2:]:
                ax.axhline(limit, color="k", ls="-.", lw=0.8, label=f"+-{limit:g} N m limit")
                ax.axhline(-limit, color="k", ls="-.", lw=0.8)
            axes[j, 0].set_ylabel(f"joint {j + 1}\nq [rad]")
            axes[j, 1].set_ylabel("e = r - q [rad]")
            axes[j, 2].set_ylabel("applied tau [N m]")
            for ax in axes[j]:
                ax.grid(alpha=0.3)
                if exp.startswith("disturbance"):
                    ax.axvspan(*PULSE, color="orange", alpha=0.15, lw=0, label="payload pulse")
        if exp == "step":
            for ax in axes.ravel():
                ax.set_xlim(0.0, 2.0)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
        handles, labels = axes[0, 2].get_legend_handles_labels()
        h0, l0 = axes[0, 0].get_legend_handles_labels()
        seen = dict(zip(l0 + labels, h0 + handles))
        fig.suptitle(title, y=0.995)
        fig.legend(
            seen.values(),
            seen.keys(),
            loc="upper center",
            bbox_to_anchor=(0.5, 0.965),
            ncol=4,
            fontsize=8,
            frameon=False,
        )
        fig.tight_layout(rect=(0, 0, 1, 0.9))
        name = f"comparison_{stem}.png"
        save_figure(fig, out / name)
        names.append(name)
    return names
