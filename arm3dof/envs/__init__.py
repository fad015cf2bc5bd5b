"""Gymnasium environments (registered by string entry point; importing this is cheap).

* ``Arm3DOF-v0``: :class:`arm3dof.envs.arm.Arm3DOFEnv` (its docstring documents the
  spaces, the reward and every argument). Registered without ``max_episode_steps``: the
  environment truncates itself after ``episode_seconds`` (500 steps of the default 5 s of
  10 ms), so the episode length follows that argument (Gymnasium's ``TimeLimit`` is only
  added when ``gym.make`` is given ``max_episode_steps``); the environment's own
  ``env.spec.max_episode_steps`` is that length. ``reward_threshold`` is
  :data:`REWARD_THRESHOLD`.

Gymnasium 1.x loads no ``gymnasium.envs`` entry points, so ``gym.make("Arm3DOF-v0")``
needs ``import arm3dof`` first; where nothing imports it (``SubprocVecEnv`` workers,
rl-zoo3's tools) use ``gym.make("arm3dof:Arm3DOF-v0")``, which imports the package.
* Native vector environment: :class:`arm3dof.envs.vector.Arm3DOFVectorEnv`, through
  ``gym.make_vec("Arm3DOF-v0", num_envs, vectorization_mode="vector_entry_point")``.
* :class:`arm3dof.envs.wrappers.FeedbackLinearizationWrapper`: actions as the synthetic
  control chi (feedback linearization with a nominal model).
* :class:`arm3dof.envs.wrappers.SampledPolicy`: a policy of the environment as a
  sampled controller of :func:`arm3dof.simulate` (same transitions as the environment).

The classes are imported on first use (``from arm3dof.envs import Arm3DOFEnv``), so that
``import arm3dof`` does not load numba kernels it may never need.
"""

from __future__ import annotations

import importlib
from typing import Any

from gymnasium.envs.registration import register, registry

ENV_ID = "Arm3DOF-v0"
MAX_EPISODE_STEPS = 500  # the default episode (5 s of 10 ms control steps); not registered, see register_envs

#: The return that counts as solving the default task: the thesis's analytic MPC law
#: (omega0 = 7.5 rad/s, xi = 0.74, section 4.2) applied every 10 ms as a chi action scores
#: -61.97 on the default episode (the 5 s thesis step, default reward); this is that return
#: rounded down, so a policy that reaches it tracks the step as well as the thesis's law
#: by the reward it is trained on (``tests/test_env.py`` recomputes it).
REWARD_THRESHOLD = -62.0

_LAZY = {
    "Arm3DOFEnv": "arm3dof.envs.arm",
    "RewardWeights": "arm3dof.envs.arm",
    "Arm3DOFVectorEnv": "arm3dof.envs.vector",
    "FeedbackLinearizationWrapper": "arm3dof.envs.wrappers",
    "SampledPolicy": "arm3dof.envs.wrappers",
    "observation_bound": "arm3dof.envs._kernels",  # compiled: a policy's law bounds its input the same way
}

__all__ = ["ENV_ID", "MAX_EPISODE_STEPS", "REWARD_THRESHOLD", *_LAZY, "register_envs"]


def register_envs() -> None:
    """Register ``Arm3DOF-v0`` (idempotent). Called on ``import arm3dof``."""
    if ENV_ID in registry:
        return
    register(
        id=ENV_ID,
        entry_point="arm3dof.envs.arm:Arm3DOFEnv",
        vector_entry_point="arm3dof.envs.vector:Arm3DOFVectorEnv",
        reward_threshold=REWARD_THRESHOLD,
        # No max_episode_steps: the env truncates itself after episode_seconds (a fixed
        # TimeLimit of 500 would cut gym.make(..., episode_seconds=10) at 5 s).
    )


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
