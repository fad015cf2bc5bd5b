"""The closed loop in this tree against a baseline revision: the workloads users wait for, same machine, same run.

Each tree runs in its own subprocess (``git archive`` of ``--baseline`` for the other side), with its
kernels compiled first (a warm-up call), then every workload ``--repeats`` times, best kept:

* ``ga generation``: 38 PID candidates, thesis step, 5 s (one generation of tune-pid), ms per simulation;
* ``rigid-body plant``: the same 38 on the rigid-body model (its own nominal model);
* ``default GA``: ``tune-pid --quiet`` on its defaults, the GA's own time (``result.json`` timing);
* ``mpc / pid@10ms / rl policy over N plants``: ``evaluate_over_plants`` (spec v1, 10 s, disturbed), s;
* ``vector env``: the native vector env (64 environments), env steps per second.

Only the public API is used, so any revision with it runs. Ratios are this tree / baseline (time), or
baseline / this tree for the steps per second: above 1 means this tree is slower.

    python benchmarks/bench_loop.py [--baseline REV] [--repeats 3] [--plants 200]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "d46d846"  # the two-law kernels (_run_one, the lane kernels, policy_batch, sampled_law_batch)

PROBE = r"""
import json, sys, time, subprocess, tempfile, os
import numpy as np
import arm3dof
from arm3dof import PIDController, MPCController, simulate_batch
from arm3dof.control import SampledLaw
from arm3dof.robust import evaluate_over_plants
from arm3dof.agents.policy import load_policy

repeats, plants, policy_dir = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
rng = np.random.default_rng(0)
ga = [PIDController(kp=tuple(rng.uniform(0, 60, 3)), ki=tuple(rng.uniform(0, 3, 3)), kd=tuple(rng.uniform(0, 15, 3)))
      for _ in range(38)]
policy = load_policy(policy_dir)
import gymnasium as gym
vec = gym.make_vec("Arm3DOF-v0", num_envs=64, vectorization_mode="vector_entry_point")
actions = rng.uniform(-1, 1, (500, 64, 3)).astype(np.float32)

def best(fn):
    fn()  # warm-up: compile or load the kernels
    out = []
    for _ in range(repeats):
        t = time.perf_counter(); fn(); out.append(time.perf_counter() - t)
    return min(out)

def env_steps():
    vec.reset(seed=0)
    for a in actions:
        vec.step(a)

res = {
    "ga generation [ms/sim]": 1e3 * best(lambda: simulate_batch(ga, seconds=5.0)) / len(ga),
    "rigid-body plant [ms/sim]": 1e3 * best(lambda: simulate_batch(ga, plant="rigid_body", seconds=5.0)) / len(ga),
    f"mpc over {plants} plants [s]": best(lambda: evaluate_over_plants(MPCController(), plants, 1)),
    f"pid@10ms over {plants} plants [s]": best(lambda: evaluate_over_plants(SampledLaw(PIDController(), 0.01), plants, 1)),
    f"rl policy over {plants} plants [s]": best(lambda: evaluate_over_plants(policy, plants, 1)),
    "vector env [steps/s]": 64 * len(actions) / best(env_steps),
}
with tempfile.TemporaryDirectory() as out:
    ga_s = []
    for _ in range(repeats):
        subprocess.run([sys.executable, "-m", "arm3dof.cli", "tune-pid", "--quiet", "--out", out + "/ga"], check=True,
                       capture_output=True)
        ga_s.append(json.load(open(out + "/ga/result.json"))["timing"]["ga_seconds"])
    res["default GA [s]"] = min(ga_s)
print(json.dumps(res))
"""


def _run(tree: Path, args) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    policy = ROOT / "reports" / "rl" / "ppo_fl"
    out = subprocess.run(
        [sys.executable, "-c", PROBE, str(args.repeats), str(args.plants), str(policy)],
        env=env,
        cwd=tree,
        capture_output=True,
        text=True,
    )
    if out.returncode != 0:
        sys.exit(f"bench_loop: the probe failed in {tree}:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE, help=f"git revision of the baseline (default {BASELINE})")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--plants", type=int, default=200)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base_tree = Path(tmp)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline, "arm3dof"], capture_output=True)
        if archive.returncode != 0:
            sys.exit(f"bench_loop: cannot export {args.baseline!r}: {archive.stderr.decode().strip()}")
        subprocess.run(["tar", "-x", "-C", str(base_tree)], input=archive.stdout, check=True)
        new = _run(ROOT, args)
        old = _run(base_tree, args)
    print(f"{'workload':36s} {'this tree':>12s} {'baseline ' + args.baseline:>18s} {'ratio':>8s}")
    for key, value in new.items():
        ratio = old[key] / value if "steps/s" in key else value / old[key]
        print(f"{key:36s} {value:12.4g} {old[key]:18.4g} {ratio:8.3f}")


if __name__ == "__main__":
    main()
