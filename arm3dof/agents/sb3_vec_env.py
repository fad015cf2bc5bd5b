"""A stable-baselines3 ``VecEnv`` over the native vector environment of ``Arm3DOF-v0``.

SB3 accepts only its own ``VecEnv`` (or single Gymnasium environments that it wraps in a
``DummyVecEnv``, one Python ``step`` per sub-environment). :class:`Arm3DOFSB3VecEnv`
steps every sub-environment in one compiled call of
:class:`~arm3dof.envs.vector.Arm3DOFVectorEnv` and presents the result as SB3 expects:

1. ``step_wait`` returns ``(obs, rewards, dones, infos)`` with ``dones = terminated or
   truncated``, ``infos`` a list of one dict per sub-environment (the single
   environment's info keys), ``info["TimeLimit.truncated"]`` as ``DummyVecEnv`` sets it;
2. a finished sub-environment is reset in the same step (SB3's convention, where
   Gymnasium's vector environments reset on the next one): its last observation goes to
   ``info["terminal_observation"]`` and ``obs`` holds the first of the new episode;
3. ``info["episode"] = {"r", "l", "t"}`` at the end of each episode, as SB3's
   ``Monitor`` writes it (return rounded to 6 decimals, length, seconds since creation);
4. with ``observation="tracking"`` the observations are
   :func:`~arm3dof.agents.wrappers.tracking_features` (``TrackingObservation``'s).

Seeding follows ``DummyVecEnv``: ``seed(s)`` makes the next ``reset`` reset
sub-environment i with seed ``s + i``; automatic resets draw from each sub-environment's
own generator. Sub-environment i is therefore the same, step for step, as ``DummyVecEnv``'s
i-th environment built by ``make_vec_env(..., seed=s)`` (``tests/test_sb3_vec_env.py``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from arm3dof.agents.wrappers import OBSERVATIONS, TrackingObservation, tracking_features
from arm3dof.envs.vector import Arm3DOFVectorEnv

__all__ = ["Arm3DOFSB3VecEnv"]


class Arm3DOFSB3VecEnv(VecEnv):
    """``n_envs`` copies of ``Arm3DOF-v0`` as one SB3 ``VecEnv`` (see the module docstring).

    Parameters
    ----------
    n_envs
        Number of sub-environments, >= 1.
    env_kwargs
        Keyword arguments of :class:`~arm3dof.envs.arm.Arm3DOFEnv` (``max_episode_steps``
        included, as ``gym.make`` takes it).
    observation
        ``"tracking"`` (default, the features ``train-rl`` uses) or ``"raw"``.
    parallel
        Step the sub-environments on numba's threads (see
        :class:`~arm3dof.envs.vector.Arm3DOFVectorEnv`).
    """

    def __init__(
        self,
        n_envs: int = 1,
        env_kwargs: dict[str, Any] | None = None,
        *,
        observation: str = "tracking",
        parallel: bool = False,
    ) -> None:
        if observation not in OBSERVATIONS:
            raise ValueError(f"observation must be one of {OBSERVATIONS}, got {observation!r}")
        self.venv = Arm3DOFVectorEnv(n_envs, parallel=parallel, **dict(env_kwargs or {}))
        self.observation = observation
        space = self.venv.single_observation_space
        if observation == "tracking":
            space = TrackingObservation(self.venv.envs[0]).observation_space
        super().__init__(self.venv.num_envs, space, self.venv.single_action_space)
        self.render_mode = self.venv.render_mode
        self._actions: np.ndarray | None = None
        self._returns = np.zeros(self.num_envs)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._start = time.time()

    def _features(self, obs: np.ndarray) -> np.ndarray:
        return tracking_features(obs) if self.observation == "tracking" else obs

    def reset(self) -> VecEnvObs:
        """Reset every sub-environment with the seeds and options SB3 set (one options dict for all)."""
        seeds = [s if s is None else int(s) for s in self._seeds]
        options = dict(self._options[0]) if self._options else {}
        if any(o != options for o in self._options):
            raise ValueError(f"reset options must be the same for every sub-environment, got {self._options!r}")
        obs, info = self.venv.reset(seed=seeds, options=options or None)
        self.reset_infos = [{"ee_position": info["ee_position"][i].copy()} for i in range(self.num_envs)]
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self._reset_seeds()
        self._reset_options()
        return self._features(obs)

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions that :meth:`step_wait` applies."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """Step every sub-environment in one call; finished ones reset at once, as SB3's ``DummyVecEnv`` does.

        The infos carry ``terminal_observation``, ``TimeLimit.truncated`` and the Monitor-like
        ``episode`` record, so that SB3's callbacks and loggers see what they see with
        ``DummyVecEnv`` and ``Monitor``.
        """
        if self._actions is None:
            raise RuntimeError("step_wait called before step_async")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions.reshape(self.num_envs, -1))
        self._actions = None
        dones = terminated | truncated
        rewards = reward.astype(np.float32)  # DummyVecEnv's reward buffer is float32
        # Monitor accumulates the float rewards of each step.
        for i in range(self.num_envs):
            self._returns[i] += float(reward[i])
        self._lengths += 1
        # Column by column: Python scalars for per-environment numbers, a fresh row for vectors.
        cols = [(k, v.tolist() if v.ndim == 1 else list(v.copy())) for k, v in info.items() if not k.startswith("_")]
        infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            d = {k: c[i] for k, c in cols}
            if dones[i]:
                d["episode"] = {
                    "r": round(float(self._returns[i]), 6),
                    "l": int(self._lengths[i]),
                    "t": round(time.time() - self._start, 6),
                }
            d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            infos.append(d)
        features = self._features(obs)
        if dones.any():
            # SB3 resets in the same step: keep the last observation, start the new episodes now.
            for i in np.flatnonzero(dones).tolist():
                infos[i]["terminal_observation"] = features[i].copy()
            new_obs, new_info = self.venv.reset(options={"reset_mask": dones})
            features = features.copy()
            features[dones] = self._features(new_obs[dones])
            for i in np.flatnonzero(dones).tolist():
                self.reset_infos[i] = {"ee_position": new_info["ee_position"][i].copy()}
            self._returns[dones] = 0.0
            self._lengths[dones] = 0
        return features, rewards, dones, infos

    def close(self) -> None:
        """Close the native vector environment and its renderers."""
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Return each sub-environment's rendered frame (None for all without a render mode)."""
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)

    def _envs(self, indices: VecEnvIndices) -> list[gym.Env]:
        return [self.venv.envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Return attribute ``attr_name`` of the sub-environments ``indices``."""
        return [getattr(env, attr_name) for env in self._envs(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set attribute ``attr_name`` of the sub-environments ``indices`` to ``value``."""
        for env in self._envs(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call method ``method_name`` of the sub-environments ``indices`` and return the results."""
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in self._envs(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Return False for every sub-environment: they are bare, the wrappers' work is done here."""
        # The sub-environments are bare Arm3DOFEnv; the tracking features are applied here,
        # and the Monitor-like "episode" info is written here too.
        return [False for _ in self._get_indices(indices)]
