"""The closed-loop kernel against an earlier version of itself, both compiled in this process.

    python benchmarks/bench_kernel_loop.py [--baseline ad6e85e] [--runs 38] [--repeats 8]

The baseline is ``arm3dof/model/_kernels.py`` as it was at the commit ``--baseline`` (read with
``git show``; default ad6e85e, the last commit before the RK4 loop held its parameters and
state in tuples and computed its own sines and cosines). Both kernels run the same batch,
one generation of tune-pid's GA (``--runs`` random gain sets, thesis model, 5 s step,
1 ms RK4) and the same batch on the rigid-body model, on one thread, alternately; the
best of ``--repeats`` is printed per simulation with the ratio, and how far their metrics
differ (the baseline used libm's sin and cos). Both compile afresh into a temporary
``NUMBA_CACHE_DIR`` (about a minute).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _load_baseline(commit: str, folder: Path):
    source = subprocess.run(
        ["git", "show", f"{commit}:arm3dof/model/_kernels.py"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout
    path = folder / f"kernels_{commit}.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location(f"kernels_{commit}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", default="ad6e85e", help="commit whose kernel is the baseline (default ad6e85e)")
    ap.add_argument("--runs", type=int, default=38, help="simulations per batch (default 38, one GA generation)")
    ap.add_argument("--repeats", type=int, default=8)
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="arm3dof-bench-"))
    os.environ["NUMBA_CACHE_DIR"] = str(tmp / "numba")  # before numba is imported: both compile here

    import numba
    import numpy as np

    from arm3dof.model import _kernels as current
    from arm3dof.model.disturbance import make_disturbance
    from arm3dof.model.dynamics import make_model
    from arm3dof.tuning.pid import PIDObjective, TunePIDConfig, candidate_controller

    baseline = _load_baseline(args.baseline, tmp)
    config = TunePIDConfig()
    objective = PIDObjective(config)
    N, n = args.runs, 5000
    genes = np.random.default_rng(config.seed).uniform(config.lower, config.upper, (N, 9))
    ctrl = np.stack([candidate_controller(config, g).kernel_vector() for g in genes])
    ref = objective.reference.table(1e-3, n)[None]
    dist = make_disturbance(config.disturbance).table(np.arange(n + 1) * 1e-3, None)[None]
    zeros = np.zeros(N, np.int64)

    def run(K, model):
        ids = np.full(N, model.kernel_id)
        PP = np.stack([model._P] * N)
        met = np.empty((N, K.MET_SIZE))
        K.closed_loop_batch(
            ids, PP, ids, PP, ctrl, ref, zeros, dist, zeros, np.zeros((N, 3)), np.zeros((N, 3)), 1e-3, n, False,
            np.empty((N, 7, 0, 3)), met,
        )  # fmt: skip
        return met

    t0 = time.perf_counter()
    for name in ("thesis", "rigid_body"):
        run(baseline, make_model(name))
        run(current, make_model(name))
    print(f"compiled both kernels for both models in {time.perf_counter() - t0:.1f} s")
    numba.set_num_threads(1)
    for name in ("thesis", "rigid_body"):
        model = make_model(name)
        old, new = run(baseline, model), run(current, model)
        t_old, t_new = [], []
        for _ in range(args.repeats):
            t = time.perf_counter()
            run(baseline, model)
            t_old.append(time.perf_counter() - t)
            t = time.perf_counter()
            run(current, model)
            t_new.append(time.perf_counter() - t)
        rel = np.abs(new - old) / np.maximum(np.abs(old), 1e-300)
        iae = rel[:, current.MET_IAE].max()
        print(
            f"{name}: baseline {1e3 * min(t_old) / N:.3f} ms per simulation, now {1e3 * min(t_new) / N:.3f} ms "
            f"(one thread); ratio {min(t_old) / min(t_new):.2f}x; IAE differs by at most {iae:.1e} (relative)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
