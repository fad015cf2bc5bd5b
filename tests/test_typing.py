"""The package type-checks: ``mypy`` with the ``[tool.mypy]`` settings of pyproject.toml reports no error."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_reports_no_error_on_the_package():
    proc = subprocess.run([sys.executable, "-m", "mypy"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    # every module of the package was checked, not a subset
    modules = len(list((ROOT / "arm3dof").rglob("*.py")))
    assert proc.stdout.strip() == f"Success: no issues found in {modules} source files", proc.stdout
