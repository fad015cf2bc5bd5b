"""Reinforcement-learning baseline: stable-baselines3 agents on ``Arm3DOF-v0``.

* ``arm3dof train-rl`` (:mod:`arm3dof.agents.train`) trains PPO, SAC or TD3 with the
  hyperparameters of ``arm3dof/agents/hyperparams/<algo>.yml`` (rl-zoo3's layout);
* ``arm3dof evaluate`` (:mod:`arm3dof.agents.evaluate`) runs a trained policy through the
  thesis's experiments and prints the same metrics as ``arm3dof simulate --json``;
* :class:`PolicyController` (:func:`load_policy`) is a trained policy as a
  :class:`~arm3dof.simulation.SampledController`, so it runs through
  :func:`arm3dof.simulate` and :func:`arm3dof.experiments.run_experiment` like the
  classical controllers.

Importing this package imports neither torch nor stable-baselines3; loading a policy does.
"""

from arm3dof.agents.config import ALGOS, DEFAULT_ALGO, ENV_ID, load_hyperparams
from arm3dof.agents.policy import PolicyController, load_policy, read_policy_config
from arm3dof.agents.wrappers import TrackingObservation, tracking_features

__all__ = [
    "ALGOS",
    "DEFAULT_ALGO",
    "ENV_ID",
    "PolicyController",
    "TrackingObservation",
    "load_hyperparams",
    "load_policy",
    "read_policy_config",
    "tracking_features",
]
