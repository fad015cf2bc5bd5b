"""The console entry points freeze the collector's heap (``gc.freeze``); a ``main([...])`` called from Python does not."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
from pathlib import Path

import pytest

from arm3dof import cli
from arm3dof.commands import tune_pid

ROOT = Path(__file__).resolve().parents[1]

PROBE = """
import gc, sys
from {module} import main
sys.argv = [{argv}]
rc = main()
print(rc, gc.get_freeze_count() > 0)
"""


@pytest.mark.parametrize(
    ("module", "argv", "rc"),
    [
        ("arm3dof.cli", "'arm3dof', 'tune-pid', '--population', '1'", 2),
        ("arm3dof.commands.tune_pid", "'tune-pid', '--population', '1'", 2),
    ],
)
def test_program_entry_points_freeze_the_heap(module, argv, rc):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run(
        [sys.executable, "-c", PROBE.format(module=module, argv=argv)], capture_output=True, text=True, env=env,
        check=True, cwd=ROOT,
    ).stdout.split()  # fmt: skip
    assert out == [str(rc), "True"]


def test_main_called_from_python_leaves_the_collector_alone(capsys):
    before = gc.get_freeze_count()
    assert cli.main(["--version"]) == 0
    assert tune_pid.main(["--population", "1"]) == 2
    assert gc.get_freeze_count() == before
