"""Monte Carlo of a trained policy: torch in a Python lockstep loop (before) vs the compiled kernel (after).

    python benchmarks/bench_policy.py [--plants 1000] [--policy reports/rl/ppo_torque]

Both run the robustness report's Monte Carlo (the thesis step, 10 s, pulse and noise on,
``--plants`` sampled plants) for one shipped policy, in the same process:

* **before**: what the report did until this round, all plants advanced in lockstep in
  Python, SB3's ``predict`` (torch, float32) on the whole batch every 10 ms, a compiled
  plant step in between;
* **after**: :func:`arm3dof.reports.robustness.monte_carlo_sampled`, the policy network
  in compiled float64 code inside the simulation loop (:func:`arm3dof.agents._kernels.policy_batch`).

Prints both wall times (best of ``--repeats``, after a warm-up that compiles), their ratio,
and how far the two disagree (torch's float32 against float64: IAE and pass/fail verdicts).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from numba import njit

from arm3dof.agents import load_policy
from arm3dof.agents.policy import _load_sb3
from arm3dof.model._kernels import DIVERGENCE_RATE, step_held
from arm3dof.model.reference import THESIS_TARGET
from arm3dof.reports.robustness import draw_plants, monte_carlo_sampled

REPO = Path(__file__).resolve().parents[1]


@njit(cache=True)
def _advance(ids, PP, X, TAU, tables, k0, n_sub, dt, target, q0, acc):
    # The pre-compiled-policy report's per-period plant step (accumulators as policy_batch's).
    for i in range(X.shape[0]):
        if acc[i, 3] != 0.0:
            continue
        lim = PP[i, 10]
        for j in range(3):
            if abs(TAU[i, j]) > lim:
                acc[i, 2] = 1.0
            acc[i, 10 + j] = max(acc[i, 10 + j], min(abs(TAU[i, j]), lim))
        for s in range(n_sub):
            k = k0 + s
            step_held(ids[i], PP[i], X[i], TAU[i], tables[i, k : k + 1], dt, 1)
            ae = 0.0
            for j in range(3):
                e = target[j] - X[i, j]
                ae += abs(e)
                st = target[j] - q0[j]
                sd = 1.0 if st > 0 else -1.0
                acc[i, 4 + j] = max(acc[i, 4 + j], (X[i, j] - q0[j]) * sd)
                if abs(e) > 0.02 * abs(st):
                    acc[i, 7 + j] = (k + 1) * dt
            acc[i, 0] += 0.5 * dt * (acc[i, 1] + ae)
            acc[i, 1] = ae
            bad = False
            for j in range(6):
                if not np.isfinite(X[i, j]):
                    bad = True
            for j in range(3, 6):
                if abs(X[i, j]) > DIVERGENCE_RATE:
                    bad = True
            if bad:
                acc[i, 3] = 1.0
                break


def before(policy, model, normalizer, plants, tables, seconds=10.0, dt=1e-3) -> np.ndarray:
    """The torch lockstep Monte Carlo (raw-torque or FL policy); returns the IAE per plant."""
    import torch

    torch.set_num_threads(1)
    n_sub = round(policy.control_period / dt)
    n_ctrl = round(seconds / policy.control_period)
    N = len(plants)
    ids = np.array([p.kernel_id for p in plants], dtype=np.int64)
    PP = np.stack([p._P for p in plants])
    X = np.zeros((N, 6))
    target = np.asarray(THESIS_TARGET, dtype=np.float64)
    acc = np.zeros((N, 13))
    acc[:, 1] = np.abs(target).sum()
    r = np.broadcast_to(target, (N, 3))
    rd = np.zeros((N, 3))
    nominal = policy.nominal_model
    for c in range(n_ctrl):
        q, qd = X[:, :3], X[:, 3:]
        raw = policy.observe(q, qd, r, rd)  # float64 normalised; SB3 rounds to float32 itself
        obs = raw if normalizer is None else raw.astype(np.float32)
        actions, _ = model.predict(obs, deterministic=True)
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(N, 3), -1.0, 1.0)
        if policy.action == "torque":
            tau = a * policy.torque_limit
        else:
            tau = np.einsum("nij,nj->ni", nominal.inertia(q), a * policy.chi_limit) + nominal.bias(q, qd)
        _advance(ids, PP, X, np.ascontiguousarray(tau), tables, c * n_sub, n_sub, dt, target, np.zeros(3), acc)
    return acc[:, 0].copy()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plants", type=int, default=1000)
    ap.add_argument("--policy", default=str(REPO / "reports" / "rl" / "ppo_torque"))
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)
    policy = load_policy(args.policy)
    import json

    config = json.loads((Path(args.policy) / "config.json").read_text())
    model, normalizer = _load_sb3(config["algo"], Path(args.policy), bool(config["normalize"]))
    plants, tables, _ = draw_plants(args.plants, seed=2022)
    tables = np.ascontiguousarray(tables)
    # Warm-up (compiles or loads both kernels).
    monte_carlo_sampled(policy, plants[:2], tables[:2])
    before(policy, model, normalizer, plants[:2], tables[:2])

    def best(fn) -> tuple[float, object]:
        t_best, out = np.inf, None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            out = fn()
            t_best = min(t_best, time.perf_counter() - t0)
        return t_best, out

    t_before, iae_before = best(lambda: before(policy, model, normalizer, plants, tables))
    t_after, res = best(lambda: monte_carlo_sampled(policy, plants, tables))
    iae_after = res["iae"]
    print(f"Monte Carlo of {Path(args.policy).name} over {args.plants} plants x 10 s (best of {args.repeats})")
    print(f"  before (torch predict, Python lockstep): {t_before:8.2f} s")
    print(f"  after  (compiled policy in the kernel):  {t_after:8.2f} s")
    print(f"  speed-up: {t_before / t_after:.1f}x")
    diff = np.abs(iae_after - iae_before)
    print(f"  |IAE after - before|: median {np.median(diff):.2e}, max {diff.max():.2e} rad s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
