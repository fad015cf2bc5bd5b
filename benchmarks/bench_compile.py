"""Compile time of the closed-loop kernel: this tree against a baseline revision, cold caches.

Each tree runs in a fresh subprocess with an empty ``NUMBA_CACHE_DIR``: import arm3dof,
then what tune-pid runs first (a batch of 1, its warm-up, then a batch of 40, a
generation), thesis plant and thesis nominal model. The time of those two calls is the
compilation (the simulations themselves take milliseconds). The baseline is the package
as it was at ``--baseline`` (``git archive``; default: the commit before the per-pair
kernels), so both numbers come from the same machine in the same run.

    python benchmarks/bench_compile.py [--baseline REV]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BASELINE = "f080287"  # generic kernel: both models inlined at every RK4 stage

PROBE = """
import time
t0 = time.perf_counter()
import numpy as np
import arm3dof
from arm3dof.control import PIDController
t1 = time.perf_counter()
arm3dof.simulate_batch([PIDController()], seconds=0.01)
t2 = time.perf_counter()
arm3dof.simulate_batch([PIDController()] * 40, seconds=0.01)
t3 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f} {t3 - t2:.3f}")
"""


def _run(tree: Path, cache: Path) -> tuple[float, float, float]:
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, cwd=cache, capture_output=True, text=True, check=True)
    imp, first, second = (float(v) for v in out.stdout.split())
    return imp, first, second


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default=BASELINE, help=f"git revision of the baseline (default {BASELINE})")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base_tree = tmp / "baseline"
        base_tree.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.baseline, "arm3dof"], capture_output=True)
        if archive.returncode != 0:
            sys.exit(f"bench_compile: cannot export {args.baseline!r}: {archive.stderr.decode().strip()}")
        subprocess.run(["tar", "-x", "-C", str(base_tree)], input=archive.stdout, check=True)
        results = {}
        for name, tree in (("this tree", ROOT), (f"baseline {args.baseline}", base_tree)):
            cache = tmp / f"cache-{len(results)}"
            cache.mkdir()
            results[name] = _run(tree, cache)
            imp, first, second = results[name]
            print(
                f"{name:>18}: import {imp:5.2f} s, batch of 1 {first:6.2f} s, then batch of 40 {second:6.2f} s "
                f"-> compile {first + second:6.2f} s",
                flush=True,
            )
    (_, a1, a2), (_, b1, b2) = results.values()
    print(f"compile ratio baseline / this tree: {(b1 + b2) / (a1 + a2):.1f}x  (cpus: {os.cpu_count()})")


if __name__ == "__main__":
    main()
