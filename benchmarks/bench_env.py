"""Environment throughput against Gymnasium's own environments, measured in the same process.

    python benchmarks/bench_env.py [--steps 200000] [--num-envs 64] [--repeats 3] [--parallel]

Prints env steps per second of

* ``gym.make("Pendulum-v1")`` and ``gym.make("Arm3DOF-v0")`` (10 ms control, 1 ms physics,
  so 10 RK4 steps per env step), both with ``gym.make``'s default wrappers (TimeLimit for
  Pendulum-v1, which Arm3DOF-v0 does not need as it truncates itself; OrderEnforcing,
  PassiveEnvChecker), and their ratio (target: >= 1, i.e. at most
  Pendulum-v1's cost per step);
* ``gym.make("Reacher-v5")``, Gymnasium's MuJoCo two-link arm (the closest arm in
  Gymnasium; 2 MuJoCo steps of 10 ms per env step), and the ratio Arm3DOF-v0 / Reacher-v5
  beside the one against Pendulum-v1 (skipped, with a message, without ``mujoco``);
* ``gym.make_vec("Arm3DOF-v0", num_envs, vectorization_mode="sync")`` (Gymnasium's
  ``SyncVectorEnv``) and the native vector environment
  (``vectorization_mode="vector_entry_point"``, one batched kernel), and their ratio.

Actions are drawn once, before timing, from the action space with a fixed seed; episodes
are reset as they end. The best of ``--repeats`` runs is reported (the machine is shared).
"""

from __future__ import annotations

import argparse
import sys
import time

import gymnasium as gym
import numpy as np

import arm3dof  # noqa: F401  (registers Arm3DOF-v0)


def _single_rate(env: gym.Env, actions: np.ndarray, repeats: int) -> float:
    env.reset(seed=0)
    env.step(actions[0])  # compile or load the kernels outside the timing
    best = np.inf
    for _ in range(repeats):
        env.reset(seed=0)
        step = env.step
        t0 = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = step(a)
            if terminated or truncated:
                env.reset()
        best = min(best, time.perf_counter() - t0)
    env.close()
    return len(actions) / best


def _vector_rate(env: gym.vector.VectorEnv, actions: np.ndarray, repeats: int) -> float:
    env.reset(seed=0)
    env.step(actions[0])
    best = np.inf
    for _ in range(repeats):
        env.reset(seed=0)
        step = env.step
        t0 = time.perf_counter()
        for a in actions:
            step(a)  # both vector envs reset finished sub-environments themselves
        best = min(best, time.perf_counter() - t0)
    env.close()
    return actions.shape[0] * actions.shape[1] / best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=200_000, help="env steps per single-env run")
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--vector-steps", type=int, default=2_000, help="vector steps per vector-env run")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--parallel", action="store_true", help="also time the native vector env with parallel=True")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)

    pendulum = gym.make("Pendulum-v1")
    pend_rate = _single_rate(pendulum, rng.uniform(-2, 2, (args.steps, 1)).astype(np.float32), args.repeats)
    arm = gym.make("Arm3DOF-v0")
    arm_rate = _single_rate(arm, rng.uniform(-1, 1, (args.steps, 3)).astype(np.float32), args.repeats)
    print(f"Pendulum-v1 via gym.make:        {pend_rate / 1e3:8.1f} k steps/s")
    print(f"Arm3DOF-v0 via gym.make:         {arm_rate / 1e3:8.1f} k steps/s (10 x 1 ms RK4 per step)")
    try:
        reacher = gym.make("Reacher-v5")
    except (ImportError, gym.error.DependencyNotInstalled) as exc:
        reacher = None
        print(f"Reacher-v5: skipped ({exc}); pip install mujoco to time it")
    if reacher is not None:
        reacher_actions = np.random.default_rng(1).uniform(-1, 1, (args.steps, 2)).astype(np.float32)
        reacher_rate = _single_rate(reacher, reacher_actions, args.repeats)
        print(f"Reacher-v5 (MuJoCo) via gym.make:{reacher_rate / 1e3:8.1f} k steps/s")
    print(f"ratio Arm3DOF-v0 / Pendulum-v1:  {arm_rate / pend_rate:8.2f}")
    if reacher is not None:
        print(f"ratio Arm3DOF-v0 / Reacher-v5:   {arm_rate / reacher_rate:8.2f}")

    n = args.num_envs
    vec_actions = rng.uniform(-1, 1, (args.vector_steps, n, 3)).astype(np.float32)
    sync = gym.make_vec("Arm3DOF-v0", num_envs=n, vectorization_mode="sync")
    sync_rate = _vector_rate(sync, vec_actions[: max(1, args.vector_steps // 4)], args.repeats)
    native = gym.make_vec("Arm3DOF-v0", num_envs=n, vectorization_mode="vector_entry_point")
    native_rate = _vector_rate(native, vec_actions, args.repeats)
    print(f"SyncVectorEnv, {n} envs:           {sync_rate / 1e3:8.1f} k env steps/s")
    print(f"native vector env, {n} envs:       {native_rate / 1e3:8.1f} k env steps/s")
    print(f"ratio native / SyncVectorEnv:    {native_rate / sync_rate:8.2f}")
    if args.parallel:
        par = gym.make_vec("Arm3DOF-v0", num_envs=n, vectorization_mode="vector_entry_point", parallel=True)
        par_rate = _vector_rate(par, vec_actions, args.repeats)
        print(f"native vector env, parallel=True: {par_rate / 1e3:8.1f} k env steps/s (numba threads)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
