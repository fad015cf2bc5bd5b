"""The committed reports come out again: ``arm3dof report --check`` on the whole of ``reports/``.

It regenerates every section into a temporary folder and compares every number with the committed one
(:func:`arm3dof.reports.build.check_reports`); nothing is written to ``reports/``. It is the longest test
(minutes), so ``conftest.py`` schedules it first: under ``pytest -n auto`` one worker runs it while the
others run the rest of the suite.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_committed_reports_are_reproduced():
    run = subprocess.run(
        [sys.executable, "-m", "arm3dof.cli", "report", "--check", "--quiet"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
        timeout=1800,
    )
    assert run.returncode == 0, (run.stdout + run.stderr)[-6000:]
    assert "0 difference(s)" in run.stdout
