"""What the tournament's build and its text share: the section's constants and its seed-aggregated cells.

:mod:`arm3dof.reports.tournament` computes the results with these grids and aggregates a row's
seeds with :func:`aggregate`; :mod:`arm3dof.reports.tournament_text` writes the same grids, the
target and the cells into ``README.md`` and the figures. Both import from here, so that the
imports between the section's modules go one way.
"""

from __future__ import annotations

from typing import Any

from arm3dof.reports.common import fmt
from arm3dof.robust.stats import iqm_interval, seed_spread

__all__ = [
    "DEFLECTION_GRID",
    "DEFLECTION_TABLE",
    "IQM_SEED",
    "RECOVERY_GRID",
    "RECOVERY_TABLE",
    "TARGET",
    "aggregate",
    "headline",
    "lookup",
    "num_cell",
    "pct",
    "rate_cell",
]

IQM_SEED = 0  #: the bootstrap's seed of every IQM interval
RECOVERY_GRID = tuple(round(0.5 + 0.05 * i, 10) for i in range(31))  #: [s] 0.5 .. 2
DEFLECTION_GRID = tuple(round(0.05 + 0.025 * i, 10) for i in range(39))  #: [rad] 0.05 .. 1
RECOVERY_TABLE = (0.5, 0.75, 1.0, 1.25, 1.5, 2.0)
DEFLECTION_TABLE = (0.05, 0.1, 0.2, 0.3, 0.5, 1.0)
#: the acceptance target of issue 30: spec v1 lower bound (torque, all references), spec v2 at chi, nominal IAE
TARGET = {"v1_lower_bound": 0.99, "v2_chi": 0.95, "nominal_iae": 0.45}


def lookup(doc: dict, path: tuple) -> Any:
    """Return the entry of the nested ``doc`` at the keys ``path``."""
    for k in path:
        doc = doc[k]
    return doc


def aggregate(members: dict[str, dict], path: tuple) -> dict[str, Any]:
    """One figure across a row's seeds: the value itself for one seed; median, range and IQM for several."""
    values = [float(lookup(m, path)) for m in members.values()]
    if len(values) == 1:
        return {"value": values[0]}
    return {**seed_spread(values), "iqm": iqm_interval(values, IQM_SEED)}


def pct(x: float) -> str:
    """Format a rate in [0, 1] as a percentage with one decimal."""
    return f"{100 * x:.1f}"


def rate_cell(members: dict[str, dict], path: tuple) -> str:
    """Write a rate's cell: the rate and its interval for one seed; IQM, interval, median and range for several."""
    if len(members) == 1:
        r = lookup(next(iter(members.values())), path)
        return f"{pct(r['rate'])} % [{pct(r['ci'][0])}, {pct(r['ci'][1])}]"
    a = aggregate(members, (*path, "rate"))
    q = a["iqm"]
    return (
        f"IQM {pct(q['iqm'])} % [{pct(q['ci'][0])}, {pct(q['ci'][1])}]; median {pct(a['median'])} % "
        f"({pct(a['min'])}-{pct(a['max'])}, {a['n']} seeds)"
    )


def num_cell(members: dict[str, dict], path: tuple) -> str:
    """Write a number's cell: the value for one seed; the median and range for several."""
    a = aggregate(members, path)
    if "value" in a:
        return fmt(a["value"])
    return f"{fmt(a['median'])} ({fmt(a['min'])}-{fmt(a['max'])})"


def headline(members: dict[str, dict], path: tuple) -> tuple[float, float, float]:
    """(value, low, high) of a rate for the figure: the rate and its interval, or the IQM and its interval."""
    if len(members) == 1:
        r = lookup(next(iter(members.values())), path)
        return r["rate"], r["ci"][0], r["ci"][1]
    q = aggregate(members, (*path, "rate"))["iqm"]
    return q["iqm"], q["ci"][0], q["ci"][1]
