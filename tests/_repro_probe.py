"""Trajectories and metrics of every compiled path, for the cross-CPU reproducibility test.

``python tests/_repro_probe.py OUT.npz`` writes them; ``tests/test_reproducibility.py`` runs
that in a subprocess with ``NUMBA_CPU_NAME=generic`` and a fresh ``NUMBA_CACHE_DIR`` and
compares the bits with :func:`probe` run in its own process on the host-compiled kernels.
Only our own float64 code is exercised (and OSQP's, plain C): no torch, no BLAS.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "reports" / "rl"


def probe() -> dict[str, np.ndarray]:
    import gymnasium as gym

    import arm3dof
    from arm3dof.agents import load_policy
    from arm3dof.control import MPCController, PIDController
    from arm3dof.experiments import run_experiment
    from arm3dof.model import ArmParams, RigidBodyModel, ThesisModel
    from arm3dof.reports.robustness import draw_plants, monte_carlo_sampled
    from arm3dof.robust.spec_v2 import evaluate_spec_v2

    out: dict[str, np.ndarray] = {}
    # Batch runner: both laws, both plant models, a mismatched plant, disturbance and noise.
    mismatched = ThesisModel(ArmParams().replace(m2=3.9, viscous=0.02))
    batch = arm3dof.simulate_batch(
        [MPCController(7.5, 0.74), PIDController(), MPCController(10.0, 0.8, model=ThesisModel()), PIDController()],
        plant=["thesis", "rigid_body", mismatched, RigidBodyModel()],
        disturbance="both",
        seconds=6.0,
        seeds=[1, 2, 3, 4],
        record=True,
    )
    for i, rec in enumerate(batch.recordings):
        out[f"batch{i}_q"] = rec.q
        out[f"batch{i}_tau"] = rec.tau
    out["batch_metrics"] = np.array([[batch.iae[i], *batch.tau_peak_abs[i]] for i in range(4)])
    # The disturbance entering at chi (the kernel forms M_nom(q) d itself).
    chi = run_experiment(
        MPCController(7.5, 0.74), "step", plant=mismatched, disturbance="both", seed=2, disturbance_at="chi"
    )
    out["chi_q"] = chi.q
    # Environment: seeded reset, random targets and disturbance, a fixed action sequence.
    env = gym.make("Arm3DOF-v0", reference="random", disturbance="both", episode_seconds=10.0, max_episode_steps=1000)
    obs, _ = env.reset(seed=7)
    actions = np.random.default_rng(11).uniform(-1, 1, (600, 3)).astype(np.float32)
    traj, rewards = [obs], []
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        traj.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            break
    out["env_obs"] = np.array(traj)
    out["env_reward"] = np.array(rewards)
    # Policies: the thesis step with disturbance, and a small Monte Carlo (policy inside the kernel).
    plants, tables, _ = draw_plants(16, seed=5)
    for d in sorted(p.parent for p in SHIPPED.glob("*/policy.npz")):
        policy = load_policy(d)
        res = run_experiment(policy, "step", disturbance="both", seed=3)
        out[f"{d.name}_q"] = res.q
        out[f"{d.name}_tau"] = res.tau
        mc = monte_carlo_sampled(policy, plants, tables)
        for key in ("iae", "overshoot", "settling_time", "peak_torque"):
            out[f"{d.name}_mc_{key}"] = np.asarray(mc[key], dtype=np.float64)
        # spec v2 (recorded policy runs, step_info metrics), the pulse at chi
        v2 = evaluate_spec_v2(policy, sample=draw_plants(4, seed=6), disturbance_at="chi")
        for key in ("overshoot", "settling_time", "peak_deflection", "recovery_time", "final_error"):
            out[f"{d.name}_v2_{key}"] = np.asarray(getattr(v2, key), dtype=np.float64)
    # The GA (its operators' powers), the OSQP MPC (its prediction products) and a sine reference
    # (its table): the paths that went through numpy's vectorised maths or BLAS before.
    from arm3dof.control import ConstrainedMPC
    from arm3dof.tuning.pid import TunePIDConfig, tune

    ga = tune(TunePIDConfig(population=8, generations=3, seed=4))
    out["ga_gains"] = np.array([ga.gains["kp"], ga.gains["ki"], ga.gains["kd"]])
    out["ga_history"] = np.array(ga.history_best + ga.history_mean)
    for solver in ("compiled", "osqp"):  # the compiled box-QP solver and OSQP (the reference)
        cmpc = run_experiment(
            ConstrainedMPC(horizon=10, qp_solver=solver),
            "step",
            plant=mismatched,
            disturbance="both",
            seconds=0.6,
            seed=1,
        )
        out[f"cmpc_{solver}_q"] = cmpc.q
        out[f"cmpc_{solver}_tau"] = cmpc.tau
    sine = arm3dof.simulate_batch([MPCController(7.5, 0.74)], reference="sine", seconds=2.0, record=True)
    out["sine_q"] = sine.recordings[0].q
    return out


if __name__ == "__main__":
    np.savez(sys.argv[1], **probe())
