"""The files of a training run (``arm3dof train-rl --out DIR``), written from the trained model.

* ``policy.npz`` (the deterministic actor and the observation statistics as plain
  arrays: what :func:`arm3dof.agents.load_policy` evaluates, without torch and without
  unpickling), ``config.json`` (the full configuration);
* ``model.zip`` (the SB3 model) and ``vecnormalize.pkl`` (observation normalisation
  statistics, when the hyperparameters ask for it): SB3's own pickles, to resume training;
* ``training_curve.csv`` (one row per finished training episode: timesteps, return,
  length), ``evaluations.csv`` (the periodic deterministic evaluations: the thesis step
  through :func:`arm3dof.experiments.run_experiment`, and a fixed set of random
  start/target pairs), ``training_curve.png`` (both);
* ``training.json``: wall time, the parameters' hash, the final evaluation.
"""

from __future__ import annotations

import io
import math
import os
import pickle
import platform
from dataclasses import asdict
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np

import arm3dof
from arm3dof._io import atomic_write_bytes, atomic_write_text, staged_result, write_json
from arm3dof.agents.config import ENV_ID
from arm3dof.agents.network import POLICY_FILE, network_from_sb3
from arm3dof.agents.policy import CONFIG_FILE, MODEL_FILE, NORMALIZE_FILE
from arm3dof.agents.train import TrainConfig

__all__ = [
    "CURVE_FILE",
    "EVAL_FILE",
    "FINAL_ERROR_BOUND",
    "OUTPUT_FILES",
    "PLOT_FILE",
    "SUMMARY_FILE",
    "full_config",
    "plot_training",
    "training_figure",
    "write_outputs",
]

CURVE_FILE = "training_curve.csv"
EVAL_FILE = "evaluations.csv"
PLOT_FILE = "training_curve.png"
SUMMARY_FILE = "training.json"
#: [rad] the RL baseline's acceptance bound on the final error, |e(T)| <= 0.05 rad on every
#: joint (reports/rl/README.md; spec v1's ``final_error_max`` in :mod:`arm3dof.robust.plants`)
FINAL_ERROR_BOUND = 0.05


def _versions() -> dict[str, str]:
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "arm3dof": arm3dof.__version__,
    }


def full_config(config: TrainConfig, record: dict[str, Any], command: str, name: str) -> dict[str, Any]:
    """Build the ``config.json`` document (what the policy adapter and a re-run need)."""
    doc = asdict(config)
    doc.update(
        name=name,
        env_id=ENV_ID,
        normalize=config.normalize,
        env_bounds=record["env_bounds"],
        command=command,
        versions=_versions(),
    )
    return doc


def _csv(rows: list[list[Any]], header: list[str]) -> str:
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return "" if not math.isfinite(v) else repr(v)
        return str(v)

    return "\n".join([",".join(header)] + [",".join(fmt(v) for v in row) for row in rows]) + "\n"


def _evaluation_rows(evaluations: list[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    header = ["timesteps", "step_iae"]
    header += [f"step_final_error_{j}" for j in (1, 2, 3)]
    header += [f"step_settling_time_{j}" for j in (1, 2, 3)]
    header += ["step_max_abs_torque", "random_iae_mean", "random_final_error_max_mean", "random_final_error_max_worst"]
    rows = []
    for e in evaluations:
        rows.append(
            [e["timesteps"], e["step_iae"], *e["step_final_error"]]
            + [math.nan if v is None else float(v) for v in e["step_settling_time"]]
            + [e["step_max_abs_torque"], e["random_iae_mean"], e["random_final_error_max_mean"]]
            + [e["random_final_error_max_worst"]]
        )
    return header, rows


def _rolling_mean_per_timestep(steps: np.ndarray, values: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Average the last ``k`` episodes finished by each timestep at which one finished.

    ``steps`` ascending. Episodes of the ``n_envs`` environments finish together (at the
    500-step truncation, every env in the same vector step), so a mean per episode would
    give several values at one timestep and draw vertical saw-teeth; one value per
    timestep, the latest, is a function of time.
    """
    c = np.concatenate([[0.0], np.cumsum(values)])
    stop = np.arange(k, len(values) + 1)  # window values[stop - k : stop]
    mean = (c[stop] - c[stop - k]) / k
    at = steps[stop - 1]
    last = np.r_[at[1:] != at[:-1], True]
    return at[last], mean[last]


def _semilogy_finite(ax, x: np.ndarray, y: np.ndarray, style: str, label: str) -> None:
    """Plot the finite points of a series (in order); a series with none gets no legend entry."""
    ok = np.isfinite(y) & (y > 0)
    if ok.any():
        ax.semilogy(x[ok], y[ok], style, ms=4, label=label)


def plot_training(record: dict[str, Any], title: str = "") -> bytes:
    """PNG of the training curve (episode return) and the periodic evaluations (:func:`training_figure`)."""
    fig = training_figure(record, title)
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def training_figure(record: dict[str, Any], title: str = ""):
    """Draw the matplotlib figure of ``training_curve.png``.

    Three panels over timesteps: every episode's return (faint) with the mean of the last
    episodes; the deterministic evaluations' IAE [rad s]; their final errors [rad] against
    the RL acceptance bound |e(T)| <= :data:`FINAL_ERROR_BOUND` rad. Where the returns span
    more than a decade the return axis is symmetric-logarithmic, so that the first episodes
    (returns of -5000) and the plateau (-50) are both on it, instead of the first ones being
    cut off.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, sharex=True, figsize=(7.0, 8.0))
    if record["episodes"]:
        steps = np.array([e[0] for e in record["episodes"]], dtype=float)
        ret = np.array([e[2] for e in record["episodes"]], dtype=float)
        order = np.argsort(steps, kind="stable")
        steps, ret = steps[order], ret[order]
        ax1.plot(steps, ret, ".", ms=2, alpha=0.3, color="C0", label="episode")
        together = int(np.max(np.unique(steps, return_counts=True)[1]))  # episodes ending in one vector step
        k = min(len(ret), max(1, min(50, len(ret) // 10), together))
        at, mean = _rolling_mean_per_timestep(steps, ret, k)
        ax1.plot(at, mean, "-", color="C1", lw=1.6, label=f"mean of the last {k} episodes")
        magnitude = np.abs(ret[ret != 0.0])
        if magnitude.size and magnitude.max() > 10.0 * magnitude.min():
            ax1.set_yscale("symlog", linthresh=1.0)  # more than a decade: first episodes and plateau both on it
        ax1.legend(loc="best", fontsize="small")
    ax1.set_ylabel("training return")
    ax1.grid(True, which="major", alpha=0.3)
    ev = sorted(record["evaluations"], key=lambda e: e["timesteps"])
    if ev:
        x = np.array([e["timesteps"] for e in ev], dtype=float)

        def series(key):
            return np.array([np.nan if e[key] is None else float(e[key]) for e in ev])

        _semilogy_finite(ax2, x, series("step_iae"), "o-", "thesis step")
        _semilogy_finite(ax2, x, series("random_iae_mean"), "^-", "random start/target pairs: mean")
        step_error = np.array([max(abs(v) for v in e["step_final_error"]) for e in ev])
        _semilogy_finite(ax3, x, step_error, "o-", "thesis step: max over joints")
        _semilogy_finite(ax3, x, series("random_final_error_max_mean"), "^-", "random pairs: mean of the max")
        _semilogy_finite(ax3, x, series("random_final_error_max_worst"), "v:", "random pairs: worst max")
        # The bound inside the axes, and a decade above every point for the legend.
        shown = np.concatenate([line.get_ydata() for line in ax3.get_lines()] + [[FINAL_ERROR_BOUND]])
        ax3.axhline(
            FINAL_ERROR_BOUND,
            color="0.3",
            ls="--",
            lw=0.9,
            label=f"acceptance bound |e(T)| <= {FINAL_ERROR_BOUND:g} rad",
        )
        ax3.set_ylim(0.5 * float(np.min(shown)), 10.0 * float(np.max(shown)))
        if ax2.get_legend_handles_labels()[0]:
            ax2.legend(loc="best", fontsize="small")
        ax3.legend(loc="upper right", fontsize="small", ncols=2)
    ax2.set_ylabel("evaluation IAE [rad s]")
    ax3.set_ylabel("evaluation |e(T)| [rad]")
    ax3.set_xlabel("timesteps")
    for ax in (ax2, ax3):
        ax.grid(True, which="both", alpha=0.3)
    if title:
        ax1.set_title(title, fontsize="small")
    fig.tight_layout()
    return fig


#: Every file name ``train-rl`` writes into a policy folder (its result set).
OUTPUT_FILES = (MODEL_FILE, POLICY_FILE, NORMALIZE_FILE, CURVE_FILE, EVAL_FILE, PLOT_FILE, SUMMARY_FILE, CONFIG_FILE)


def write_outputs(
    out: Path, model, normalizer, config: TrainConfig, record: dict[str, Any], command: str
) -> list[Path]:
    """Write every output file of a run as ``out``'s result set, swapped in whole (:mod:`arm3dof._io`).

    The files are staged beside ``out`` and exchanged with the old policy folder in one
    rename, so ``evaluate`` never sees new weights with an old ``config.json``; files in
    ``out`` that ``train-rl`` does not write (``evaluate``'s plots) are kept.
    """
    out = Path(out)
    with staged_result(out, OUTPUT_FILES, command="train-rl") as stage:
        written = []
        buf = io.BytesIO()
        model.save(buf)
        atomic_write_bytes(stage / MODEL_FILE, buf.getvalue())
        written.append(MODEL_FILE)
        network_from_sb3(model, normalizer).save(stage / POLICY_FILE)  # what evaluation reads (no pickle)
        written.append(POLICY_FILE)
        if normalizer is not None:
            atomic_write_bytes(stage / NORMALIZE_FILE, pickle.dumps(normalizer))
            written.append(NORMALIZE_FILE)
        atomic_write_text(
            stage / CURVE_FILE,
            _csv([list(e) for e in record["episodes"]], ["timesteps", "episode", "return", "length"]),
        )
        header, rows = _evaluation_rows(record["evaluations"])
        atomic_write_text(stage / EVAL_FILE, _csv(rows, header))
        title = f"{config.algo.upper()} on {ENV_ID}, {config.env_kwargs.get('action')} actions, seed {config.seed}"
        atomic_write_bytes(stage / PLOT_FILE, plot_training(record, title))
        final = record["evaluations"][-1] if record["evaluations"] else {}
        summary = {
            "wall_seconds": record["wall_seconds"],
            "timesteps": record["timesteps_done"],
            "episodes": len(record["episodes"]),
            "parameters_sha256": record["parameters_sha256"],
            "normalization_sha256": record["normalization_sha256"],
            "final_evaluation": final,
            "machine": {"processor": platform.machine(), "cpu_count": _cpu_count(), "torch_threads": config.threads},
        }
        write_json(stage / SUMMARY_FILE, summary)
        written += [CURVE_FILE, EVAL_FILE, PLOT_FILE, SUMMARY_FILE]
        write_json(stage / CONFIG_FILE, full_config(config, record, command, out.name))
        written.append(CONFIG_FILE)
    return [out / name for name in written]


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
