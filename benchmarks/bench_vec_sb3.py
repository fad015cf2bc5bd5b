"""SB3 env steps/s: the native ``Arm3DOFSB3VecEnv`` against SB3's ``DummyVecEnv``, in this process.

    python benchmarks/bench_vec_sb3.py [--n-envs 8] [--steps 4000] [--repeats 2]

For each of PPO and SAC (the hyperparameters of ``arm3dof/agents/hyperparams/<algo>.yml``
with ``--n-envs`` environments, tracking observations, ``train-rl``'s reward, one torch
thread) the same ``--steps`` environment steps are trained on both vector environments,
best of ``--repeats``, and the steps per second and their ratio are printed; first the bare
stepping rate (random actions, no learning), which bounds what any algorithm can gain.
Both vector environments give the same trajectories for the same seed
(``tests/test_sb3_vec_env.py``), so the runs do the same work.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def _config(algo: str, n_envs: int, steps: int):
    """``train-rl --algo ALGO --n-envs N --timesteps STEPS``'s configuration, from its own parser."""
    from arm3dof.commands import train_rl

    args = train_rl.build_parser().parse_args(["--algo", algo, "--n-envs", str(n_envs), "--timesteps", str(steps)])
    return train_rl._config_from_args(args)


def _bare(vec_env: str, n_envs: int, steps: int) -> float:
    from arm3dof.agents.train import _make_vec_env

    venv = _make_vec_env(_config("ppo", n_envs, steps), vec_env)
    venv.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps // n_envs, n_envs, 3)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        venv.step(a)
    wall = time.perf_counter() - t0
    venv.close()
    return len(actions) * n_envs / wall


def _train(algo: str, vec_env: str, n_envs: int, steps: int) -> float:
    import torch

    from arm3dof.agents.config import algorithm_class, build_algo_kwargs
    from arm3dof.agents.train import _make_vec_env

    torch.set_num_threads(1)
    config = _config(algo, n_envs, steps)
    venv = _make_vec_env(config, vec_env)
    kwargs = build_algo_kwargs(algo, config.hyperparams)
    model = algorithm_class(algo)(config.hyperparams.get("policy", "MlpPolicy"), venv, seed=0, device="cpu", **kwargs)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    venv.close()
    return model.num_timesteps / wall


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n-envs", type=int, default=8, help="environments per vector env (default 8)")
    ap.add_argument("--steps", type=int, default=4000, help="environment steps per run (default 4000)")
    ap.add_argument("--repeats", type=int, default=2, help="runs of each, best reported (default 2)")
    args = ap.parse_args(argv)
    if args.n_envs < 1 or args.steps < args.n_envs or args.repeats < 1:
        ap.error(f"need n-envs >= 1, steps >= n-envs, repeats >= 1, got {args.n_envs}, {args.steps}, {args.repeats}")
    import arm3dof  # noqa: F401  (registers Arm3DOF-v0)

    _bare("native", 1, 10)  # load the compiled kernels outside the timings
    _bare("dummy", 1, 10)
    runs = [("bare stepping (random actions)", _bare)] + [
        (f"{algo.upper()} training", lambda v, n, s, a=algo: _train(a, v, n, s)) for algo in ("ppo", "sac")
    ]
    print(f"{args.n_envs} environments, {args.steps} environment steps per run, best of {args.repeats}")
    for name, fn in runs:
        rate = {v: max(fn(v, args.n_envs, args.steps) for _ in range(args.repeats)) for v in ("dummy", "native")}
        print(
            f"{name}: DummyVecEnv {rate['dummy']:.0f} steps/s, Arm3DOFSB3VecEnv {rate['native']:.0f} steps/s, "
            f"ratio native / dummy {rate['native'] / rate['dummy']:.2f}x"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
