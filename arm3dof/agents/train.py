"""Training a stable-baselines3 agent on ``Arm3DOF-v0`` (the library behind ``arm3dof train-rl``).

Hyperparameters come from ``arm3dof/agents/hyperparams/<algo>.yml`` (rl-zoo3's layout,
see :mod:`arm3dof.agents.config`). :class:`TrainConfig` is everything a run depends on;
:func:`train` builds the seeded environments (``seed, seed + 1, ...``), trains on the CPU
with a fixed number of torch threads, records the training curve and periodic
deterministic evaluations, and returns the model. The same configuration on the same
machine gives the same parameters (:func:`parameters_sha256`). The files a run writes are
:mod:`arm3dof.agents.outputs`; the command line is :mod:`arm3dof.commands.train_rl`.
"""

from __future__ import annotations

import hashlib
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from arm3dof.agents.config import (
    DEFAULT_ALGO,
    ENV_ID,
    algorithm_class,
    build_algo_kwargs,
    parse_normalize,
    parse_policy_kwargs,
)
from arm3dof.agents.network import network_from_sb3
from arm3dof.agents.policy import PolicyController
from arm3dof.agents.wrappers import TrackingObservation
from arm3dof.envs.arm import Arm3DOFEnv

__all__ = [
    "DEFAULT_REWARD",
    "EVAL_RANDOM_SEED",
    "VEC_ENVS",
    "TrainConfig",
    "TrainingDiverged",
    "check_env",
    "evaluate_during_training",
    "parameters_sha256",
    "train",
]

#: reward weights of ``train-rl`` (``--reward NAME=VALUE`` overrides one), also the
#: environment's defaults (``RewardWeights()``, termination 10): the per-step IAE of eq. 4.31
#: (the thesis's PIDGA fitness) and a small effort term; a squared error (``tracking``) gives
#: almost no gradient near the target and left final errors of ~0.07 rad after 1M PPO steps,
#: against ~0.002 rad with this one (reports/rl/README.md).
DEFAULT_REWARD = {"tracking": 0.0, "tracking_abs": 1.0, "velocity": 0.0, "effort": 0.01}
#: seed of the fixed random start/target pairs of the periodic evaluation
EVAL_RANDOM_SEED = 20220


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
        """``VecNormalize`` keyword arguments from the hyperparameters' ``normalize``; None: no normalisation."""
        return parse_normalize(self.hyperparams.get("normalize", False))

    @property
    def eval_every(self) -> int:
        """Timesteps between evaluations: ``eval_freq``, or a tenth of the run when it is 0."""
        return self.eval_freq if self.eval_freq > 0 else max(1, self.timesteps // 10)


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
    """Draw fixed (start, target) pairs like ``reference="random"`` (uniform in the joint box)."""
    # lazy: not at train-rl's start-up: --help and argument errors stay light
    from arm3dof.envs.arm import RANDOM_HIGH, RANDOM_LOW

    rng = np.random.default_rng(seed)
    return [(rng.uniform(RANDOM_LOW, RANDOM_HIGH), rng.uniform(RANDOM_LOW, RANDOM_HIGH)) for _ in range(n)]


def evaluate_during_training(controller: PolicyController, config: TrainConfig) -> dict[str, Any]:
    """Deterministic evaluation: the thesis step, and fixed random start/target pairs."""
    # lazy: not at train-rl's start-up: --help and argument errors stay light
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


def _shown(value: float | np.floating | None, spec: str) -> str:
    """``value`` formatted with ``spec``, or ``-`` (as wide) when there is none or it is not finite."""
    if value is None or not math.isfinite(value):
        return f"{'-':>{spec.split('.')[0] or 1}}"
    return format(value, spec)


class TrainingDiverged(ValueError):
    """Training reached non-finite numbers (the policy's parameters, or a rollout's values).

    Its message is one line naming the step and the hyperparameters that scale the update;
    raised at once, so nothing of the run is written.
    """


#: hyperparameters (and ``policy_kwargs`` keys) that scale an update: named by the divergence message
_SCALES = ("learning_rate", "ent_coef", "vf_coef", "max_grad_norm", "clip_range", "tau")
_POLICY_SCALES = ("log_std_init", "optimizer_kwargs")


def _suspects(config: TrainConfig) -> str:
    """Name the update scales the run's file sets (``learning_rate 1, log_std_init 100``), for the message."""
    hyper = config.hyperparams
    given = [f"{k} {hyper[k]}" for k in _SCALES if k in hyper]
    try:
        kwargs = parse_policy_kwargs(hyper.get("policy_kwargs"))
    except ValueError:  # pragma: no cover - checked before training
        kwargs = {}
    given += [f"{k} {kwargs[k]}" for k in _POLICY_SCALES if k in kwargs]
    if not given:
        return "the update's scales are SB3's defaults"
    return f"{config.hyperparams_file or 'the hyperparameters'} set {', '.join(given)}"


def _diverged(config: TrainConfig, step: int, what: str) -> TrainingDiverged:
    return TrainingDiverged(f"training diverged at step {step:,}: {what} ({_suspects(config)})")


def _non_finite_parameters(policy) -> str | None:
    """Return the first of ``policy``'s parameters holding a NaN or an infinity, by name; None if all are finite."""
    import torch

    with torch.no_grad():
        for name, tensor in policy.named_parameters():
            if not bool(torch.isfinite(tensor).all()):
                return name
    return None


def _non_finite_rollout(model) -> str | None:
    """Say what of the last rollout is not finite (on-policy buffers: rewards, values, returns), or None."""
    buffer = getattr(model, "rollout_buffer", None)
    if buffer is None or not getattr(buffer, "full", False):
        return None
    for name in ("rewards", "values", "returns", "log_probs"):
        arr = getattr(buffer, name, None)
        if arr is not None and not np.all(np.isfinite(arr)):
            return name
    return None


#: [env steps] how often the guard looks at the policy's parameters (SAC and TD3 end a rollout
#: every step or few; PPO at most every rollout)
GUARD_EVERY = 1000


def _divergence_guard(config: TrainConfig):
    """Stop training at once (an SB3 callback) when the policy's parameters or a rollout stop being finite.

    At a rollout's end, its rewards, values and returns (PPO's buffer; a NumPy pass over
    ``n_steps x n_envs`` numbers), and every :data:`GUARD_EVERY` steps the parameters (one
    ``torch.isfinite`` pass over the network); the parameters again when training ends, so
    that the last update is checked before anything is written. A policy whose output turns
    non-finite in between is stopped by torch's distribution check (:func:`train`).
    """
    from stable_baselines3.common.callbacks import BaseCallback

    class _Guard(BaseCallback):
        def __init__(self) -> None:
            super().__init__(verbose=0)
            self.next_check = 0

        def _check_parameters(self) -> None:
            self.next_check = self.num_timesteps + GUARD_EVERY
            name = _non_finite_parameters(self.model.policy)
            if name is not None:
                raise _diverged(config, self.num_timesteps, f"the policy's parameter {name} is not finite")

        def _on_rollout_end(self) -> None:
            what = _non_finite_rollout(self.model)
            if what is not None:
                raise _diverged(config, self.num_timesteps, f"the rollout's {what} are not finite")
            if self.num_timesteps >= self.next_check:
                self._check_parameters()

        def _on_training_end(self) -> None:
            self._check_parameters()

        def _on_step(self) -> bool:
            return True

    return _Guard()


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
            if self.bar is not None:  # SB3 finishes its last rollout past the request: the bar stops at 100 %
                self.bar.update(min(self.num_timesteps, config.timesteps) - self.bar.n)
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
            text = (  # "-" where nothing is measured yet (no finished episode, no random pairs)
                f"{self.num_timesteps:>9d} steps  return {_shown(np.mean(recent) if recent else None, '9.2f')}  "
                f"step IAE {_shown(row['step_iae'], '.4f')} |e(T)| <= "
                f"{_shown(max(abs(v) for v in row['step_final_error']), '.4f')}  "
                f"random IAE {_shown(row['random_iae_mean'], '.3f')} |e(T)| "
                f"{_shown(row['random_final_error_max_mean'], '.4f')}"
            )
            if self.bar is not None:
                self.bar.write(text)
            else:
                log(text)

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.close()

    return _Recorder()


#: ``train-rl --vec-env`` choices: SB3's DummyVecEnv of single environments (the default,
#: what the shipped policies were trained with) or :class:`~arm3dof.agents.sb3_vec_env.Arm3DOFSB3VecEnv`
VEC_ENVS = ("dummy", "native")


def _make_vec_env(config: TrainConfig, vec_env: str = "dummy"):
    from stable_baselines3.common.vec_env import VecEnv, VecNormalize

    env_kwargs = {**config.env_kwargs, "max_episode_steps": config.max_episode_steps}
    if vec_env == "native":
        # lazy: subclasses an SB3 class: imports stable_baselines3 and torch (the rl extra)
        from arm3dof.agents.sb3_vec_env import Arm3DOFSB3VecEnv

        # Seeded as make_vec_env seeds a DummyVecEnv: sub-environment i resets first with seed + i.
        venv: VecEnv = Arm3DOFSB3VecEnv(config.n_envs, env_kwargs, observation=config.observation)
        venv.seed(config.seed)
    elif vec_env == "dummy":
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv

        wrapper = TrackingObservation if config.observation == "tracking" else None
        venv = make_vec_env(
            ENV_ID,
            n_envs=config.n_envs,
            seed=config.seed,
            env_kwargs=env_kwargs,
            wrapper_class=wrapper,
            vec_env_cls=DummyVecEnv,
        )
    else:
        raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {vec_env!r}")
    normalize = config.normalize
    if normalize is not None:
        kw = dict(normalize)
        if "gamma" in config.hyperparams and "gamma" not in kw:
            kw["gamma"] = float(config.hyperparams["gamma"])  # as rl-zoo3 does
        venv = VecNormalize(venv, **kw)
    return venv


def train(
    config: TrainConfig, *, progress: bool = False, log=print, vec_env: str = "dummy"
) -> tuple[Any, Any, dict[str, Any]]:
    """Train an agent; return ``(model, normalizer or None, record)``.

    ``vec_env`` (:data:`VEC_ENVS`) picks how the ``n_envs`` environments are stepped; both
    give the same observations, rewards and resets for the same seed.

    ``record`` holds the training curve (``episodes``), the periodic ``evaluations``,
    ``wall_seconds``, ``env_bounds`` and the parameters' hash.
    """
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(config.threads)
    env, bounds = check_env(config)
    env.close()
    cls = algorithm_class(config.algo)
    algo_kwargs = build_algo_kwargs(config.algo, config.hyperparams)
    policy = config.hyperparams.get("policy", "MlpPolicy")
    start = time.perf_counter()
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {vec_env!r}")
    venv = _make_vec_env(config, vec_env)
    normalizer = venv if isinstance(venv, VecNormalize) else None
    model = cls(policy, venv, seed=config.seed, device="cpu", verbose=0, **algo_kwargs)
    recorder = _make_callback(config, normalizer, bounds, log, progress)
    from stable_baselines3.common.callbacks import CallbackList

    try:
        model.learn(
            total_timesteps=config.timesteps,
            callback=CallbackList([_divergence_guard(config), recorder]),
            progress_bar=False,
        )
    except ValueError as exc:
        # torch's distributions refuse non-finite parameters (a 65-line message with the tensor):
        # the update before this step made the policy's output NaN or infinite
        if isinstance(exc, TrainingDiverged) or "found invalid values" not in str(exc):
            raise
        first = str(exc).split("\n", 1)[0]
        parameter = first.split("Expected parameter ", 1)[-1].split(" ", 1)[0] if "Expected parameter" in first else "?"
        raise _diverged(
            config, model.num_timesteps, f"the policy's action distribution got a non-finite {parameter}"
        ) from None
    finally:
        if recorder.bar is not None:
            recorder.bar.close()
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


def check_env(config: TrainConfig):
    """Build one environment (validates every keyword) and return it, with its bounds."""
    env = gym.make(ENV_ID, max_episode_steps=config.max_episode_steps, **config.env_kwargs)
    base = env.unwrapped
    assert isinstance(base, Arm3DOFEnv)  # what ENV_ID makes
    return env, (float(base.angle_bound), float(base.velocity_bound))
