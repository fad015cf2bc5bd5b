"""The committed results the report sections read (``tune-pid``, ``tune-mpc``), checked as data.

Each is read with :func:`arm3dof._io.read_json` and validated before any section uses it; a
section's context (``ctx``) caches them, so every section sees the same numbers.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from arm3dof._io import read_json

#: the repository's reports/ (the default of ``arm3dof report --out``)
DEFAULT_OUT = Path(__file__).resolve().parents[2] / "reports"


def _number(doc: Any, path: Path, field: str, *, optional: bool = False) -> None:
    ok = isinstance(doc, (int, float)) and not isinstance(doc, bool) and math.isfinite(doc)
    if not ok and not (optional and doc is None):
        raise ValueError(f"{str(path)!r}: {field} must be a finite number, got {doc!r}")


def read_ga_result(path: Path) -> dict:
    """Read a committed ``tune-pid/result.json``, checked (gains kp/ki/kd of 3 numbers, fitness); ValueError."""
    doc = read_json(path)
    gains = doc.get("gains") if isinstance(doc, dict) else None
    if not isinstance(gains, dict):
        raise ValueError(f"{str(path)!r}: 'gains' must be an object with kp, ki, kd, got {gains!r}")
    for key in ("kp", "ki", "kd"):
        v = gains.get(key)
        if not (isinstance(v, list) and len(v) == 3):
            raise ValueError(f"{str(path)!r}: gains.{key} must be 3 numbers, got {v!r}")
        for x in v:
            _number(x, path, f"gains.{key}")
    _number(doc.get("fitness"), path, "fitness")
    return doc


def read_mpc_result(path: Path) -> dict:
    """Read a committed ``tune-mpc/result.json``, checked (omega0, sweep); ValueError."""
    doc = read_json(path)
    if not isinstance(doc, dict):
        raise ValueError(f"{str(path)!r} must hold a JSON object, got {type(doc).__name__}")
    _number(doc.get("omega0"), path, "omega0", optional=True)
    if not isinstance(doc.get("sweep", []), (list, dict)):
        raise ValueError(f"{str(path)!r}: sweep must be a list, got {doc.get('sweep')!r}")
    return doc


def _ga_result(ctx: dict) -> dict:
    if "tune-pid" not in ctx:
        path = ctx["committed"] / "tune-pid" / "result.json"
        if not path.exists():
            raise ValueError(
                f"section needs {path}: run `arm3dof report --only tune-pid --out {ctx['committed']}` first"
            )
        ctx["tune-pid"] = read_ga_result(path)
    return ctx["tune-pid"]


def _mpc_result(ctx: dict) -> dict | None:
    if "tune-mpc" not in ctx:
        path = ctx["committed"] / "tune-mpc" / "result.json"
        ctx["tune-mpc"] = read_mpc_result(path) if path.exists() else None
    return ctx["tune-mpc"]
