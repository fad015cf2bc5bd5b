"""The committed reports come out again: ``arm3dof report --check`` on the whole of ``reports/``.

It regenerates every section into a temporary folder and compares every number with the committed one
(:func:`arm3dof.reports.build.check_reports`); nothing is written to ``reports/``. The tournament
section is spot-checked (``--spot``): its full re-run (every design on 1000 + 6 x 200 held-out
plants, both injection points, spec v2 from recorded runs) costs about 15 CPU minutes, more than
the suite's CI budget holds beside the rest; a seeded few plants of every reference are re-run
for every design at both injection points and must equal the committed per-plant outcomes
(``outcomes.npz``) bit for bit, and the whole section (tables, intervals, curves, the computed
answer) rebuilt from those outcomes must equal the committed one. ``ARM3DOF_FULL_CHECK=1``
runs the full check of the tournament too. One process checks every section, so that each
kernel compiles once; ``conftest.py`` schedules this, the longest test of the suite, first, so
that under ``pytest -n auto`` (file by file) one worker runs it while the other runs the rest.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from arm3dof.reports.build import SECTIONS

REPO = Path(__file__).resolve().parents[1]
#: plants per reference the tournament's spot check re-runs (of the 200 that run every reference)
SPOT = 6


def check_sections(sections, *extra: str) -> subprocess.CompletedProcess:
    """Run ``arm3dof report --check --quiet --only S ... EXTRA`` for ``sections`` from the repository root."""
    only = [arg for name in sections for arg in ("--only", name)]
    return subprocess.run(
        [sys.executable, "-m", "arm3dof.cli", "report", "--check", "--quiet", *only, *extra],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=False,
        timeout=3600,
    )


@pytest.mark.slow
def test_committed_reports_are_reproduced():
    assert "tournament" in SECTIONS
    full = os.environ.get("ARM3DOF_FULL_CHECK") == "1"
    run = check_sections(SECTIONS, *([] if full else ["--spot", str(SPOT)]))
    assert run.returncode == 0, (run.stdout + run.stderr)[-6000:]
    assert "0 difference(s)" in run.stdout
