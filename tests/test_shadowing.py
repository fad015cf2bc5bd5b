"""A clone named ``arm3dof/`` in the current folder must not shadow the package (issue 16, rough edge 9).

Run from the folder that holds the clone, ``sys.path[0]`` is that folder, and the clone (no
``__init__.py`` at its root) is a namespace-package candidate. Python's path search returns
a regular package found anywhere on ``sys.path`` before it settles for a namespace package,
but setuptools' default editable install is a meta-path hook consulted only *after* that
search, so the empty namespace package won (``module 'arm3dof' has no attribute
'simulate'``). The README and ``.ci/run`` therefore install with
``--config-settings editable_mode=compat``, which puts the clone's root on ``sys.path``
instead (as ``PYTHONPATH`` does here, and as a non-editable install puts the package in
site-packages): the test runs that layout in a subprocess.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import arm3dof

ROOT = Path(arm3dof.__file__).resolve().parents[1]


def test_clone_in_the_current_folder_does_not_shadow_the_package(tmp_path):
    (tmp_path / "arm3dof").symlink_to(ROOT, target_is_directory=True)  # the folder holding a clone named arm3dof/
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "arm3dof")}  # the clone's root on sys.path (compat mode)
    code = "import arm3dof, sys; print(arm3dof.__file__); sys.exit(0 if callable(arm3dof.simulate) else 1)"
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert Path(run.stdout.strip()) == tmp_path / "arm3dof" / "arm3dof" / "__init__.py"


def test_documented_installs_put_the_root_on_sys_path():
    for path in (ROOT / "README.md", ROOT / ".ci" / "run"):
        lines = [line for line in path.read_text().splitlines() if "pip install" in line and " -e " in line]
        assert lines and all("--config-settings editable_mode=compat -e" in line for line in lines), path
