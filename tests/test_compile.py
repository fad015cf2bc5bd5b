"""The compiled kernels: one signature per kernel, the compile notice, the cache of a read-only install."""

from __future__ import annotations

import importlib.util
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import arm3dof
from arm3dof import _jit
from arm3dof.control import PIDController

ROOT = Path(__file__).resolve().parents[1]


def test_batch_of_1_and_of_40_share_one_signature():
    arm3dof.simulate_batch([PIDController()], seconds=0.01)
    arm3dof.simulate_batch([PIDController()] * 40, seconds=0.01)
    arm3dof.simulate_batch([PIDController()] * 40, seconds=0.01, q0=np.zeros((40, 3)), record=True)
    arm3dof.simulate(PIDController(), seconds=0.01, q0=np.zeros(3)[::-1])  # a negative-stride view
    kernels = PIDController().kernel_law()[0]._kernels
    assert kernels and all(len(k.signatures) == 1 for k in kernels.values()), kernels


def test_env_step_has_one_signature_for_float32_float64_and_strided_actions():
    gym = pytest.importorskip("gymnasium")
    from arm3dof.envs import _kernels as E

    env = gym.make("Arm3DOF-v0", episode_seconds=0.1)
    env.reset(seed=0)
    env.step(np.zeros(3, dtype=np.float32))
    env.step(np.zeros(3))
    env.step(np.zeros(6)[::2])
    assert len(E.env_step.signatures) == 1, E.env_step.signatures


def _tiny_module(folder: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, folder / "tiny_kernel.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_notice_only_when_the_cache_is_cold(tmp_path, capsys, monkeypatch):
    (tmp_path / "tiny_kernel.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef f(x):\n    return x + 1.0\n"
    )
    monkeypatch.setattr(_jit, "_NOTIFIED", set())
    cold = _tiny_module(tmp_path, "tiny_cold")
    _jit.notify_if_compiling(cold.f, (1.0,), "tiny kernel")
    assert "compiling the tiny kernel" in capsys.readouterr().err
    assert cold.f(1.0) == 2.0  # compiles and writes the cache
    monkeypatch.setattr(_jit, "_NOTIFIED", set())
    _jit.notify_if_compiling(cold.f, (1.0,), "tiny kernel")  # compiled in this process
    warm = _tiny_module(tmp_path, "tiny_warm")  # a fresh dispatcher of the same source: a cache hit
    _jit.notify_if_compiling(warm.f, (1.0,), "tiny kernel")
    assert capsys.readouterr().err == ""


def test_configure_cache_only_for_a_read_only_package(tmp_path, monkeypatch):
    from numba.core import config

    with monkeypatch.context() as mp:
        # set, then deleted: monkeypatch puts back what was there (deleting an absent variable records nothing,
        # and configure_cache sets it below)
        mp.setenv("NUMBA_CACHE_DIR", "")
        mp.delenv("NUMBA_CACHE_DIR")
        mp.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
        assert _jit.configure_cache(tmp_path) is None  # writable: numba's __pycache__
        mp.setattr(_jit.os, "access", lambda path, mode: False)
        mp.setattr(sys, "modules", {k: v for k, v in sys.modules.items() if k != "numba"})
        assert _jit.configure_cache(tmp_path) == str(tmp_path / "xdg" / "arm3dof" / "numba")
        assert os.environ["NUMBA_CACHE_DIR"] == str(tmp_path / "xdg" / "arm3dof" / "numba")
        mp.setenv("NUMBA_CACHE_DIR", "/somewhere/else")
        assert _jit.configure_cache(tmp_path) is None  # the user's choice wins
    # numba may have read the variable meanwhile: the rest of this worker must cache where it did before
    config.reload_config()


def test_read_only_non_editable_install_caches_in_the_user_folder(tmp_path):
    """``pip install . --target``, made read-only: two runs, the second loads the user-folder cache."""
    site = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation", "--target", str(site)]
        + [str(ROOT)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    for path in [site, *site.rglob("*")]:
        path.chmod(path.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    try:
        env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
        env.update(PYTHONPATH=str(site), XDG_CACHE_HOME=str(tmp_path / "cache"))
        if os.geteuid() == 0:
            # root writes through permission bits: make os.access report the install read-only.
            shim = tmp_path / "shim"
            shim.mkdir()
            (shim / "sitecustomize.py").write_text(
                "import os\n_access = os.access\n"
                f"os.access = lambda p, m, **k: False if (m & os.W_OK and str(p).startswith({str(site)!r})) "
                "else _access(p, m, **k)\n"
            )
            env["PYTHONPATH"] = f"{site}{os.pathsep}{shim}"
        code = (
            "import arm3dof, os; assert arm3dof.__file__.startswith(os.environ['PYTHONPATH'].split(os.pathsep)[0]), arm3dof.__file__; "
            "arm3dof.simulate(arm3dof.PIDController(), seconds=0.01)"
        )
        runs = [
            subprocess.run([sys.executable, "-c", code], env=env, cwd=tmp_path, capture_output=True, text=True)
            for _ in range(2)
        ]
        for run in runs:
            assert run.returncode == 0, run.stderr[-2000:]
        assert "compiling the closed-loop simulation kernel" in runs[0].stderr
        assert "compiling" not in runs[1].stderr  # the second run loads the cache
        assert any((tmp_path / "cache" / "arm3dof" / "numba").rglob("*.nbi"))
        assert not any(site.rglob("*.nbi"))
    finally:
        for path in [site, *site.rglob("*")]:
            path.chmod(path.stat().st_mode | stat.S_IWUSR)


def _probe_kernels(module: str):
    from numba import njit

    ns = {"__name__": module}
    exec("def inner(x):\n    return x * 2.0\n\n\ndef outer(x):\n    return inner(x) + 1.0\n", ns)
    ns["inner"] = njit(ns["inner"])  # outer's global: typed (and compiled) while outer compiles
    return njit(ns["outer"]), ns["inner"]


def test_compile_notice_once_per_kernel_that_compiles(capsys):
    """Every arm3dof kernel's compile says so, once, by name and with no duration; others' stay silent."""
    import arm3dof.model  # noqa: F401  (installs the listener, as any kernel module's import does)

    assert _jit._LISTENER is not None
    outer, inner = _probe_kernels("arm3dof._notice_probe")
    capsys.readouterr()
    assert outer(1.0) == 3.0
    err = capsys.readouterr().err.splitlines()
    assert err == ["arm3dof: numba is compiling arm3dof._notice_probe.outer; it is cached on disk for later runs"]
    assert outer(2.0) == 5.0 and inner(1.0) == 2.0  # compiled already (inner as outer's callee)
    other, _ = _probe_kernels("someone_else")
    assert other(1.0) == 3.0
    assert capsys.readouterr().err == ""
    _jit.install_compile_notice()  # idempotent: still one listener, one line
    again, _ = _probe_kernels("arm3dof._notice_probe_2")
    again(1.0)
    assert len(capsys.readouterr().err.splitlines()) == 1
