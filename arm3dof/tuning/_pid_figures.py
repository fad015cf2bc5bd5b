"""``tune-pid``'s four figures, drawn from plain data: a spec of numbers and strings, and arrays.

Drawing from plain data keeps the figures apart from the simulator: the tests draw them
from made-up histories and runs, and :func:`render` gives the same bytes for the same data.

``spec`` (JSON-able): ``objective``, ``population``, ``seed``, ``thesis_line`` (the thesis's
printed best cost where it is comparable, else None), ``step`` (the reference is a step),
``step_window`` [s], ``torque_limit`` [N m]. ``arrays``: ``history_best``,
``history_mean`` (cost per generation) and, for ``run`` in ``tuned`` and ``thesis``,
``{run}_t``, ``{run}_q``, ``{run}_tau``, ``{run}_chi``, ``{run}_reference`` of the recorded
runs (:func:`arm3dof.tuning._pid_report.figure_inputs` builds both).
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

__all__ = ["FIGURE_NAMES", "PANELS", "fitness_figure", "render", "response_figure"]

#: response figure -> (recorded array, y label, with the reference)
PANELS = {
    "joints.png": ("q", "joint angle [rad]", True),
    "torques.png": ("tau", "applied torque [N m]", False),
    "chi.png": ("chi", "chi [rad/s^2]", False),
}

#: the files :func:`render` returns, in order
FIGURE_NAMES = ("fitness.png", *PANELS)

# The torques first: drawn into axes that held another panel, two corner pixels of its +-limit
# lines can come out differently; the other two panels come out as on new axes, pixel for pixel
# (tests/test_plots.py compares them).
_DRAWING_ORDER = ("torques.png", "joints.png", "chi.png")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _fixed_layout(fig, left: float, right: float, bottom: float, top: float, hspace: float = 0.12) -> None:
    """Margins in inches, set once: ``tight_layout`` measured every label twice, a fifth of the
    figures' drawing time. They hold tick labels of five characters (such as -1500) beside a
    two-line axis label (tests/test_plots.py)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left / w, right=1.0 - right / w, bottom=bottom / h, top=1.0 - top / h, hspace=hspace)


def _png(fig) -> bytes:
    data = _savefig(fig)
    _pyplot().close(fig)
    return data


def fitness_figure(spec: dict[str, Any], arrays: dict[str, np.ndarray]):
    """Best and mean cost per generation; the thesis's printed best where it is comparable."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    gens = np.arange(len(arrays["history_best"]))
    ax.semilogy(gens, arrays["history_best"], "-", lw=1.5, label="best")
    ax.semilogy(gens, arrays["history_mean"], ":", lw=1.2, label="mean")
    # The printed 0.5607 is a cost of the thesis's own experiment only; it lies below every
    # cost reachable on the printed equations (report.md, "Why the thesis's 0.5607 is not
    # reached"), so the axis is extended down to it: a reference line must be seen to be listed.
    line = spec["thesis_line"]
    if line is not None:
        ax.axhline(line, color="0.3", ls="--", lw=0.9, label=f"thesis's printed best {line}")
        low, high = ax.get_ylim()
        ax.set_ylim(min(low, 0.97 * line), high)
    ax.set_xlabel("generation")
    ax.set_ylabel(f"cost ({spec['objective'].upper()})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(f"pygad, population {spec['population']}, seed {spec['seed']}", fontsize="small")
    _fixed_layout(fig, left=0.95, right=0.15, bottom=0.55, top=0.3)
    return fig


def response_figure(spec: dict[str, Any], arrays: dict[str, np.ndarray], name: str, fig=None):
    """One of :data:`PANELS`: the tuned and the Table 5.1 runs, a joint per axes.

    ``fig``: a figure this function drew before, to draw into instead of a new one (its
    lines and legend are replaced; axes, ticks and fonts are kept, which saves a third of
    the drawing time).
    """
    plt = _pyplot()
    attr, ylabel, with_ref = PANELS[name]
    t_tuned, t_thesis = arrays["tuned_t"], arrays["thesis_t"]
    t_end = min(float(t_tuned[-1]), spec["step_window"]) if spec["step"] else float(t_tuned[-1])
    # Only the samples shown are drawn (the step window is 2 s of 5): Agg's time grows with the points.
    a = np.searchsorted(t_tuned, t_end, side="right")
    b = np.searchsorted(t_thesis, t_end, side="right")
    tuned, thesis = arrays[f"tuned_{attr}"], arrays[f"thesis_{attr}"]
    limit = spec["torque_limit"]
    if fig is None:
        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7.0, 6.5))
        fresh = True
    else:
        axes, fresh = fig.axes, False
    for j, ax in enumerate(axes):
        if not fresh:
            for line in list(ax.lines):
                line.remove()
            if ax.get_legend() is not None:
                ax.get_legend().remove()
            ax.set_prop_cycle(None)  # the same colours as on new axes
        ax.plot(t_tuned[:a], tuned[:a, j], "-", lw=1.3, label="tuned (tune-pid)")
        ax.plot(t_thesis[:b], thesis[:b, j], "--", lw=1.1, label="thesis Table 5.1 gains")
        if with_ref:
            ax.plot(t_tuned[:a], arrays["tuned_reference"][:a, j], ":", color="0.4", lw=1.0, label="reference")
        if attr == "tau":
            for s in (-1, 1):
                lab = f"+-{limit:g} N m limit" if s == 1 else None
                ax.axhline(s * limit, color="0.6", lw=0.8, ls="--", label=lab)
        if not fresh:
            ax.relim()
            ax.autoscale(True)
        ax.set_ylabel(f"joint {j + 1}\n{ylabel}")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(0.0, t_end)
    if fresh:
        _fixed_layout(fig, left=1.05, right=0.3, bottom=0.55, top=0.15)
    return fig


def _savefig(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    return buf.getvalue()


def render(spec: dict[str, Any], arrays: dict[str, np.ndarray]) -> dict[str, bytes]:
    """The PNG images of :data:`FIGURE_NAMES`, by file name."""
    images = {"fitness.png": _png(fitness_figure(spec, arrays))}
    fig = None
    for name in _DRAWING_ORDER:  # one figure for the three: each panel replaces the lines of the one before
        fig = response_figure(spec, arrays, name, fig)
        images[name] = _savefig(fig)
    _pyplot().close(fig)
    return {name: images[name] for name in FIGURE_NAMES}
