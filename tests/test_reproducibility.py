"""Same bits on every CPU: our compiled float64 code built for a generic x86-64 equals the host build.

The committed reports are compared exactly (``arm3dof report --check``) because everything
they hold comes from our own compiled float64 kernels: the batch runner, the environment,
and the policy network (no torch, no BLAS). This test makes that claim fail on one machine
if it does not hold: a subprocess compiles every kernel afresh (an empty ``NUMBA_CACHE_DIR``)
for ``NUMBA_CPU_NAME=generic`` (no AVX, no FMA), with numpy's CPU-dispatched loops and
OpenBLAS's CPU-specific kernels switched off too, runs :func:`_repro_probe.probe`, and its
trajectories and metrics must equal, bit for bit, those of the host-compiled kernels here.
(numpy's AVX-512 float64 power, sin and cos, and BLAS products, had made the GA's gains and
the OSQP MPC's torques differ between an AVX-512 and an AVX2 machine.)
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _repro_probe

pytest.importorskip("numba")


def test_generic_cpu_build_gives_the_same_bits(tmp_path):
    out = tmp_path / "generic.npz"
    env = {
        **os.environ,
        "NUMBA_CPU_NAME": "generic",
        "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache"),
        # numpy's baseline loops only and OpenBLAS's oldest x86-64 kernels: anything that still
        # went through numpy's CPU-dispatched maths or through BLAS would change its bits here
        "NPY_DISABLE_CPU_FEATURES": "X86_V4 X86_V3 AVX512F AVX2 FMA3",
        "OPENBLAS_CORETYPE": "Prescott",
    }
    env.pop("NUMBA_CPU_FEATURES", None)
    run = subprocess.run(
        [sys.executable, str(Path(_repro_probe.__file__)), str(out)],
        env=env,
        capture_output=True,
        text=True,
        check=False,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    # The subprocess really compiled (its own cache directory is filled).
    assert any((tmp_path / "numba-cache").rglob("*.nbi"))
    host = _repro_probe.probe()
    with np.load(out, allow_pickle=False) as f:
        generic = {k: f[k] for k in f.files}
    assert sorted(generic) == sorted(host)
    assert any(k.endswith("_mc_iae") for k in host), "no shipped policy was probed"
    for key, value in host.items():
        g = generic[key]
        assert g.shape == value.shape, key
        # Bit patterns, so that NaN == NaN and -0.0 != 0.0 count as they should.
        np.testing.assert_array_equal(_bits(g), _bits(value), err_msg=key)


def _bits(a: np.ndarray) -> np.ndarray:
    return a.view({8: np.uint64, 4: np.uint32}[a.dtype.itemsize]) if a.dtype.kind == "f" else a
