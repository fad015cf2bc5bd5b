"""Training steps/s with ``train-rl --plants``: SAC by (train_freq, gradient_steps), and PPO.

    python benchmarks/bench_rl_plants.py [--steps 2000] [--ppo-steps 8192] [--sac 1,1 8,8 8,2 ...]
                                         [--vec-env dummy native]

Each SAC setting trains ``--steps`` environment steps after 100 random ones (``learning_starts``
100; the rest of ``arm3dof/agents/hyperparams/sac.yml``), one environment, one torch thread,
on the randomized arm (``--plants``: disturbance both, 10 s episodes); PPO trains
``--ppo-steps`` with ``ppo.yml`` (8 environments) for each ``--vec-env``, on the randomized
arm and, as the baseline in the same process, on the nominal arm with the same episodes
(``--disturbance both --episode-seconds 10``): their ratio is what the randomization costs
(a new arm per reset; the stepping kernel is the same, each row carrying its own plant).
Prints environment steps over ``train``'s wall time (the model's construction and SAC's 100
random steps included, the final evaluation not) and, for PPO, the wall time its file's
``n_timesteps`` takes per seed at that rate. SAC's cost is the gradient steps per
environment step, gradient_steps / train_freq; the environment itself is ~1000x faster.
"""

from __future__ import annotations

import argparse

#: ``train-rl`` options of the nominal baseline: the episodes of ``--plants``, on the nominal arm
NOMINAL = ["--disturbance", "both", "--episode-seconds", "10"]


def _config(algo: str, steps: int, extra: dict, env: list[str] | None = None):
    from dataclasses import replace

    from arm3dof.commands import train_rl

    env = ["--plants"] if env is None else env
    args = train_rl.build_parser().parse_args(["--algo", algo, *env, "--timesteps", str(steps)])
    config = train_rl._config_from_args(args)
    return replace(config, hyperparams={**config.hyperparams, **extra}, eval_freq=10**9, eval_episodes=0)


def _rate(config, vec_env: str = "dummy") -> float:
    from arm3dof.agents.train import train

    _, _, record = train(config, log=lambda *a: None, vec_env=vec_env)
    return record["timesteps_done"] / record["wall_seconds"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--ppo-steps", type=int, default=8192)
    p.add_argument("--sac", nargs="*", default=["1,1", "8,8", "8,2", "16,2", "64,8"], metavar="FREQ,GRAD")
    p.add_argument("--vec-env", nargs="+", default=["dummy", "native"], choices=["dummy", "native"])
    args = p.parse_args()
    for item in args.sac:
        freq, grad = (int(v) for v in item.split(","))
        extra = {"train_freq": freq, "gradient_steps": grad, "learning_starts": 100}
        rate = _rate(_config("sac", args.steps + 100, extra))
        print(f"SAC train_freq {freq:3d} gradient_steps {grad:3d} ({grad / freq:.3f} per step): {rate:7.1f} steps/s")
    if args.ppo_steps:
        from arm3dof.agents.config import default_hyperparams_path, load_hyperparams

        full = float(load_hyperparams(default_hyperparams_path("ppo"))["n_timesteps"])
        for vec_env in args.vec_env:
            nominal = _rate(_config("ppo", args.ppo_steps, {}, NOMINAL), vec_env)
            rate = _rate(_config("ppo", args.ppo_steps, {}), vec_env)
            print(
                f"PPO ppo.yml, 8 envs, --vec-env {vec_env}: nominal arm {nominal:7.1f} steps/s, --plants "
                f"{rate:7.1f} steps/s (ratio {rate / nominal:.2f}); its {full:.0f} steps take "
                f"{full / rate / 3600:.2f} h per seed"
            )


if __name__ == "__main__":
    main()
