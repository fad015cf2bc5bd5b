"""``arm3dof train-rl``: train a stable-baselines3 agent on ``Arm3DOF-v0``.

Examples::

    arm3dof train-rl                                   # PPO, raw torques, random step targets
    arm3dof train-rl --algo sac --timesteps 50000 --out runs/sac
    arm3dof train-rl --action fl --out runs/ppo_fl     # actions = chi, through feedback linearization
    arm3dof train-rl --config my_ppo.yml --reward effort=0.1 --reward tracking=1

Hyperparameters come from ``arm3dof/agents/hyperparams/<algo>.yml`` (rl-zoo3's layout,
see :mod:`arm3dof.agents.config`) or ``--config FILE``; ``--timesteps`` and ``--n-envs``
override its ``n_timesteps`` and ``n_envs``. torch runs on the CPU with a fixed number of
threads (``--threads``, default 1), the environments are seeded ``seed, seed + 1, ...``,
so the same command on the same machine gives the same parameters (``training.json``
records their SHA-256).

``--out DIR`` receives, each file written atomically once training has finished:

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

Bad values exit with code 2 and one line on stderr before anything is trained or written.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import math
import pickle
import platform
import shlex
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof._cli import (
    ArgumentParser,
    CommandError,
    check_writable_dir,
    non_negative_int,
    positive_float,
    positive_int,
    run_command,
)
from arm3dof.agents.config import (
    ALGOS,
    DEFAULT_ALGO,
    ENV_ID,
    algorithm_class,
    build_algo_kwargs,
    default_hyperparams_path,
    load_hyperparams,
    parse_normalize,
)
from arm3dof.agents.network import POLICY_FILE, network_from_sb3
from arm3dof.agents.policy import CONFIG_FILE, MODEL_FILE, NORMALIZE_FILE, PolicyController
from arm3dof.agents.wrappers import OBSERVATIONS, TrackingObservation

__all__ = [
    "DEFAULT_REWARD",
    "EVAL_RANDOM_SEED",
    "TrainConfig",
    "build_parser",
    "main",
    "make_env_kwargs",
    "parameters_sha256",
    "train",
]

PROG = "arm3dof train-rl"
MODELS = ("thesis", "rigid_body")
REFERENCES = ("random", "step", "ramp", "sine")
DISTURBANCES = ("none", "payload", "noise", "both")
ACTIONS = ("torque", "fl")
#: reward weights of ``train-rl`` (``--reward NAME=VALUE`` overrides one): the per-step IAE
#: of eq. 4.31 (the thesis's PIDGA fitness) and a small effort term; the environment's own
#: default, a squared error, gives almost no gradient near the target and left final errors of
#: ~0.07 rad after 1M PPO steps, against ~0.002 rad with this one (reports/rl/README.md).
DEFAULT_REWARD = {"tracking": 0.0, "tracking_abs": 1.0, "velocity": 0.0, "effort": 0.01}
#: seed of the fixed random start/target pairs of the periodic evaluation
EVAL_RANDOM_SEED = 20220
CURVE_FILE = "training_curve.csv"
EVAL_FILE = "evaluations.csv"
PLOT_FILE = "training_curve.png"
SUMMARY_FILE = "training.json"


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run depends on (``config.json`` is this, plus bookkeeping)."""

    algo: str = DEFAULT_ALGO
    timesteps: int = 100_000
    seed: int = 0
    n_envs: int = 1
    env_kwargs: dict[str, Any] = field(default_factory=dict)  #: keyword arguments of gym.make(ENV_ID)
    max_episode_steps: int = 500
    observation: str = "tracking"
    hyperparams: dict[str, Any] = field(default_factory=dict)  #: the rl-zoo3 section, as read
    hyperparams_file: str = ""
    eval_freq: int = 0  #: timesteps between evaluations (0: 10 evaluations per run)
    eval_episodes: int = 5  #: random start/target pairs per evaluation (0: the thesis step only)
    threads: int = 1

    @property
    def normalize(self) -> dict[str, Any] | None:
        return parse_normalize(self.hyperparams.get("normalize", False))

    @property
    def eval_every(self) -> int:
        return self.eval_freq if self.eval_freq > 0 else max(1, self.timesteps // 10)


# --------------------------------------------------------------------------- command line


def _reward_item(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number in {text!r}") from None
    if not math.isfinite(number) or number < 0:
        raise argparse.ArgumentTypeError(f"reward weight must be finite and non-negative, got {text!r}")
    return name, number


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Train a stable-baselines3 agent on Arm3DOF-v0.")
    a = p.add_argument_group("agent")
    a.add_argument("--algo", choices=ALGOS, default=DEFAULT_ALGO, help=f"algorithm (default {DEFAULT_ALGO})")
    a.add_argument("--timesteps", type=positive_int, help="environment steps (default: the file's n_timesteps)")
    a.add_argument("--seed", type=non_negative_int, default=0, help="seed of the agent and environments (default 0)")
    a.add_argument("--n-envs", type=positive_int, help="parallel environments (default: the file's n_envs)")
    a.add_argument("--config", metavar="FILE", help="rl-zoo3 style YAML (default arm3dof/agents/hyperparams/ALGO.yml)")
    a.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1)")
    e = p.add_argument_group("environment")
    e.add_argument("--model", choices=MODELS, default="thesis", help="plant model (default thesis)")
    e.add_argument("--reference", choices=REFERENCES, default="random", help="training targets (default random)")
    e.add_argument("--disturbance", choices=DISTURBANCES, default="none", help="thesis section 5.3 (default none)")
    e.add_argument(
        "--action", choices=ACTIONS, default="torque", help="torque: raw joint torques; fl: chi through feedback lin."
    )
    e.add_argument("--nominal-model", choices=MODELS, help="fl: model of the linearization (default: the plant's)")
    e.add_argument("--chi-limit", type=positive_float, help="fl: chi of a full action [rad/s^2] (default 100)")
    e.add_argument("--episode-seconds", type=positive_float, default=5.0, help="episode length [s] (default 5)")
    e.add_argument("--control-period", type=positive_float, default=0.01, help="action hold time [s] (default 0.01)")
    e.add_argument(
        "--reward",
        type=_reward_item,
        action="append",
        metavar="NAME=VALUE",
        help="reward weight (tracking, tracking_abs, velocity, effort, termination), repeatable; "
        "default tracking_abs=1 effort=0.01 termination=10, the others 0",
    )
    e.add_argument("--observation", choices=OBSERVATIONS, default="tracking", help="agent input (default tracking)")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", help="output directory (default runs/rl-ALGO-seedN)")
    o.add_argument(
        "--eval-freq", type=non_negative_int, default=0, help="timesteps between evaluations (0: 10 per run)"
    )
    o.add_argument(
        "--eval-episodes", type=non_negative_int, default=5, help="random start/target pairs per evaluation (default 5)"
    )
    o.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def make_env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """``gym.make`` keyword arguments (JSON-able) from the command line."""
    if args.action != "fl":
        given = [n for n in ("nominal_model", "chi_limit") if getattr(args, n) is not None]
        if given:
            names = ", ".join(f"--{n.replace('_', '-')}" for n in given)
            raise CommandError(f"{names} applies to --action fl only")
    kw: dict[str, Any] = {
        "model": args.model,
        "reference": args.reference,
        "disturbance": args.disturbance,
        "control_period": args.control_period,
        "episode_seconds": args.episode_seconds,
        "action": "chi" if args.action == "fl" else "torque",
    }
    if args.action == "fl":
        kw["nominal_model"] = args.nominal_model or args.model
        kw["chi_limit"] = 100.0 if args.chi_limit is None else args.chi_limit
    weights = dict(args.reward or ())
    if len(weights) != len(args.reward or ()):
        raise CommandError("--reward names a weight twice")
    kw["reward_weights"] = {**DEFAULT_REWARD, **weights}
    return kw


def _check_env(config: TrainConfig):
    """Build one environment (validates every keyword) and return it, with its bounds."""
    import gymnasium as gym

    import arm3dof  # noqa: F401  (registers Arm3DOF-v0)

    env = gym.make(ENV_ID, max_episode_steps=config.max_episode_steps, **config.env_kwargs)
    base = env.unwrapped
    return env, (float(base.angle_bound), float(base.velocity_bound))


def _config_from_args(args: argparse.Namespace) -> TrainConfig:
    path = Path(args.config) if args.config else default_hyperparams_path(args.algo)
    hyper = load_hyperparams(path, ENV_ID)
    timesteps = args.timesteps if args.timesteps is not None else hyper.get("n_timesteps")
    if timesteps is None:
        raise CommandError(f"--timesteps not given and {str(path)!r} has no n_timesteps")
    timesteps = _as_positive_int(timesteps, "n_timesteps", path)
    n_envs = _as_positive_int(args.n_envs if args.n_envs is not None else hyper.get("n_envs", 1), "n_envs", path)
    hyper = {**hyper, "n_timesteps": timesteps, "n_envs": n_envs}
    env_kwargs = make_env_kwargs(args)
    steps = env_kwargs["episode_seconds"] / env_kwargs["control_period"]
    if abs(steps - round(steps)) > 1e-9 * steps or round(steps) < 1:
        raise CommandError(
            f"--episode-seconds {args.episode_seconds:g} is not a whole number of --control-period "
            f"{args.control_period:g}"
        )
    return TrainConfig(
        algo=args.algo,
        timesteps=timesteps,
        seed=args.seed,
        n_envs=n_envs,
        env_kwargs=env_kwargs,
        max_episode_steps=int(round(steps)),
        observation=args.observation,
        hyperparams=hyper,
        hyperparams_file=_display_path(path),
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        threads=args.threads,
    )


def _as_positive_int(value: Any, name: str, path: Path) -> int:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise CommandError(f"{name} in {str(path)!r} must be a positive integer, got {value!r}") from None
    if not math.isfinite(number) or number < 1 or number != int(number):
        raise CommandError(f"{name} in {str(path)!r} must be a positive integer, got {value!r}")
    return int(number)


def _display_path(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        from arm3dof.agents.config import HYPERPARAMS_DIR

        try:
            return "arm3dof/agents/hyperparams/" + str(path.resolve().relative_to(HYPERPARAMS_DIR))
        except ValueError:
            return str(path)


# --------------------------------------------------------------------------- training


def parameters_sha256(model) -> str:
    """SHA-256 of the policy's parameters (names, shapes and float bytes, in state-dict order)."""
    h = hashlib.sha256()
    for name, tensor in model.policy.state_dict().items():
        arr = tensor.detach().cpu().numpy()
        h.update(name.encode())
        h.update(str(arr.shape).encode())
        h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def _normalizer_sha256(normalizer) -> str | None:
    if normalizer is None:
        return None
    rms = normalizer.obs_rms
    h = hashlib.sha256()
    for arr in (rms.mean, rms.var, np.array([rms.count])):
        h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    return h.hexdigest()


def _evaluation_targets(n: int, seed: int = EVAL_RANDOM_SEED) -> list[tuple[np.ndarray, np.ndarray]]:
    """Fixed (start, target) pairs drawn like ``reference="random"`` (uniform in the joint box)."""
    from arm3dof.envs.arm import RANDOM_HIGH, RANDOM_LOW

    rng = np.random.default_rng(seed)
    return [(rng.uniform(RANDOM_LOW, RANDOM_HIGH), rng.uniform(RANDOM_LOW, RANDOM_HIGH)) for _ in range(n)]


def evaluate_during_training(controller: PolicyController, config: TrainConfig) -> dict[str, Any]:
    """Deterministic evaluation: the thesis step, and fixed random start/target pairs."""
    from arm3dof.experiments import run_experiment
    from arm3dof.metrics import compute_metrics
    from arm3dof.model.reference import StepReference
    from arm3dof.simulation import simulate

    plant = config.env_kwargs.get("model", "thesis")
    step = compute_metrics(run_experiment(controller, "step", plant=plant))
    iae, worst = [], []
    for start, target in _evaluation_targets(config.eval_episodes):
        res = simulate(
            controller,
            plant=plant,
            reference=StepReference(tuple(target)),
            seconds=config.env_kwargs.get("episode_seconds", 5.0),
            q0=start,
        )
        m = compute_metrics(res)
        iae.append(m["iae"])
        worst.append(max(abs(v) for v in m["final_error"]))
    nan = float("nan")
    return {
        "step_iae": step["iae"],
        "step_final_error": step["final_error"],
        "step_settling_time": [j["settling_time"] for j in step["joints"]],
        "step_max_abs_torque": max(max(abs(a), abs(b)) for a, b in zip(step["torque"]["min"], step["torque"]["max"])),
        "random_iae_mean": float(np.mean(iae)) if iae else nan,
        "random_final_error_max_mean": float(np.mean(worst)) if worst else nan,
        "random_final_error_max_worst": float(np.max(worst)) if worst else nan,
    }


def _make_callback(config: TrainConfig, normalizer, bounds, log, progress: bool):
    from stable_baselines3.common.callbacks import BaseCallback

    class _Recorder(BaseCallback):
        """Training curve (Monitor episodes), periodic evaluations, optional progress bar."""

        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.episodes: list[tuple[int, int, float, int]] = []
            self.evaluations: list[dict[str, Any]] = []
            self.next_eval = config.eval_every
            self.bar = None

        def _on_training_start(self) -> None:
            if progress:
                from tqdm import tqdm

                self.bar = tqdm(total=config.timesteps, unit="step", dynamic_ncols=True, file=sys.stderr)

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", ()):
                ep = info.get("episode")
                if ep is not None:
                    self.episodes.append((self.num_timesteps, len(self.episodes) + 1, float(ep["r"]), int(ep["l"])))
            if self.bar is not None:
                self.bar.update(self.num_timesteps - self.bar.n)
            if self.num_timesteps >= self.next_eval:
                self.next_eval += config.eval_every
                self.evaluate()
            return True

        def evaluate(self) -> None:
            controller = PolicyController(
                network_from_sb3(self.model, normalizer),
                env_kwargs=config.env_kwargs,
                observation=config.observation,
                env_bounds=bounds,
            )
            row = {"timesteps": self.num_timesteps, **evaluate_during_training(controller, config)}
            self.evaluations.append(row)
            recent = [e[2] for e in self.episodes[-20:]]
            text = (
                f"{self.num_timesteps:>9d} steps  return {np.mean(recent) if recent else float('nan'):9.2f}  "
                f"step IAE {row['step_iae']:.4f} |e(T)| <= {max(abs(v) for v in row['step_final_error']):.4f}  "
                f"random IAE {row['random_iae_mean']:.3f} |e(T)| {row['random_final_error_max_mean']:.4f}"
            )
            if self.bar is not None:
                self.bar.write(text)
            else:
                log(text)

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()

    return _Recorder()


def _make_vec_env(config: TrainConfig):
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    wrapper = TrackingObservation if config.observation == "tracking" else None
    venv = make_vec_env(
        ENV_ID,
        n_envs=config.n_envs,
        seed=config.seed,
        env_kwargs={**config.env_kwargs, "max_episode_steps": config.max_episode_steps},
        wrapper_class=wrapper,
        vec_env_cls=DummyVecEnv,
    )
    normalize = config.normalize
    if normalize is not None:
        kw = dict(normalize)
        if "gamma" in config.hyperparams and "gamma" not in kw:
            kw["gamma"] = float(config.hyperparams["gamma"])  # as rl-zoo3 does
        venv = VecNormalize(venv, **kw)
    return venv


def train(config: TrainConfig, *, progress: bool = False, log=print) -> tuple[Any, Any, dict[str, Any]]:
    """Train an agent; return ``(model, normalizer or None, record)``.

    ``record`` holds the training curve (``episodes``), the periodic ``evaluations``,
    ``wall_seconds``, ``env_bounds`` and the parameters' hash.
    """
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    import arm3dof  # noqa: F401  (registers Arm3DOF-v0)

    torch.set_num_threads(config.threads)
    env, bounds = _check_env(config)
    env.close()
    cls = algorithm_class(config.algo)
    algo_kwargs = build_algo_kwargs(config.algo, config.hyperparams)
    policy = config.hyperparams.get("policy", "MlpPolicy")
    start = time.perf_counter()
    venv = _make_vec_env(config)
    normalizer = venv if isinstance(venv, VecNormalize) else None
    model = cls(policy, venv, seed=config.seed, device="cpu", verbose=0, **algo_kwargs)
    recorder = _make_callback(config, normalizer, bounds, log, progress)
    model.learn(total_timesteps=config.timesteps, callback=recorder, progress_bar=False)
    wall = time.perf_counter() - start
    if not recorder.evaluations or recorder.evaluations[-1]["timesteps"] != model.num_timesteps:
        recorder.evaluate()
    venv.close()
    record = {
        "episodes": recorder.episodes,
        "evaluations": recorder.evaluations,
        "wall_seconds": wall,
        "env_bounds": list(bounds),
        "timesteps_done": int(model.num_timesteps),
        "parameters_sha256": parameters_sha256(model),
        "normalization_sha256": _normalizer_sha256(normalizer),
    }
    return model, normalizer, record


# --------------------------------------------------------------------------- outputs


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


def write_outputs(
    out: Path, model, normalizer, config: TrainConfig, record: dict[str, Any], command: str
) -> list[Path]:
    """Write every output file of a run into ``out``, each atomically (``config.json`` last)."""
    from arm3dof._io import atomic_write_bytes, atomic_write_text, write_json

    out.mkdir(parents=True, exist_ok=True)
    written = []
    buf = io.BytesIO()
    model.save(buf)
    atomic_write_bytes(out / MODEL_FILE, buf.getvalue())
    written.append(out / MODEL_FILE)
    network_from_sb3(model, normalizer).save(out / POLICY_FILE)  # what evaluation reads (no pickle)
    written.append(out / POLICY_FILE)
    if normalizer is not None:
        atomic_write_bytes(out / NORMALIZE_FILE, pickle.dumps(normalizer))
        written.append(out / NORMALIZE_FILE)
    elif (out / NORMALIZE_FILE).exists():
        (out / NORMALIZE_FILE).unlink()  # a stale file from an earlier run would be loaded
    atomic_write_text(
        out / CURVE_FILE, _csv([list(e) for e in record["episodes"]], ["timesteps", "episode", "return", "length"])
    )
    header, rows = _evaluation_rows(record["evaluations"])
    atomic_write_text(out / EVAL_FILE, _csv(rows, header))
    title = f"{config.algo.upper()} on {ENV_ID}, {config.env_kwargs.get('action')} actions, seed {config.seed}"
    atomic_write_bytes(out / PLOT_FILE, plot_training(record, title))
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
    write_json(out / SUMMARY_FILE, summary)
    written += [out / CURVE_FILE, out / EVAL_FILE, out / PLOT_FILE, out / SUMMARY_FILE]
    write_json(out / CONFIG_FILE, full_config(config, record, command, out.name))
    written.append(out / CONFIG_FILE)
    return written


def _cpu_count() -> int:
    import os

    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _run(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    # Validate everything (hyperparameters against the algorithm, the environment's
    # keywords, the output directory) before training or writing anything.
    config = _config_from_args(args)
    build_algo_kwargs(config.algo, config.hyperparams)
    env, _ = _check_env(config)
    env.close()
    out = check_writable_dir(args.out or f"runs/rl-{config.algo}-seed{config.seed}")
    command = "arm3dof train-rl " + shlex.join(sys.argv[1:] if argv is None else argv)

    log = (lambda *a, **k: None) if args.quiet else print
    progress = not args.quiet and sys.stderr.isatty()
    log(
        f"training {config.algo.upper()} on {ENV_ID} for {config.timesteps} steps ({config.n_envs} envs, "
        f"seed {config.seed}, {config.env_kwargs['action']} actions, {config.env_kwargs['reference']} references)"
    )
    model, normalizer, record = train(config, progress=progress, log=log)
    try:
        written = write_outputs(out, model, normalizer, config, record, command)
    except OSError as exc:
        raise CommandError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}") from None
    final = record["evaluations"][-1]
    log(
        f"done in {record['wall_seconds']:.1f} s; thesis step: IAE {final['step_iae']:.4f}, final error "
        f"{[round(v, 4) for v in final['step_final_error']]} rad; parameters sha256 {record['parameters_sha256'][:16]}"
    )
    log(f"wrote {', '.join(p.name for p in written)} in {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``arm3dof train-rl``; returns the exit code (2 for bad input)."""
    return run_command(PROG, lambda: _run(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
