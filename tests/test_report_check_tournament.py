"""The committed tournament section comes out again: ``arm3dof report --check --only tournament``.

Split from ``test_report_check.py`` (every other section) so that the two run on different
workers; ``conftest.py`` schedules both first.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_report_check import check_sections


@pytest.mark.slow
def test_committed_tournament_is_reproduced():
    run = check_sections(["tournament"])
    assert run.returncode == 0, (run.stdout + run.stderr)[-6000:]
    assert "0 difference(s) in tournament" in run.stdout
