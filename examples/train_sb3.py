"""Train Stable-Baselines3's PPO on ``Arm3DOF-v0`` and compare its return with the registered threshold.

Needs the ``rl`` extra (``pip install -e ".[rl]"``). The id ``"arm3dof:Arm3DOF-v0"`` imports
the package first, so it also works in ``SubprocVecEnv`` workers, which start from a
fresh interpreter. ``env.spec.reward_threshold`` is the return of the thesis's MPC law on
the default episode (:data:`arm3dof.envs.REWARD_THRESHOLD`); a run of this length does not
reach it (``arm3dof train-rl`` and ``reports/rl/`` train for 1M steps).

    python examples/train_sb3.py --steps 200000
    python examples/train_sb3.py --quick          # 256 steps: checks the plumbing only
"""

from __future__ import annotations

import argparse

import gymnasium as gym
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

ENV_ID = "arm3dof:Arm3DOF-v0"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000, help="training steps (default 100000)")
    parser.add_argument("--quick", action="store_true", help="256 steps, 2 environments")
    args = parser.parse_args(argv)
    steps = 256 if args.quick else args.steps

    venv = make_vec_env(ENV_ID, n_envs=2, seed=0)  # 5 s episodes of 500 steps of 10 ms
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=64, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=steps)

    env = Monitor(gym.make(ENV_ID))
    mean, _ = evaluate_policy(model, env, n_eval_episodes=1, deterministic=True)
    print(f"PPO after {steps} steps: return {mean:.1f} on the thesis step; solved at {env.spec.reward_threshold:g}")


if __name__ == "__main__":
    main()
