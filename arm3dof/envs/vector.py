"""The native vector environment of ``Arm3DOF-v0``: every sub-environment in one compiled call."""

from __future__ import annotations

import copy
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space
from numba import njit, prange

from arm3dof.envs import _kernels as E
from arm3dof.envs.arm import Arm3DOFEnv
from arm3dof.limits import MAX_ENVS

__all__ = ["Arm3DOFVectorEnv"]

_F64 = np.dtype(np.float64)
# Info keys of a step, with their columns in the kernel's output.
_STEP_KEYS = (
    ("reward_tracking", E.O_TRACKING),
    ("reward_tracking_abs", E.O_TRACKING_ABS),
    ("reward_velocity", E.O_VELOCITY),
    ("reward_effort", E.O_EFFORT),
    ("reward_termination", E.O_TERMINATION),
)


_ERR_NONFINITE = E.ERR_NONFINITE


@njit(cache=True, inline="always")
def _any_nonfinite(actions, active):
    for i in range(actions.shape[0]):
        if active[i]:
            for j in range(3):
                if not math.isfinite(actions[i, j]):
                    return True
    return False


@njit(cache=True)
def _vec_step(cfg, st, actions, ref, dist, active, obs, out, codes):
    """:func:`~arm3dof.envs._kernels.env_step` for every environment i with ``active[i]``, in order.

    Environment i steps with its own configuration row ``cfg[i]``: the same settings for
    every row, but under ``plants`` each row carries its own episode's plant. Every
    environment is independent of the others, so each gives bit for bit the transitions of
    a single environment. Returns ``ERR_NONFINITE`` (nothing stepped) if any active action
    is not finite.
    """
    if _any_nonfinite(actions, active):
        return _ERR_NONFINITE
    for i in range(st.shape[0]):
        codes[i] = E.env_step(cfg[i], st[i], actions[i], ref[i], dist[i], obs[i], out[i]) if active[i] else 0
    return 0


@njit(cache=True, parallel=True)
def _vec_step_parallel(cfg, st, actions, ref, dist, active, obs, out, codes):
    """:func:`_vec_step` on numba's threads (same results: the environments are independent)."""
    if _any_nonfinite(actions, active):
        return _ERR_NONFINITE
    for i in prange(st.shape[0]):
        codes[i] = E.env_step(cfg[i], st[i], actions[i], ref[i], dist[i], obs[i], out[i]) if active[i] else 0
    return 0


class Arm3DOFVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of :class:`~arm3dof.envs.arm.Arm3DOFEnv` stepped by one parallel kernel.

    ``gym.make_vec("Arm3DOF-v0", num_envs=64, vectorization_mode="vector_entry_point",
    **kwargs)`` builds it; ``kwargs`` are those of :class:`Arm3DOFEnv` (``render_mode``
    ``"rgb_array"`` only); episodes end after ``episode_seconds``, as a single environment's,
    and an optional ``max_episode_steps`` (``make_vec`` passes it when given) shortens them as
    ``TimeLimit`` does for a single environment.
    ``parallel=True`` spreads the sub-environments over numba's threads: faster on idle
    cores, but on an oversubscribed machine numba's OpenMP layer can be many times slower
    than one thread (``OMP_WAIT_POLICY=passive`` avoids that), hence the serial default.

    Sub-environment i behaves exactly as a single environment made with the same
    arguments and reset with seed ``seed + i`` (an ``int`` seed) or ``seed[i]`` (a list)
    and stepped with the same actions: same observations, rewards, terminations,
    truncations and info values, bit for bit. Each sub-environment keeps its own random
    generator (and, under ``plants``, draws its own arm at each reset, in the reset's
    ``infos["plant"]``), and episodes restart in Gymnasium's default ``AutoresetMode.NEXT_STEP``:
    the step after an episode ends resets that sub-environment (its action is ignored,
    its reward is 0) and returns the first observation of the new episode.

    ``infos`` follow Gymnasium's vector convention: each key of the single environment's
    info maps to an array over the sub-environments and ``"_key"`` to a boolean mask of
    the sub-environments that have it (step keys are absent for those that were reset).
    ``reset(options={"reset_mask": mask, ...})`` resets only the masked ones; other
    options go to every reset sub-environment.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(
        self, num_envs: int = 1, *, max_episode_steps: int | None = None, parallel: bool = False, **kwargs: Any
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if num_envs > MAX_ENVS:
            raise ValueError(
                f"num_envs must be at most {MAX_ENVS} (one copy of the episode tables each), got {num_envs}"
            )
        if kwargs.get("render_mode") not in (None, "rgb_array"):
            raise ValueError(f"the vector environment renders only 'rgb_array', got {kwargs['render_mode']!r}")
        first = Arm3DOFEnv(**kwargs)
        self.envs = [first] + [copy.deepcopy(first) for _ in range(int(num_envs) - 1)]
        self.num_envs = int(num_envs)
        self.render_mode = first.render_mode
        self.metadata = {**self.metadata, "render_fps": first.metadata["render_fps"]}
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, self.num_envs)
        self.action_space = batch_space(first.action_space, self.num_envs)
        steps = first.max_episode_steps
        if max_episode_steps is not None:
            if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, (int, np.integer)):
                raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
            if max_episode_steps < 1:
                raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
            steps = min(steps, int(max_episode_steps))
        self.max_episode_steps = steps
        # One array per kind of state, the sub-environments working on views of it, so
        # that their own reset code fills the batch in place (the configuration too: a
        # reset under plants writes its new plant's parameters into its row).
        self._cfg = np.stack([env._cfg for env in self.envs])
        self._cfg[:, E.C_TRUNC] = steps
        self._st = np.stack([env._st for env in self.envs])
        self._ref = np.stack([env._ref for env in self.envs])
        self._dist = np.stack([env._dist for env in self.envs])
        for i, env in enumerate(self.envs):
            env._cfg, env._st, env._ref, env._dist = self._cfg[i], self._st[i], self._ref[i], self._dist[i]
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        if not isinstance(parallel, bool):
            raise ValueError(f"parallel must be True or False, got {parallel!r}")
        self.parallel = parallel
        self._kernel = _vec_step_parallel if parallel else _vec_step

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the sub-environments: an ``int`` seed gives sub-environment i seed ``seed + i``, a list one each.

        ``options`` are a single environment's, plus ``reset_mask`` (reset only those marked).
        """
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, bool):
            raise ValueError(f"seed must be None, a non-negative integer or a list of them, got {seed!r}")
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"expected {n} seeds, got {len(seeds)}")
        for i, s in enumerate(seeds):  # every seed checked before any sub-environment is reset
            if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0):
                raise ValueError(f"seed[{i}] must be None or a non-negative integer, got {s!r}")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(n, dtype=np.bool_)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_:
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({n},), got {mask!r}")
        obs = np.empty((n, E.OBS_SIZE), dtype=np.float32)
        times = np.zeros(n)
        ee = np.zeros((n, 3))
        plants = np.ones((n, 6))
        for i in range(n):
            env = self.envs[i]
            if mask[i]:
                obs[i], info = env.reset(seed=seeds[i], options=options)
                ee[i] = info["ee_position"]
                if "plant" in info:
                    plants[i] = info["plant"]
                self._autoreset[i] = False
            else:
                obs[i] = env._observe()
        infos = {"time": times, "_time": mask.copy(), "ee_position": ee, "_ee_position": mask.copy()}
        if self.envs[0].plants is not None:
            infos["plant"], infos["_plant"] = plants, mask.copy()
        return obs, infos

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-environment with its row of ``actions`` (num_envs, 3) in one compiled call."""
        n = self.num_envs
        a = actions if type(actions) is np.ndarray else np.asarray(actions)
        if a.shape != (n, 3):
            raise ValueError(f"actions must have shape ({n}, 3), got shape {a.shape}")
        if a.dtype.kind not in "fiub":
            raise ValueError(f"actions must be real numbers, got dtype {a.dtype}")
        if a.dtype is not _F64 or not a.flags.c_contiguous:
            # float64, C-contiguous: one compiled signature (float32 -> float64 is exact).
            a = np.ascontiguousarray(a, dtype=np.float64)
        restart = self._autoreset
        stepped = ~restart
        obs = np.empty((n, E.OBS_SIZE), dtype=np.float32)
        out = np.empty((n, E.OUT_SIZE))
        codes = np.empty(n, dtype=np.int64)
        if self._kernel(self._cfg, self._st, a, self._ref, self._dist, stepped, obs, out, codes) < 0:
            raise ValueError(f"actions must be finite, got {actions!r} (the state is unchanged)")
        for i in np.flatnonzero(restart):
            obs[i], info = self.envs[i].reset()
            out[i] = 0.0
            out[i, E.O_EE : E.O_EE + 3] = info["ee_position"]
        terminated = (codes & E.TERMINATED) != 0
        truncated = (codes & E.TRUNCATED) != 0
        self._autoreset = terminated | truncated
        infos: dict[str, Any] = {}
        for key, col in _STEP_KEYS:
            infos[key] = out[:, col]
            infos["_" + key] = stepped.copy()
        infos["tau"] = out[:, E.O_TAU : E.O_TAU + 3]
        infos["_tau"] = stepped.copy()
        infos["disturbance"] = out[:, E.O_DIST : E.O_DIST + 3]
        infos["_disturbance"] = stepped.copy()
        infos["ee_position"] = out[:, E.O_EE : E.O_EE + 3]
        infos["_ee_position"] = np.ones(n, dtype=np.bool_)
        infos["time"] = out[:, E.O_TIME]
        infos["_time"] = np.ones(n, dtype=np.bool_)
        infos["runaway"] = terminated.copy()
        infos["_runaway"] = stepped
        return obs, out[:, E.O_REWARD].copy(), terminated, truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Return each sub-environment's frame (None without a render mode)."""
        if self.render_mode is None:
            gym.logger.warn("You are calling render method without specifying any render mode.")
            return None
        frames = []
        for env in self.envs:
            frame = env.render()
            assert frame is not None  # render_mode "rgb_array": every sub-environment draws its frame
            frames.append(frame)
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Close every sub-environment."""
        for env in self.envs:
            env.close()
