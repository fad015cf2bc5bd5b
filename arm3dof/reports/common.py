"""Helpers shared by the report sections: tables, figures, provenance."""

from __future__ import annotations

import math
import os
import platform
import subprocess
from pathlib import Path

import numpy as np

from arm3dof._format import fmt, md_table  # re-exported: reports/robustness.py imports them from here
from arm3dof._io import atomic_write_bytes

__all__ = ["fmt", "git_commit", "md_table", "plt_agg", "rel_diff", "save_figure", "summary_stats", "versions"]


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
    import importlib.metadata as md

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
    import io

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
