"""``report --check`` and the generic-CPU build (minutes each) are the first tests the two workers start.

pytest-xdist's file scheduling reorders files by their number of tests unless told
``--no-loadscope-reorder``, which put the one-test ``report --check`` file last, after every
other file, instead of beside them. This runs the project's own pytest options and
``conftest.py`` on a stand-in suite (one-test ``test_report_check.py`` and
``test_reproducibility.py``, and four files of five tests) on two workers and records the order
in which tests start.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_TEST = """import os, time
{params}def test_{name}({arg}):
    with open(os.environ["ORDER_LOG"], "a") as f:
        f.write(f"{{time.monotonic():.6f}} {name}\\n")
    time.sleep({sleep})
"""


def test_report_check_starts_first_under_xdist(tmp_path):
    options = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "--no-loadscope-reorder" in options["addopts"]
    suite = tmp_path / "tests"
    suite.mkdir()
    shutil.copy(ROOT / "tests" / "conftest.py", suite / "conftest.py")
    (tmp_path / "pytest.ini").write_text(f"[pytest]\naddopts = {options['addopts']}\ntestpaths = tests\n")
    (suite / "test_report_check.py").write_text(_TEST.format(params="", name="report_check", arg="", sleep=1.0))
    (suite / "test_reproducibility.py").write_text(_TEST.format(params="", name="reproducibility", arg="", sleep=1.0))
    for name in "abcd":
        params = 'import pytest\n@pytest.mark.parametrize("i", range(5))\n'
        (suite / f"test_{name}.py").write_text(_TEST.format(params=params, name=name, arg="i", sleep=0.05))
    log = tmp_path / "order.log"
    env = {**os.environ, "ORDER_LOG": str(log)}
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-n", "2"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    order = [line.split()[1] for line in sorted(log.read_text().splitlines(), key=lambda s: float(s.split()[0]))]
    assert len(order) == 22
    # the two workers start the two longest files at once (which of the two writes its start first is a
    # race); reordered by test count, they started last
    assert set(order[:2]) == {"report_check", "reproducibility"}, order
