"""The package's layers, read from the source: who may import whom, where argparse and ``main`` live.

Every module of ``arm3dof/`` is parsed with :mod:`ast` (nothing is imported), and each of its
``import`` statements, at any depth (lazy imports inside functions count), is resolved to
the ``arm3dof`` module it names. The layers, lowest first (README, "Architecture"):

    model, thesis_values, _format, _io, _jit, limits, _startup  <-  simulation  <-  control, experiments, metrics, envs
        <-  tuning, agents  <-  reports  <-  commands, cli

A module may import its own layer or lower ones, never a higher one.
"""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "arm3dof"

#: first component under arm3dof/ -> layer (higher imports lower)
LAYERS = {
    "model": 0,
    "thesis_values": 0,
    "_format": 0,
    "_io": 0,
    "_jit": 0,
    "limits": 0,  # every size limit, checked by every layer above
    "_startup": 0,  # signal handling while a program imports: the standard library only
    "simulation": 1,
    "export": 1,  # URDF / MJCF writer: reads model/ only (was missing here after the export merge)
    "distributed": 1,  # the chunk executors (local, Ray): generic, import nothing of the package
    "control": 2,
    "experiments": 2,
    "metrics": 2,
    "envs": 2,
    "__init__": 2,  # the package root re-exports model, simulation and control
    "tuning": 3,
    "agents": 3,
    "robust": 3,  # plants, spec v1 and the Monte Carlo over them; runs RL policies too, so beside agents
    "reports": 4,
    "commands": 5,
    "cli": 5,
}
#: the packages the issue names: none of them may import reports/ or commands/
LIBRARY = ("tuning", "agents", "robust", "distributed", "control", "envs", "model", "simulation")

#: modules allowed to break a rule (none: every command lives in arm3dof/commands/)
PENDING: dict[str, str] = {}


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _dotted(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_module(dotted: str) -> bool:
    base = ROOT.joinpath(*dotted.split("."))
    return base.with_suffix(".py").exists() or (base / "__init__.py").exists()


def _imports(path: Path) -> set[str]:
    """Every module name (absolute) that ``path`` imports, relative imports resolved."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = _dotted(path) if path.name == "__init__.py" else _dotted(path).rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            found.add(module)
            for alias in node.names:  # `from arm3dof import thesis_values` imports a module
                if _is_module(f"{module}.{alias.name}"):
                    found.add(f"{module}.{alias.name}")
    return found


def _component(dotted: str) -> str | None:
    """The first component under ``arm3dof`` (``__init__`` for the root), None outside."""
    parts = dotted.split(".")
    if parts[0] != "arm3dof":
        return None
    return parts[1] if len(parts) > 1 else "__init__"


def _own_component(path: Path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix("").parts
    return parts[0]


def _violations() -> dict[str, list[str]]:
    """Module path -> what it breaks (empty lists left out)."""
    out: dict[str, list[str]] = {}
    for path in _modules():
        rel, own = _rel(path), _own_component(path)
        problems = []
        imports = _imports(path)
        for name in sorted(imports):
            comp = _component(name)
            if comp is None:
                continue
            assert comp in LAYERS, f"{rel} imports {name}: add {comp!r} to LAYERS (and the README's Architecture)"
            if own in LIBRARY and comp in ("reports", "commands", "_cli"):
                problems.append(f"imports {name} (a library package may not import reports/ or commands/)")
            elif own == "reports" and comp in ("commands", "_cli"):
                problems.append(f"imports {name} (reports/ may not import commands/)")
            elif LAYERS[comp] > LAYERS[own]:
                problems.append(f"imports {name}, a higher layer ({comp} above {own})")
        if "argparse" in imports and own != "commands":
            problems.append("imports argparse outside arm3dof/commands/")
        tree = ast.parse(path.read_text())
        defines_main = any(
            isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.name == "main" for n in ast.walk(tree)
        )
        if defines_main and own != "commands" and rel != "arm3dof/cli.py":
            problems.append("defines main outside arm3dof/commands/ and arm3dof/cli.py")
        if problems:
            out[rel] = problems
    return out


def test_the_walk_sees_the_package():
    """The checks below are only as good as the walk: it must find the modules and their imports."""
    rels = {_rel(p) for p in _modules()}
    assert {"arm3dof/cli.py", "arm3dof/model/_kernels.py", "arm3dof/commands/tune_pid.py"} <= rels
    assert "arm3dof.tuning.pid" in _imports(PACKAGE / "commands" / "tune_pid.py")
    assert "arm3dof.thesis_values" in _imports(PACKAGE / "tuning" / "pid" / "_report.py")
    assert "argparse" in _imports(PACKAGE / "commands" / "_cli.py")
    # a lazy import inside a function body counts as well
    assert "arm3dof.reports.robustness" in _imports(PACKAGE / "reports" / "build.py")


def test_layers_argparse_and_main():
    found = {rel: why for rel, why in _violations().items() if rel not in PENDING}
    assert not found, "\n".join(f"{rel}: {w}" for rel, whys in found.items() for w in whys)


def test_pending_modules_still_break_a_rule():
    """An allow-list entry that is no longer needed must go (the agents' CLIs have moved)."""
    found = _violations()
    stale = [rel for rel in PENDING if rel not in found]
    assert not stale, f"remove from PENDING in tests/test_architecture.py: {stale}"


def test_def_main_only_in_commands_and_cli():
    """The issue's check, as text: ``git grep -n "def main" arm3dof`` lists commands/ and cli.py only."""
    pattern = re.compile(r"^\s*(async\s+)?def main\b", re.MULTILINE)
    where = sorted(_rel(p) for p in _modules() if pattern.search(p.read_text()))
    allowed = [w for w in where if w.startswith("arm3dof/commands/") or w == "arm3dof/cli.py" or w in PENDING]
    assert where == allowed
    assert {"arm3dof/cli.py", "arm3dof/commands/simulate.py", "arm3dof/commands/report.py"} <= set(where)


@pytest.mark.parametrize("name", ["simulate", "tune-pid", "tune-mpc", "report"])
def test_commands_dispatch_to_arm3dof_commands(name):
    from arm3dof.cli import COMMANDS

    module = COMMANDS[name][0]
    assert module.startswith("arm3dof.commands."), module
    assert (ROOT / (module.replace(".", "/") + ".py")).exists()


def test_console_scripts_point_to_commands():
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    for name, target in scripts.items():
        module = target.partition(":")[0]
        assert module == "arm3dof.cli" or module.startswith("arm3dof.commands."), (name, target)
