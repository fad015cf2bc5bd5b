"""``arm3dof report --check``: compare a regenerated reports tree with the committed one, number by number.

Every number of every JSON and Markdown file must agree to a relative 1e-9 (``REL_TOL``);
provenance entries (``SKIP_KEYS``: timing, versions, commit) are skipped. Markdown lines
must be identical once their numbers are masked, and then agree number by number.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

SKIP_KEYS = {"timing", "versions", "commit", "elapsed", "wall_s", "seconds_wall", "duration"}
REL_TOL = 1e-9
SECTION_DIRS = {"rl": "rl-evaluation", "robust-tuning": "robust-tuning-evaluation"}

_NUM = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def _compare_json(a: Any, b: Any, path: str, diffs: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k in SKIP_KEYS:
                continue
            if k not in a or k not in b:
                diffs.append(f"{path}.{k}: present in only one of the two")
                continue
            _compare_json(a[k], b[k], f"{path}.{k}", diffs)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            diffs.append(f"{path}: length {len(a)} != {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _compare_json(x, y, f"{path}[{i}]", diffs)
    elif isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if not math.isclose(a, b, rel_tol=REL_TOL, abs_tol=1e-12):
            diffs.append(f"{path}: {b!r} (committed) != {a!r} (regenerated)")
    elif a != b:
        diffs.append(f"{path}: {b!r} (committed) != {a!r} (regenerated)")


def _compare_md(new: str, old: str, path: str, diffs: list[str]) -> None:
    new_lines, old_lines = new.splitlines(), old.splitlines()
    if len(new_lines) != len(old_lines):
        diffs.append(f"{path}: {len(old_lines)} lines committed, {len(new_lines)} regenerated")
    for i, (a, b) in enumerate(zip(new_lines, old_lines)):
        if a != b and _NUM.sub("#", a) == _NUM.sub("#", b):
            for x, y in zip(_NUM.findall(a), _NUM.findall(b)):
                if not math.isclose(float(x), float(y), rel_tol=REL_TOL, abs_tol=1e-12):
                    diffs.append(f"{path}:{i + 1}: {y} (committed) != {x} (regenerated)")
        elif a != b:
            diffs.append(f"{path}:{i + 1}: text differs: {b!r} -> {a!r}")


def compare_trees(new_root: Path, old_root: Path, only: list[str]) -> list[str]:
    diffs: list[str] = []
    for name in only:
        if name == "index":
            files = [Path("README.md")]
        else:
            sub = Path(SECTION_DIRS.get(name, name))
            files = sorted(p.relative_to(new_root) for p in (new_root / sub).rglob("*") if p.suffix in (".json", ".md"))
        for rel in files:
            new_p, old_p = new_root / rel, old_root / rel
            if not old_p.exists():
                diffs.append(f"{rel}: not committed")
                continue
            if rel.suffix == ".json":
                _compare_json(json.loads(new_p.read_text()), json.loads(old_p.read_text()), str(rel), diffs)
            else:
                _compare_md(new_p.read_text(), old_p.read_text(), str(rel), diffs)
    return diffs
