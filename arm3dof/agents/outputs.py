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
import pickle
import platform
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof.agents.config import ENV_ID
from arm3dof.agents.network import POLICY_FILE, network_from_sb3
from arm3dof.agents.policy import CONFIG_FILE, MODEL_FILE, NORMALIZE_FILE
from arm3dof.agents.train import TrainConfig

__all__ = [
    "CURVE_FILE",
    "EVAL_FILE",
    "OUTPUT_FILES",
    "PLOT_FILE",
    "SUMMARY_FILE",
    "full_config",
    "plot_training",
    "write_outputs",
]

CURVE_FILE = "training_curve.csv"
EVAL_FILE = "evaluations.csv"
PLOT_FILE = "training_curve.png"
SUMMARY_FILE = "training.json"


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    import arm3dof

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "torch": torch.__version__,
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "arm3dof": arm3dof.__version__,
    }


def full_config(config: TrainConfig, record: dict[str, Any], command: str, name: str) -> dict[str, Any]:
    """The ``config.json`` document (what the policy adapter and a re-run need)."""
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


def plot_training(record: dict[str, Any], title: str = "") -> bytes:
    """PNG of the training curve (episode return) and the periodic evaluations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(7.0, 6.0))
    if record["episodes"]:
        steps = np.array([e[0] for e in record["episodes"]], dtype=float)
        ret = np.array([e[2] for e in record["episodes"]], dtype=float)
        ax1.plot(steps, ret, ".", ms=2, alpha=0.3, color="C0", label="episode")
        k = max(1, min(50, len(ret) // 10))
        smooth = np.convolve(ret, np.ones(k) / k, mode="valid")
        ax1.plot(steps[k - 1 :], smooth, color="C0", lw=1.5, label=f"mean of {k}")
        lo = np.percentile(ret, 5)
        ax1.set_ylim(lo - 0.05 * abs(lo), max(0.0, float(np.max(ret))) + 0.05 * abs(lo))
        ax1.legend(loc="lower right", fontsize="small")
    ax1.set_ylabel("training return")
    ax1.grid(True, alpha=0.3)
    ev = record["evaluations"]
    if ev:
        steps = [e["timesteps"] for e in ev]
        ax2.semilogy(steps, [e["step_iae"] for e in ev], "o-", label="thesis step: IAE [rad s]")
        ax2.semilogy(
            steps, [max(abs(v) for v in e["step_final_error"]) for e in ev], "s-", label="step: max |e(T)| [rad]"
        )
        ax2.semilogy(steps, [e["random_final_error_max_mean"] for e in ev], "^-", label="random: mean max |e(T)| [rad]")
        ax2.axhline(0.05, color="0.5", ls="--", lw=0.8)
        ax2.legend(loc="best", fontsize="small")
    ax2.set_xlabel("timesteps")
    ax2.set_ylabel("deterministic evaluation")
    ax2.grid(True, which="both", alpha=0.3)
    if title:
        ax1.set_title(title, fontsize="small")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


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
    from arm3dof._io import atomic_write_bytes, atomic_write_text, staged_result, write_json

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
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1
