"""Helpers shared by the report sections: tables, figures, provenance."""

from __future__ import annotations

import importlib.metadata as md
import io
import math
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof._format import fmt, md_table  # re-exported: reports/robustness.py imports them from here
from arm3dof._io import atomic_write_bytes

__all__ = [
    "cdf_figure",
    "fmt",
    "git_commit",
    "md_table",
    "plt_agg",
    "rel_diff",
    "save_figure",
    "summary_stats",
    "versions",
]


#: the columns of the thesis's headline comparison (MPC against PIDGA under the thesis's own disturbance), in the
#: thesis reproduction and in the comparison section alike
HEADLINE_COLUMNS = [
    "disturbance at",
    "MPC IAE",
    "PIDGA IAE",
    "lower IAE",
    "MPC joint-1 overshoot [%]",
    "PIDGA joint-1 overshoot [%]",
    "MPC settling 1 / 2 / 3 [s]",
    "PIDGA settling 1 / 2 / 3 [s]",
]


def headline_row(at: str, mpc: dict, pid: dict) -> list[str]:
    """One row of :data:`HEADLINE_COLUMNS` from the two runs' metrics documents (:func:`arm3dof.metrics.compute_metrics`)."""
    return [
        at,
        fmt(mpc["iae"]),
        fmt(pid["iae"]),
        "MPC" if mpc["iae"] < pid["iae"] else "PIDGA",
        fmt(mpc["joints"][0]["overshoot"]),
        fmt(pid["joints"][0]["overshoot"]),
        " / ".join(fmt(j["settling_time"]) for j in mpc["joints"]),
        " / ".join(fmt(j["settling_time"]) for j in pid["joints"]),
    ]


def rel_diff(ours: float, thesis: float) -> float:
    """(ours - thesis) / |thesis| in %, or NaN where the thesis value is 0."""
    if thesis == 0 or not math.isfinite(ours):
        return float("nan")
    return 100.0 * (ours - thesis) / abs(thesis)


def versions() -> dict[str, str]:
    """Return the versions of Python and of the packages the results depend on (for provenance)."""
    out = {"python": platform.python_version()}
    for pkg in ("arm3dof", "numpy", "scipy", "numba", "pygad", "gymnasium", "stable-baselines3", "torch", "control"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def git_commit() -> str:
    """Return the checkout's commit (``git rev-parse HEAD``), or ``"unknown"`` outside a git checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True, timeout=10
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def save_figure(fig, path: Path) -> None:
    """Save a matplotlib figure atomically as PNG with no timestamp metadata."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    atomic_write_bytes(path, buf.getvalue())
    import matplotlib.pyplot as plt

    plt.close(fig)


def plt_agg():
    """Return ``matplotlib.pyplot`` on the Agg backend unless ``MPLBACKEND`` chooses one (no display needed)."""
    import matplotlib

    if os.environ.get("MPLBACKEND") is None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def summary_stats(x: np.ndarray) -> dict[str, float]:
    """Return mean, p5, median, p95 and max of the finite values of ``x`` (all NaN when none is finite)."""
    x = np.asarray(x, dtype=np.float64)
    finite = x[np.isfinite(x)]
    if finite.size == 0:
        return {
            "mean": float("nan"),
            "p5": float("nan"),
            "median": float("nan"),
            "p95": float("nan"),
            "max": float("nan"),
        }
    return {
        "mean": float(finite.mean()),
        "p5": float(np.percentile(finite, 5)),
        "median": float(np.median(finite)),
        "p95": float(np.percentile(finite, 95)),
        "max": float(finite.max()),
    }


#: the metrics :func:`cdf_figure` draws by default: attribute -> axis label
_LABELS = {
    "iae": "IAE [rad s]",
    "overshoot": "max overshoot [%]",
    "settling_time": "max settling time [s]",
    "peak_torque": "peak |tau| [N m]",
}


def _log_scale(values: np.ndarray) -> bool:
    v = values[np.isfinite(values) & (values > 0)]
    return v.size > 1 and v.max() / v.min() >= 100.0


def cdf_figure(evaluations: dict[str, Any], title: str, labels: dict[str, str] | None = None):
    """Draw the empirical CDFs of four metrics, one line per evaluation (log x where they span decades).

    ``labels`` maps an attribute to its axis label; default IAE, overshoot, settling time, peak torque.
    """
    plt = plt_agg()
    labels = _LABELS if labels is None else labels
    fig, axes = plt.subplots(1, len(labels), figsize=(15, 3.6))
    for ax, (key, label) in zip(axes, labels.items()):
        everything = np.concatenate([np.asarray(getattr(e, key), dtype=np.float64) for e in evaluations.values()])
        log = _log_scale(everything)
        for name, e in evaluations.items():
            v = np.sort(np.asarray(getattr(e, key), dtype=np.float64))
            v = v[np.isfinite(v)]
            if log:
                v = v[v > 0]  # a log axis cannot show 0 (e.g. no overshoot); the CDF starts above it
            y = np.arange(1, v.size + 1) / max(len(getattr(e, key)), 1)
            ax.step(v, y, where="post", label=name, lw=1.2)
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(label + (" (log)" if log else ""))
        ax.set_ylim(0, 1.01)
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("share of plants <= x")
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
