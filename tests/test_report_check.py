"""The committed reports come out again: ``arm3dof report --check`` on the whole of ``reports/``.

It regenerates every section into a temporary folder and compares every number with the committed one
(:func:`arm3dof.reports.build.check_reports`); nothing is written to ``reports/``. The two longest
tests of the suite (minutes each) are this one, every section but the tournament, and
``test_report_check_tournament.py``, the tournament section; ``conftest.py`` schedules both first, so
that under ``pytest -n auto`` (file by file) the two workers start one each and run the rest of the
suite beside them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from arm3dof.reports.build import SECTIONS

REPO = Path(__file__).resolve().parents[1]

#: checked by tests/test_report_check_tournament.py, on the other worker
SEPARATE = ("tournament",)


def check_sections(sections, *extra: str) -> subprocess.CompletedProcess:
    """Run ``arm3dof report --check --quiet --only S ... EXTRA`` for ``sections`` from the repository root."""
    only = [arg for name in sections for arg in ("--only", name)]
    return subprocess.run(
        [sys.executable, "-m", "arm3dof.cli", "report", "--check", "--quiet", *only, *extra],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
        timeout=1800,
    )


@pytest.mark.slow
def test_committed_reports_are_reproduced():
    assert set(SEPARATE) <= set(SECTIONS)
    run = check_sections([name for name in SECTIONS if name not in SEPARATE])
    assert run.returncode == 0, (run.stdout + run.stderr)[-6000:]
    assert "0 difference(s)" in run.stdout
