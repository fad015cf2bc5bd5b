"""The committed tournament section comes out again: ``arm3dof report --check --only tournament``.

Split from ``test_report_check.py`` (every other section) so that the two run on different
workers; ``conftest.py`` schedules both first. The section's check costs about 15 minutes of
CPU (every design on 1000 + 6 x 200 held-out plants, both injection points, spec v2 from
recorded runs), more than the suite's CI budget holds beside the rest, so it runs only with
``ARM3DOF_FULL_CHECK=1`` (or as ``arm3dof report --check --only tournament``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_report_check import check_sections


@pytest.mark.slow
@pytest.mark.skipif(
    os.environ.get("ARM3DOF_FULL_CHECK") != "1",
    reason="the tournament's check takes about 15 CPU minutes: ARM3DOF_FULL_CHECK=1 runs it "
    "(or `arm3dof report --check --only tournament`)",
)
def test_committed_tournament_is_reproduced():
    run = check_sections(["tournament"])
    assert run.returncode == 0, (run.stdout + run.stderr)[-6000:]
    assert "0 difference(s) in tournament" in run.stdout
