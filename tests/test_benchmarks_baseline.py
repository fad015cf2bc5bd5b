"""The benchmarks' plain-Python baseline simulates the same system as the kernel."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import _pure_python

from arm3dof import PIDController, simulate_batch


def test_pure_python_baseline_matches_kernel():
    kp, ki, kd = (50.0, 40.0, 55.0), (1.0, 0.5, 0.2), (9.0, 8.0, 10.0)
    ref = _pure_python.iae_pid(kp, ki, kd, seconds=1.0)
    ours = simulate_batch([PIDController(kp=kp, ki=ki, kd=kd)], seconds=1.0).iae[0]
    assert ours == pytest.approx(ref, rel=1e-9)
