"""Every script of examples/ runs with ``--quick`` (tiny budgets) and prints what it promises.

Each runs in a fresh interpreter in an empty folder, as a user would run it from a clone;
their default output folder (``arm3dof-out/examples/``) lands there.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))

#: script -> (a line its output must match, modules it needs beyond the base install)
EXPECT = {
    "export_and_load.py": (r"^Pinocchio: max \|M - M_arm3dof\| = ", ()),
    "python_control_analysis.py": (r"^PID \(thesis PIDGA\) joint 1: rise 0\.249 s, settling 0\.774 s", ()),
    "robust_tuning.py": (r"^thesis PIDGA on 10 fresh plants: spec v1 pass rate \d+%$", ()),
    "train_sb3.py": (
        r"^PPO after 256 steps: return -?\d+\.\d on the thesis step; solved at -62$",
        ("stable_baselines3",),
    ),
    "tune_and_simulate.py": (r"^after 5 s: \|e\| = ", ()),
}


def test_every_example_has_an_expectation():
    assert {p.name for p in EXAMPLES} == set(EXPECT)


@pytest.mark.parametrize("script", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs_quick(tmp_path, script):
    pattern, needs = EXPECT[script.name]
    for module in needs:
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"{script.name} needs {module}")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(
        [sys.executable, str(script), "--quick"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert re.search(pattern, proc.stdout, re.MULTILINE), proc.stdout
    if script.name == "export_and_load.py":
        for value in re.findall(r"max \|M - M_arm3dof\| = (\S+)", proc.stdout):
            assert float(value) <= 1e-9, proc.stdout  # MuJoCo's includes the 1e-12 axial floor
        assert (tmp_path / "arm3dof-out/examples/arm3dof.xml").is_file()
    if script.name == "python_control_analysis.py":
        assert (tmp_path / "arm3dof-out/examples/bode.png").stat().st_size > 10_000
