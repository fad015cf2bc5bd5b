"""Number and table formatting shared by the tuners' reports and ``arm3dof report``.

It sits below both ``arm3dof/tuning/`` and ``arm3dof/reports/`` so that a tuner can write
its Markdown report without importing the report builder: one rule (:func:`fmt`) prints
every number of every table, 4 decimals in the normal range and 4 significant digits in
scientific notation outside it.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["fmt", "fmt_g", "md_cell", "md_table"]


def fmt(x: Any, digits: int = 4) -> str:
    """Format a number for a Markdown table: 4 significant decimals, '-' for missing/NaN."""
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    x = float(x)
    if not math.isfinite(x):
        return "NaN" if math.isnan(x) else ("inf" if x > 0 else "-inf")
    if x == 0:
        return "0"
    if abs(x) >= 1e4 or abs(x) < 1e-3:
        return f"{x:.{digits - 1}e}"
    return f"{x:.{digits}f}"


def md_cell(text: str) -> str:
    r"""Make ``text`` safe for one GitHub-flavoured Markdown table cell.

    GFM splits a table row at every unescaped ``|``, even inside a code span, so ``|tau|``
    or ``mpc|pid`` would add cells; each ``|`` becomes ``\|``, which renders as ``|``.
    Newlines would end the row, so they become spaces.
    """
    return text.replace("\\|", "|").replace("|", "\\|").replace("\n", " ")


def md_table(header: list[str], rows: list[list[Any]]) -> str:
    """Format a Markdown table; numbers in ``rows`` go through :func:`fmt`, every cell through :func:`md_cell`."""
    lines = ["| " + " | ".join(md_cell(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for row in rows:
        if len(row) != len(header):
            raise ValueError(f"md_table: a row has {len(row)} cells, the header {len(header)}: {row!r}")
        lines.append("| " + " | ".join(md_cell(fmt(c) if not isinstance(c, str) else c) for c in row) + " |")
    return "\n".join(lines) + "\n"


def fmt_g(x: float | None, digits: int = 4) -> str:
    """Format a number for a terminal summary: ``digits`` significant digits (``%g``), '-' for missing/NaN/inf."""
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"
