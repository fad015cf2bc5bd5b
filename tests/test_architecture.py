"""The package's layers, read from the source: who may import whom, where argparse and ``main`` live.

Every module of ``arm3dof/`` is parsed with :mod:`ast` (nothing is imported), and each of its
``import`` statements, at any depth (lazy imports inside functions count), is resolved to
the ``arm3dof`` module it names. The layers, lowest first (README, "Architecture"):

    model, thesis_values, _format, _io, _jit, limits, _startup  <-  simulation  <-  control, experiments, metrics, envs
        <-  tuning, agents  <-  reports  <-  commands, cli

A module may import its own layer or lower ones, never a higher one.

Three more rules, on the same walk (README, "Architecture"):

- **Public names between packages.** A package is a first component under ``arm3dof/``
  (``model``, ``control``, ``envs``, ``agents``, ``robust``, ``reports``, ``commands``, ...), except
  that ``tuning.pid`` and ``tuning.mpc`` are packages of their own: each is one algorithm with its
  interface in its ``__init__``. A top-level module (``_io.py``, ``_jit.py``, ``limits.py``, ...) is a
  package of one module. A module may import any name of its own package; from another package
  only public ones: no module below that package's own component whose name starts with ``_``
  (``arm3dof.model._kernels``), no ``_``-name (``from arm3dof.model.loop import _terms``). A
  ``_``-module at the package root (``arm3dof._io``, ``arm3dof._jit``, ``arm3dof._format``,
  ``arm3dof._startup``) is the project's internal shared layer: anything may import it, though
  not its ``_``-names.
- **No import cycle** between modules, function-level imports included: a cycle hidden inside a
  function still ties the modules together and breaks once someone moves the import to the top.
  An edge is the module an ``import`` statement names (the parent packages Python initialises
  first are not edges); imports under ``if TYPE_CHECKING:`` never run and are left out.
- **Imports at the top.** A function-level import of an ``arm3dof`` module carries its reason on
  the statement's line, or on a comment line above it that covers the imports right below it, as
  ``# lazy: <reason>``; a function-level import of any other module is one of
  :data:`LAZY_THIRD_PARTY` (heavy or optional ones), never the standard library or a light
  dependency.
"""

from __future__ import annotations

import ast
import re
import sys
import textwrap
import tomllib
from dataclasses import dataclass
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


#: packages that are split one level further: each subpackage is a package of its own
SPLIT = ("tuning",)

#: third-party modules a function may import (top-level name -> why not at the module's top)
LAZY_THIRD_PARTY = {
    "torch": "the optional rl extra; seconds to import",
    "stable_baselines3": "the optional rl extra; imports torch",
    "tqdm": "the optional rl extra (train-rl's progress bar)",
    "ray": "the optional ray extra; seconds to import",
    "mujoco": "optional, tests and exports only",
    "pinocchio": "optional, tests and exports only",
    "pandas": "optional (SimulationResult.to_pandas only)",
    "osqp": "the constrained MPC's solver only",
    "matplotlib": "figures only; a command's start-up does not load it (tests/test_package.py)",
    "scipy": "the analyses that need it only; a command's start-up does not load it",
    "control": "python-control: the step metrics and linear loops only; slow to import",
    "pygad": "the GA only; a command's start-up does not load it",
    "numba": "arm3dof._jit sets the cache folder before numba's first import; start-up does not load it",
    "yaml": "hyperparameter files of train-rl and the RL Zoo only",
}

_LAZY_COMMENT = re.compile(r"#\s*lazy:\s*(\S.*)")


@dataclass(frozen=True)
class Import:
    """One name an ``import`` statement binds, resolved to absolute module names."""

    source: str  #: the importing module (dotted)
    path: str  #: its file, relative to the scanned root
    line: int
    target: str  #: the module the statement loads (for ``from m import sub``, ``m.sub`` when a module)
    name: str | None  #: the name taken from ``target`` (None: the module itself)
    in_function: bool  #: inside a function (runs when called, not at import)
    type_only: bool  #: under ``if TYPE_CHECKING:`` (never runs)
    lazy_reason: str | None  #: the text after ``# lazy:`` on the statement or the comment line above

    @property
    def where(self) -> str:
        return f"{self.path}:{self.line}"


def _dotted_in(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_module_in(root: Path, dotted: str) -> bool:
    base = root.joinpath(*dotted.split("."))
    return base.with_suffix(".py").exists() or (base / "__init__.py").exists()


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def scan(root: Path, package: str = "arm3dof") -> list[Import]:
    """Every import of every module of ``root/package`` (nothing is imported)."""
    found: list[Import] = []
    for path in sorted((root / package).rglob("*.py")):
        if "__pycache__" not in path.parts:
            found += _scan_file(root, path)
    return found


def _lazy_reason(lines: list[str], node: ast.stmt) -> str | None:
    """The text after ``# lazy:`` on the statement's lines or on a comment line right above it."""
    span = lines[node.lineno - 1 : node.end_lineno]
    above = lines[node.lineno - 2].strip() if node.lineno > 1 else ""
    for text_line in [*span, above if above.startswith("#") else ""]:
        match = _LAZY_COMMENT.search(text_line)
        if match:
            return match.group(1).strip()
    return None


def _from_module(here: str, node: ast.ImportFrom) -> str:
    """The absolute module of ``from ... import``, relative imports resolved against package ``here``."""
    if not node.level:
        return node.module or ""
    base = here.split(".")
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def _scan_file(root: Path, path: Path) -> list[Import]:
    found: list[Import] = []
    text = path.read_text()
    lines = text.splitlines()
    source = _dotted_in(root, path)
    here = source if path.name == "__init__.py" else source.rpartition(".")[0]
    rel = path.relative_to(root).as_posix()

    def visit(node: ast.AST, in_function: bool, type_only: bool) -> None:
        block_end, block_reason = -1, None  # a '# lazy:' comment covers the imports right below it
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                own = _lazy_reason(lines, child)
                if own or child.lineno != block_end + 1:
                    block_reason = own
                block_end = child.end_lineno
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                visit(child, True, type_only)
            elif isinstance(child, ast.If) and _is_type_checking(child):
                for stmt in child.body:
                    visit(ast.Module(body=[stmt], type_ignores=[]), in_function, True)
                for stmt in child.orelse:
                    visit(ast.Module(body=[stmt], type_ignores=[]), in_function, type_only)
            elif isinstance(child, ast.Import):
                why = block_reason
                for alias in child.names:
                    found.append(Import(source, rel, child.lineno, alias.name, None, in_function, type_only, why))
            elif isinstance(child, ast.ImportFrom):
                module = _from_module(here, child)
                why = block_reason
                for alias in child.names:
                    sub = f"{module}.{alias.name}"
                    target, name = (sub, None) if _is_module_in(root, sub) else (module, alias.name)
                    found.append(Import(source, rel, child.lineno, target, name, in_function, type_only, why))
            else:
                visit(child, in_function, type_only)

    visit(ast.parse(text, filename=str(path)), False, False)
    return found


def package_of(dotted: str) -> str:
    """The package a module belongs to: its first component below the root (two for :data:`SPLIT`)."""
    parts = dotted.split(".")[1:]
    if not parts:
        return dotted  # the root __init__
    depth = 2 if parts[0] in SPLIT and len(parts) > 1 else 1
    return ".".join(parts[:depth])


def _private_part(target: str) -> str | None:
    """The ``_``-component of ``target`` below its package's own component, if any."""
    parts = target.split(".")[1:]
    depth = len(package_of(target).split(".")) if len(parts) else 0
    return next((p for p in parts[depth:] if p.startswith("_")), None)


def _is_private_name(name: str | None) -> bool:
    return bool(name) and name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(imports: list[Import], package: str = "arm3dof") -> list[str]:
    """Imports of a ``_``-module or ``_``-name of another package, one line each."""
    out = []
    for imp in imports:
        if imp.target.split(".")[0] != package or package_of(imp.target) == package_of(imp.source):
            continue
        private = _private_part(imp.target)
        if private or _is_private_name(imp.name):
            what = f"{imp.target}.{imp.name}" if imp.name else imp.target
            out.append(
                f"{imp.where}: {imp.source} ({package_of(imp.source)}) imports {what}, private to "
                f"{package_of(imp.target)}: export it publicly there"
            )
    return out


def import_graph(imports: list[Import], package: str = "arm3dof") -> dict[str, dict[str, list[str]]]:
    """Module -> module it imports -> where (``path:line``), function-level imports included."""
    graph: dict[str, dict[str, list[str]]] = {}
    for imp in imports:
        graph.setdefault(imp.source, {})
        if imp.type_only or imp.target.split(".")[0] != package or imp.target == imp.source:
            continue
        graph[imp.source].setdefault(imp.target, []).append(imp.where)
    return graph


def strongly_connected(graph: dict[str, dict[str, list[str]]]) -> list[list[str]]:
    """Tarjan's strongly connected components of more than one module (the import cycles)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph.get(start, {}))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, {})))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    top = stack.pop()
                    on_stack.discard(top)
                    component.append(top)
                    if top == node:
                        break
                if len(component) > 1:
                    out.append(sorted(component))
    return sorted(out)


def import_cycles(imports: list[Import], package: str = "arm3dof") -> list[str]:
    """One message per cycle: its modules and the imports that close it."""
    graph = import_graph(imports, package)
    out = []
    for component in strongly_connected(graph):
        members = set(component)
        edges = [
            f"{a} -> {b} ({', '.join(dict.fromkeys(where))})"
            for a in component
            for b, where in sorted(graph[a].items())
            if b in members
        ]
        out.append(f"import cycle between {', '.join(component)}: " + "; ".join(edges))
    return out


def unjustified_lazy_imports(imports: list[Import], package: str = "arm3dof") -> list[str]:
    """Function-level imports without a reason: own modules without ``# lazy:``, others not listed."""
    out = []
    for imp in imports:
        if not imp.in_function or imp.type_only:
            continue
        top = imp.target.split(".")[0]
        if top == package:
            if not imp.lazy_reason:
                out.append(
                    f"{imp.where}: {imp.target} imported in a function: move it to the top, or say why "
                    "with '# lazy: <reason>'"
                )
        elif top not in LAZY_THIRD_PARTY:
            kind = "the standard library's " if top in sys.stdlib_module_names else ""
            out.append(
                f"{imp.where}: {kind}{imp.target} imported in a function: move it to the top (or add "
                "it to LAZY_THIRD_PARTY with the reason, if heavy and optional)"
            )
    return list(dict.fromkeys(out))  # one line per statement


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


def test_no_cross_package_import_of_a_private_name():
    found = private_imports(scan(ROOT))
    assert not found, "\n".join(found)


def test_no_import_cycle_function_level_imports_included():
    found = import_cycles(scan(ROOT))
    assert not found, "\n".join(found)


def test_function_level_imports_say_why():
    found = unjustified_lazy_imports(scan(ROOT))
    assert not found, "\n".join(found)


def test_the_scan_sees_function_level_and_type_only_imports():
    imports = scan(ROOT)
    lazy = [i for i in imports if i.source == "arm3dof.agents.train" and i.target.startswith("stable_baselines3")]
    assert lazy and all(i.in_function for i in lazy)
    typed = [i for i in imports if i.source == "arm3dof.metrics" and i.target == "arm3dof.simulation"]
    assert typed and all(i.type_only for i in typed)
    assert package_of("arm3dof.tuning.pid._ga") == "tuning.pid" and package_of("arm3dof._io") == "_io"
    assert package_of("arm3dof.model._kernels") == "model" and package_of("arm3dof") == "arm3dof"


def _plant(tmp_path: Path, files: dict[str, str]) -> list[Import]:
    for rel, text in files.items():
        path = tmp_path / "pkg" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
    for folder in [p for p in (tmp_path / "pkg").rglob("*") if p.is_dir()] + [tmp_path / "pkg"]:
        (folder / "__init__.py").touch()
    return scan(tmp_path, "pkg")


def test_the_checker_finds_a_planted_private_import(tmp_path):
    imports = _plant(
        tmp_path,
        {
            "a/_hidden.py": "x = 1\n",
            "a/public.py": "from pkg.a._hidden import x\n_y = 2\n",  # its own package: allowed
            "_shared.py": "def helper(): ...\ndef _inner(): ...\n",
            "b/user.py": """
                from pkg._shared import helper  # a root _-module: the shared layer, allowed
                from pkg.a.public import _y
                def f():
                    from pkg.a import _hidden  # lazy: planted
                    from pkg._shared import _inner  # lazy: planted
            """,
        },
    )
    found = private_imports(imports, "pkg")
    assert len(found) == 3, found
    assert "pkg/b/user.py:3: pkg.b.user (b) imports pkg.a.public._y, private to a" in found[0]
    assert "pkg.a._hidden" in found[1] and "pkg._shared._inner" in found[2]


def test_the_checker_finds_a_planted_cycle_hidden_in_a_function(tmp_path):
    imports = _plant(
        tmp_path,
        {
            "one.py": "from pkg import two\n",
            "two.py": "def f():\n    from pkg.three import g  # lazy: planted\n",
            "three.py": "import pkg.one\ndef g(): ...\n",
            "four.py": "import pkg.one\n",  # imports into the cycle, not part of it
            "five.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg import four\n",
        },
    )
    (cycle,) = import_cycles(imports, "pkg")
    assert cycle.startswith("import cycle between pkg.one, pkg.three, pkg.two: ")
    assert "pkg.two -> pkg.three (pkg/two.py:2)" in cycle
    graph = import_graph(imports, "pkg")
    assert graph["pkg.five"] == {}  # a TYPE_CHECKING import never runs
    assert strongly_connected({"a": {"b": []}, "b": {"c": []}, "c": {}}) == []


def test_the_checker_finds_planted_unjustified_lazy_imports(tmp_path):
    imports = _plant(
        tmp_path,
        {
            "mod.py": """
                def f():
                    import json
                    import torch
                    from pkg import other
                    # lazy: the reason on the line above, for the imports right below it
                    from pkg import other as again
                    from pkg.other import thing as too

                    from pkg.other import thing as alone
                    from pkg.other import thing  # lazy: because
                    from pkg.other import (
                        thing as same,
                    )  # lazy: a multi-line statement
            """,
            "other.py": "thing = 1\n",
        },
    )
    found = unjustified_lazy_imports(imports, "pkg")
    assert len(found) == 3, found
    assert found[0].startswith("pkg/mod.py:3: the standard library's json imported in a function")
    assert found[1].startswith("pkg/mod.py:5: pkg.other imported in a function")
    assert found[2].startswith("pkg/mod.py:10: pkg.other imported in a function")
