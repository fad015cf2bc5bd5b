"""Reinforcement-learning baseline: stable-baselines3 agents on ``Arm3DOF-v0``.

* :mod:`arm3dof.agents.train` (``arm3dof train-rl``) trains PPO, SAC or TD3 with the
  hyperparameters of ``arm3dof/agents/hyperparams/<algo>.yml`` (rl-zoo3's layout);
* :mod:`arm3dof.agents.evaluate` (``arm3dof evaluate``) runs a trained policy through the
  thesis's experiments and prints the same metrics as ``arm3dof simulate --json``;
* :class:`PolicyController` (:func:`load_policy`) is a trained policy as a
  :class:`~arm3dof.simulation.SampledController`, so it runs through
  :func:`arm3dof.simulate` and :func:`arm3dof.experiments.run_experiment` like the
  classical controllers.

Importing this package imports neither torch nor stable-baselines3, and neither does loading
and evaluating a policy (``policy.npz``, :mod:`arm3dof.agents.network`); training does.
"""

from arm3dof.agents.config import ALGOS, DEFAULT_ALGO, ENV_ID, load_hyperparams
from arm3dof.agents.network import PolicyNetwork
from arm3dof.agents.policy import PolicyController, export_policy, load_policy, read_policy_config
from arm3dof.agents.wrappers import TrackingObservation, tracking_features

__all__ = [
    "ALGOS",
    "DEFAULT_ALGO",
    "ENV_ID",
    "Arm3DOFSB3VecEnv",
    "PolicyController",
    "PolicyNetwork",
    "TrackingObservation",
    "export_policy",
    "load_hyperparams",
    "load_policy",
    "read_policy_config",
    "tracking_features",
]


def __getattr__(name: str):
    # Arm3DOFSB3VecEnv subclasses an SB3 class: imported on first use only, so that importing
    # this package still imports neither stable-baselines3 nor torch.
    if name == "Arm3DOFSB3VecEnv":
        # lazy: subclasses an SB3 class: imports stable_baselines3 and torch (the rl extra)
        from arm3dof.agents.sb3_vec_env import Arm3DOFSB3VecEnv

        return Arm3DOFSB3VecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
