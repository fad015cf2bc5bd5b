"""The edge of a constraint in omega0: the largest omega0 whose peak torque meets a bound, by bracketing.

Given ``peaks(omegas) -> (peak |tau_i| (N, 3), saturated (N,))`` for a batch of natural
frequencies and a bound per joint, :func:`find_edge`

1. brackets the edge between the largest feasible value of a starting grid and the next
   one (extending the grid geometrically, down to ``OMEGA_MIN`` or up to ``OMEGA_MAX``,
   when it is all infeasible or all feasible);
2. narrows the bracket on the lattice k ``tol``, ``probes_per_round`` probes per round,
   each round's probes evaluated as one batch, until the bracket holds no lattice point.

It trusts the bracket only if the binding ratio g(omega0) = max_i peak_i / bound_i is
non-decreasing over every probe inside it; otherwise it reports the decrease and returns no
edge, since a dip between probes could hide another crossing. The search knows nothing
about the arm: :func:`arm3dof.tuning.mpc.tune` gives it batches of MPC runs, the tests
give it closed-form curves.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["OMEGA_MAX", "OMEGA_MIN", "PROBES_PER_ROUND", "TOLERANCE", "EdgeSearch", "find_edge"]

#: [rad/s] resolution of the edge search
TOLERANCE = 1e-3
#: probes per bracketing round (one batch each)
PROBES_PER_ROUND = 15
#: [rad/s] the search never looks beyond these
OMEGA_MIN, OMEGA_MAX = 1e-2, 1e3


class _Evaluator:
    """Caches runs by omega0 and keeps every probe (for the plot and the JSON)."""

    def __init__(self, fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]) -> None:
        self.fn = fn
        self.cache: dict[float, tuple[np.ndarray, bool]] = {}

    def __call__(self, omegas: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        omegas = [float(o) for o in omegas]
        if not omegas:
            return np.empty((0, 3)), np.empty(0, dtype=bool)
        new = sorted({o for o in omegas if o not in self.cache})
        if new:
            peak, sat = self.fn(np.asarray(new))
            peak = np.asarray(peak, dtype=np.float64).reshape(len(new), 3)
            sat = np.asarray(sat, dtype=bool).reshape(len(new))
            for o, pk, s in zip(new, peak, sat):
                self.cache[o] = (pk, bool(s))
        return np.array([self.cache[o][0] for o in omegas]), np.array([self.cache[o][1] for o in omegas])

    def points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        om = np.array(sorted(self.cache))
        if len(om) == 0:
            return om, np.empty((0, 3)), np.empty(0, dtype=bool)
        peak, sat = self(om)
        return om, peak, sat


@dataclass
class EdgeSearch:
    """Outcome of :func:`find_edge`.

    ``status``: ``"ok"`` (``omega0`` is the edge), ``"non-monotonic"`` (g decreased inside
    the bracket: no edge returned),
    ``"infeasible"`` (not even ``OMEGA_MIN`` meets the bound) or ``"unbounded"`` (the bound
    holds up to ``OMEGA_MAX``).
    """

    status: str
    omega0: float | None
    lower: float | None  #: largest feasible probe
    upper: float | None  #: smallest infeasible probe above it
    binding_joint: int | None  #: 1-based joint whose ratio crosses 1 at the edge
    message: str
    rounds: int = 0
    probes: list[dict[str, Any]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "omega0": self.omega0,
            "lower": self.lower,
            "upper": self.upper,
            "binding_joint": self.binding_joint,
            "message": self.message,
            "rounds": self.rounds,
            "probes": self.probes,
            "warnings": self.warnings,
        }


def _ratio(peak: np.ndarray, budget: np.ndarray) -> np.ndarray:
    return np.max(peak / budget, axis=-1)


def _feasible(peak: np.ndarray, sat: np.ndarray, budget: np.ndarray) -> np.ndarray:
    return np.all(peak <= budget, axis=-1) & ~sat


def _lattice(lo: float, hi: float, tol: float, m: int) -> list[float]:
    """Up to m points k tol strictly inside (lo, hi), evenly spread."""
    k_lo, k_hi = math.floor(lo / tol + 1e-9) + 1, math.ceil(hi / tol - 1e-9) - 1
    if k_hi < k_lo:
        return []
    ks = np.unique(np.round(np.linspace(k_lo, k_hi, min(m, k_hi - k_lo + 1))).astype(np.int64))
    return [round(float(k) * tol, 12) for k in ks if lo < round(float(k) * tol, 12) < hi]


def find_edge(
    peaks: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    budget: Sequence[float] | np.ndarray,
    grid: Sequence[float] | np.ndarray,
    *,
    tol: float = TOLERANCE,
    probes_per_round: int = PROBES_PER_ROUND,
    omega_min: float = OMEGA_MIN,
    omega_max: float = OMEGA_MAX,
) -> EdgeSearch:
    """Largest omega0 whose peak |tau_i| <= budget_i on every joint, by bracketing.

    Parameters
    ----------
    peaks
        ``peaks(omegas) -> (peak (N, 3), saturated (N,) bool)`` for a batch of omega0
        values (``saturated``: some commanded torque exceeded the plant's limit).
    budget
        Bound per joint [N m].
    grid
        Starting points: the edge is bracketed between the largest feasible grid value
        and the next one (the grid is extended geometrically when it is all feasible or
        all infeasible).
    tol
        Resolution [rad/s]: probes lie on the lattice k tol, and the search stops when the
        bracket holds no lattice point, so the edge E satisfies E <= omega0 + tol.

    Returns
    -------
    EdgeSearch
        ``omega0`` is feasible and ``upper`` (<= omega0 + tol) is not. If the ratio
        g = max_i peak_i / budget_i decreases anywhere between two probes of the bracket,
        the status is ``"non-monotonic"`` and ``omega0`` is None: a dip could hide a
        second crossing, so the edge would not be trustworthy.
    """
    budget = np.asarray(budget, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(budget)) or np.any(budget <= 0):
        raise ValueError(f"budget must be three positive torques, got {budget.tolist()}")
    ev = _Evaluator(peaks)

    def table() -> list[dict[str, Any]]:
        om, pk, sat = ev.points()
        feas = _feasible(pk, sat, budget)
        return [
            {"omega0": float(o), "peak": p.tolist(), "saturated": bool(s), "feasible": bool(f)}
            for o, p, s, f in zip(om, pk, sat, feas)
        ]

    warnings: list[str] = []

    def result(status, omega0, lo, hi, msg, rounds=0, joint=None) -> EdgeSearch:
        return EdgeSearch(status, omega0, lo, hi, joint, msg, rounds, table(), list(warnings))

    pts = sorted({float(g) for g in grid})
    pk, sat = ev(pts)
    feas = _feasible(pk, sat, budget)
    if not feas.any():
        down = [pts[0] / 2.0**k for k in range(1, 64) if pts[0] / 2.0**k >= omega_min]
        if down:
            pk, sat = ev(down)
        if not down or not _feasible(pk, sat, budget).any():
            low = min(down + pts)
            return result(
                "infeasible",
                None,
                None,
                low,
                f"no omega0 >= {low:g} rad/s keeps the peak torque within the budget "
                f"{np.round(budget, 4).tolist()} N m",
            )
    elif feas[-1]:
        up = [pts[-1] * 2.0**k for k in range(1, 64) if pts[-1] * 2.0 ** (k - 1) < omega_max]
        pk, sat = ev(up)
        if _feasible(pk, sat, budget)[-1]:
            return result(
                "unbounded",
                None,
                max(up),
                None,
                f"the peak torque stays within the budget up to omega0 = {max(up):g} rad/s",
            )
    om, pk, sat = ev.points()
    feas = _feasible(pk, sat, budget)
    i_lo = int(np.flatnonzero(feas)[-1])
    lo, hi = float(om[i_lo]), float(om[i_lo + 1])
    below = om[:i_lo][~feas[:i_lo]]
    if len(below):
        # not an error: the edge asked for is the upper one (a disturbance, or gravity on
        # joint 2, can need more torque at small omega0); said so, since the feasible
        # omega0 then do not reach down to 0
        warnings.append(
            f"the bound is also exceeded below the edge, at omega0 = {', '.join(f'{o:g}' for o in below[:8])}"
            + (" ..." if len(below) > 8 else "")
            + f" rad/s; the grid values from {om[int(np.flatnonzero(om == below[-1])[0]) + 1]:g} to {lo:g}"
            " meet it, and so does the bracket up to the edge"
        )

    rounds = 0
    while True:
        # every probe so far inside the current bracket (the new round's included):
        # g must not decrease, or a dip between probes could hide another crossing
        inside = sorted(o for o in ev.cache if lo <= o <= hi)
        in_pk, in_sat = ev(inside)
        g = _ratio(in_pk, budget)
        drop = np.flatnonzero(np.diff(g) < -1e-12 * np.maximum(1.0, np.abs(g[:-1])))
        if len(drop):
            k = int(drop[0])
            return result(
                "non-monotonic",
                None,
                lo,
                hi,
                f"peak torque is not monotonic in omega0 inside the bracket [{lo:g}, {hi:g}]: "
                f"max_i peak_i/budget_i falls from {g[k]:.6g} at {inside[k]:g} to {g[k + 1]:.6g} at {inside[k + 1]:g}",
                rounds,
            )
        f = _feasible(in_pk, in_sat, budget)
        last_ok = int(np.flatnonzero(f)[-1])  # lo itself is feasible
        if not f[:last_ok].all():
            bad = inside[int(np.flatnonzero(~f)[0])]
            return result(
                "non-monotonic",
                None,
                lo,
                hi,
                f"feasibility is not monotonic inside [{lo:g}, {hi:g}]: {bad:g} exceeds the budget, "
                f"{inside[last_ok]:g} meets it",
                rounds,
            )
        lo, hi = inside[last_ok], inside[last_ok + 1]
        probes = _lattice(lo, hi, tol, probes_per_round)
        if not probes:
            break
        rounds += 1
        ev(probes)
    pk_lo, _ = ev([lo])
    pk_hi, sat_hi = ev([hi])
    over = pk_hi[0] / budget
    joint = int(np.argmax(over)) + 1
    how = "the commanded torque saturates on" if sat_hi[0] and over[joint - 1] <= 1.0 else "the budget is exceeded on"
    return result(
        "ok",
        lo,
        lo,
        hi,
        f"omega0 = {lo:.6g} rad/s: peak |tau| {np.round(pk_lo[0], 4).tolist()} within "
        f"{np.round(budget, 4).tolist()} N m; at {hi:.6g} {how} joint {joint}",
        rounds,
        joint,
    )
