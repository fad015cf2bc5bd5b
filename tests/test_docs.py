"""The documentation site builds in strict mode, and the version is the same everywhere it is written."""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import arm3dof

ROOT = Path(__file__).resolve().parents[1]


def test_mkdocs_builds_strict(tmp_path):
    """Every page, nav entry, link and mkdocstrings reference resolves (warnings fail the build)."""
    if importlib.util.find_spec("mkdocs") is None or importlib.util.find_spec("mkdocstrings_handlers") is None:
        pytest.skip("needs the docs extra (mkdocs, mkdocstrings-python)")
    site = tmp_path / "site"
    cmd = [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(ROOT / "mkdocs.yml"), "-d", str(site)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    api = (site / "api" / "index.html").read_text()
    assert "integration_dt" in api and "linear_loop" in api  # mkdocstrings rendered the docstrings
    assert (site / "reports" / "comparison" / "comparison_step.png").is_file()  # the hook published reports/
    assert (site / "changelog" / "index.html").is_file()


def test_version_agrees_everywhere():
    version = arm3dof.__version__
    assert tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"] == version
    citation = (ROOT / "CITATION.cff").read_text()
    assert re.findall(r"^\s*version: (\S+)$", citation, re.MULTILINE) == [version, version]
    assert re.search(rf"^## {re.escape(version)} - \d{{4}}-\d{{2}}-\d{{2}}$", (ROOT / "CHANGELOG.md").read_text(), re.M)


def test_citation_cites_the_thesis():
    citation = (ROOT / "CITATION.cff").read_text()
    assert "Model Predictive Control of 3-DOF Articulated Robotic Manipulator" in citation
    assert "Adama Science and Technology University" in citation and "year: 2022" in citation


def _readme_command(after: str) -> str:
    text = (ROOT / "README.md").read_text()
    block = text[text.index(after) :].split("\n\n")[1]  # the indented command after the sentence
    assert block.startswith("    "), block
    return block.strip()


def test_ci_runs_exactly_the_readme_test_command():
    command = _readme_command("Run the tests (the same command `.ci/run` runs):")
    venv, activate, rest = command.split(" && ", 2)  # .ci/run makes its own venv (.venv-ci) first
    assert (venv, activate) == ("python3 -m venv .venv", ". .venv/bin/activate")
    assert rest in (ROOT / ".ci" / "run").read_text().splitlines()


def test_quickstart_installs_no_torch_and_tune_pid_runs_without_it(tmp_path):
    """The first command installs the base package only, and tune-pid never imports torch or SB3."""
    command = _readme_command("Set up a fresh machine")
    assert command.endswith("&& tune-pid") and "torch" not in command and "[" not in command
    code = (
        "import sys\n"
        "class Missing:  # as on a machine without them: importing raises, nothing enters sys.modules\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in ('torch', 'stable_baselines3'):\n"
        "            raise ModuleNotFoundError(f'No module named {name!r}')\n"
        "sys.meta_path.insert(0, Missing())\n"
        "from arm3dof.commands.tune_pid import main\n"
        f"sys.exit(main(['--population', '6', '--generations', '1', '--out', {str(tmp_path / 'ga')!r}]))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (tmp_path / "ga" / "result.json").is_file()


def test_readme_python_example_runs():
    """The README's Python example runs as printed, and its first comment's torques are the ones it prints."""
    import numpy as np

    text = (ROOT / "README.md").read_text()
    code = re.search(r"## In Python\n\n```python\n(.*?)```", text, re.S).group(1)
    printed = re.search(r"starting torques \(([^)]*)\) N m", code).group(1)
    namespace: dict = {"print": lambda *args: None}
    exec(compile(code, "README.md", "exec"), namespace)
    np.testing.assert_allclose(namespace["res"].tau[0], [float(v) for v in printed.split(",")], atol=5e-5)
    assert namespace["best"].fitness > 0
