"""``arm3dof tune-mpc``: the MPC law's natural frequency omega0 under a torque bound.

The thesis picked omega0 by hand from five values (Table 4.1, xi = 0.74): the torque each
joint needs over the step response grows with omega0, and it took 7.5 rad/s, "bounded by
PIDGA output", although the 40 N m limit alone allows about 10 rad/s. This command does
that search properly:

1. the sweep: every omega0 of ``--grid`` runs the experiment (one
   :func:`arm3dof.simulate_batch` call) and gives the thesis's Table 4.1 columns
   (omega0, alpha, beta, p, w, per-joint min and max of the applied torque);
2. the bound: the torque limit (``--budget limit``), or the peak |tau_i| of the thesis's
   Table 5.1 PID gains on the same experiment (``pidga``), or of a ``tune-pid`` result
   (``FILE``);
3. the edge: the largest omega0 whose peak |tau_i| stays within the bound on every joint
   (and whose commanded torque never saturates), found by a bracketing search on a
   lattice of 1e-3 rad/s, each round's probes run as one batch.

The search trusts the bracket only if the binding ratio g(omega0) = max_i peak_i / bound_i
is non-decreasing over every probe inside it; otherwise it reports the decrease and
returns no edge, since a dip between probes could hide another crossing.

The law itself (eqs. 4.17-4.30) has no online constraint handling: the bound is met only
through the choice of omega0, which is what this command makes.

Outputs in ``--out`` (default ``reports/tune-mpc``): ``result.json``, ``report.md`` and
``peak_torque.png``. :func:`table_4_1_comparison` and :func:`format_table_4_1` give the
side-by-side reproduction of Table 4.1 for the reports.
"""

from __future__ import annotations

import argparse
import io
import math
import platform
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof._cli import (
    ArgumentParser,
    CommandError,
    check_writable_dir,
    non_negative_int,
    positive_float,
    run_command,
)
from arm3dof._io import atomic_write_bytes, atomic_write_text, dumps_json
from arm3dof.control import XI_MIN, MPCController, PIDController, mpc_parameters
from arm3dof.control.base import load_pid_gains
from arm3dof.model.disturbance import DISTURBANCE_NAMES
from arm3dof.model.dynamics import MODEL_NAMES, ArmModel, make_model
from arm3dof.model.params import ArmParams
from arm3dof.model.reference import THESIS_TARGET

__all__ = [
    "DEFAULT_GRID",
    "TABLE_4_1",
    "TOLERANCE",
    "EdgeSearch",
    "Sweep",
    "TuneConfig",
    "find_edge",
    "format_table_4_1",
    "main",
    "run_sweep",
    "table_4_1_comparison",
    "tune_mpc",
]

PROG = "arm3dof tune-mpc"

#: [rad/s] default sweep; contains the thesis's five Table 4.1 values
DEFAULT_GRID = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 7.5, 8.0, 9.0, 10.0, 11.0, 12.0)
#: [rad/s] resolution of the edge search
TOLERANCE = 1e-3
#: probes per bracketing round (one batch each)
PROBES_PER_ROUND = 15
#: [rad/s] the search never looks beyond these
OMEGA_MIN, OMEGA_MAX = 1e-2, 1e3

#: Thesis Table 4.1 (xi = 0.74): omega0 -> ((tau1 min, max), (tau2 min, max), (tau3 min, max)) [N m]
TABLE_4_1: dict[float, tuple[tuple[float, float], ...]] = {
    1.0: ((0.5907, 1.8781), (3.4374, 4.6677), (0.0081, 1.2426)),
    4.0: ((-0.1925, 8.5645), (0.9385, 3.5709), (-2.7859, 1.4880)),
    7.0: ((-0.2244, 20.2442), (-6.7606, 3.8747), (-5.8180, 2.0280)),
    7.5: ((-0.2259, 22.909), (-8.4806, 4.0099), (-6.3164, 2.1466)),
    10.0: ((-0.1892, 39.8488), (-18.860, 4.9641), (-8.7970, 2.8625)),
}
#: Thesis's own numbers for the pidga comparison: PIDGA peak |tau| (Tables 5.6-5.8)
THESIS_PIDGA_PEAK = (24.8649, 8.8917, 7.3159)
#: a Table 4.1 entry more than this far (relative) from the printed value gets a reason
REASON_THRESHOLD = 0.03


# --------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class TuneConfig:
    """Settings of one ``tune-mpc`` run (the ``config`` of ``result.json``)."""

    xi: float = 0.74  #: damping ratio (>= 1/sqrt(2), eq. 4.29)
    torque_limit: float = 40.0  #: [N m] plant saturation |tau_i| (eq. 4.12)
    budget: str = "limit"  #: "limit", "pidga" or the path of a tune-pid result
    model: str = "thesis"  #: plant model (the controller linearizes with the same)
    reference: str = "step"  #: "step", "ramp" or "sine"
    disturbance: str = "none"  #: "none", "payload", "noise" or "both"
    horizon: float | None = None  #: [s] simulated time; None: the experiment's default
    dt: float = 1e-3  #: [s] RK4 step
    seed: int = 0  #: seed of the noise disturbance (one realisation shared by all runs)
    grid: tuple[float, ...] = DEFAULT_GRID  #: [rad/s] sweep values
    tol: float = TOLERANCE  #: [rad/s] edge resolution

    def __post_init__(self) -> None:
        if not math.isfinite(self.xi) or self.xi < XI_MIN:
            raise ValueError(f"xi must be >= 1/sqrt(2) = {XI_MIN:.6f} (eq. 4.29), got {self.xi!r}")
        if not math.isfinite(self.torque_limit) or self.torque_limit <= 0:
            raise ValueError(f"torque limit must be positive, got {self.torque_limit!r}")
        if self.model not in MODEL_NAMES:
            raise ValueError(f"unknown model {self.model!r}; expected one of {sorted(MODEL_NAMES)}")
        if self.reference not in ("step", "ramp", "sine"):
            raise ValueError(f"unknown reference {self.reference!r}; expected step, ramp or sine")
        if self.disturbance not in DISTURBANCE_NAMES:
            raise ValueError(f"unknown disturbance {self.disturbance!r}; expected one of {list(DISTURBANCE_NAMES)}")
        if not math.isfinite(self.dt) or self.dt <= 0:
            raise ValueError(f"dt must be positive, got {self.dt!r}")
        if self.horizon is not None and (not math.isfinite(self.horizon) or self.horizon < self.dt):
            raise ValueError(f"horizon must be at least one step dt = {self.dt}, got {self.horizon!r}")
        grid = tuple(sorted({float(g) for g in self.grid}))
        if not grid:
            raise ValueError("grid must hold at least one omega0")
        bad = [g for g in grid if not math.isfinite(g) or g <= 0]
        if bad:
            raise ValueError(f"grid values must be positive finite omega0 [rad/s], got {bad[0]!r}")
        object.__setattr__(self, "grid", grid)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        if not math.isfinite(self.tol) or self.tol <= 0:
            raise ValueError(f"tol must be positive, got {self.tol!r}")

    def budget_gains(self) -> dict[str, list[float]] | None:
        """PID gains that set the budget (None for ``limit``)."""
        from arm3dof.control import THESIS_PID_GAINS

        if self.budget == "limit":
            return None
        gains = THESIS_PID_GAINS if self.budget == "pidga" else load_pid_gains(self.budget)
        return {k: list(v) for k, v in gains.items()}

    def plant(self) -> ArmModel:
        return make_model(self.model, ArmParams().replace(torque_limit=self.torque_limit))

    def experiment(self) -> dict[str, Any]:
        """``reference``, ``disturbance``, ``seconds`` for :func:`arm3dof.simulate_batch`."""
        from arm3dof.experiments import experiment_kwargs

        return experiment_kwargs(self.reference, disturbance=self.disturbance, seconds=self.horizon)

    def as_dict(self) -> dict[str, Any]:
        kw = self.experiment()
        return {
            "xi": self.xi,
            "torque_limit": self.torque_limit,
            "budget": self.budget,
            "model": self.model,
            "reference": self.reference,
            "disturbance": self.disturbance,
            "horizon": kw["seconds"],
            "dt": self.dt,
            "seed": self.seed if kw["disturbance"].is_random else None,
            "grid": list(self.grid),
            "budget_gains": self.budget_gains(),
            "tol": self.tol,
            "search": f"bracketing on a lattice of tol, {PROBES_PER_ROUND} probes per batch",
        }


# --------------------------------------------------------------------------- evaluation


@dataclass
class Sweep:
    """Applied-torque extremes of MPC runs, one row per omega0 (sorted)."""

    omega0: np.ndarray  #: (N,) [rad/s]
    tau_min: np.ndarray  #: (N, 3) [N m]
    tau_max: np.ndarray  #: (N, 3) [N m]
    saturated_fraction: np.ndarray  #: (N,)
    diverged: np.ndarray  #: (N,) bool

    @property
    def peak(self) -> np.ndarray:
        """max |tau_i| over the run, (N, 3); inf for a diverged run."""
        peak = np.maximum(np.abs(self.tau_min), np.abs(self.tau_max))
        return np.where(self.diverged[:, None] | ~np.isfinite(peak), np.inf, peak)

    def rows(self, xi: float) -> list[dict[str, Any]]:
        """The ``sweep`` entries of ``result.json`` (thesis Table 4.1 columns)."""
        out = []
        for k, om in enumerate(self.omega0):
            par = mpc_parameters(float(om), xi)
            out.append(
                {
                    "omega0": float(om),
                    "alpha": par.alpha,
                    "beta": par.beta,
                    "p": par.p,
                    "w": par.w,
                    "tau_min": self.tau_min[k].tolist(),
                    "tau_max": self.tau_max[k].tolist(),
                }
            )
        return out


def _seeds(config: TuneConfig, kw: dict[str, Any]) -> int | None:
    return config.seed if kw["disturbance"].is_random else None


def run_sweep(omegas: Sequence[float], config: TuneConfig) -> Sweep:
    """Run the MPC law at each omega0 (one :func:`arm3dof.simulate_batch` call)."""
    from arm3dof.simulation import simulate_batch

    om = np.asarray(sorted({float(o) for o in omegas}), dtype=np.float64)
    kw = config.experiment()
    plant = config.plant()
    batch = simulate_batch(
        [MPCController(float(o), config.xi) for o in om],
        plant=plant,
        dt=config.dt,
        seeds=_seeds(config, kw),
        **kw,
    )
    return Sweep(om, batch.tau_min, batch.tau_max, batch.saturated_fraction, batch.diverged)


def pid_budget(config: TuneConfig, gains: dict[str, Sequence[float]] | None = None) -> np.ndarray:
    """Peak |tau_i| (3,) of PID (default: thesis Table 5.1 gains) on the same experiment."""
    from arm3dof.simulation import simulate_batch

    ctrl = PIDController() if gains is None else PIDController(**gains)
    kw = config.experiment()
    batch = simulate_batch([ctrl], plant=config.plant(), dt=config.dt, seeds=_seeds(config, kw), **kw)
    if batch.diverged[0]:
        raise ValueError("the PID run that sets the torque budget diverged")
    return batch.tau_peak_abs[0].copy()


class _Evaluator:
    """Caches runs by omega0 and keeps every probe (for the plot and the JSON)."""

    def __init__(self, fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]) -> None:
        self.fn = fn
        self.cache: dict[float, tuple[np.ndarray, bool]] = {}

    def __call__(self, omegas: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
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
    budget: Sequence[float],
    grid: Sequence[float],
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


# --------------------------------------------------------------------------- Table 4.1


def _start_torques(model: ArmModel, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """tau(0) = M(0) chi(0) + G(0) and its right limit tau(0+) (exact FL, step from rest).

    At t = 0 the joints are at rest, so the Coulomb term Fs sgn(qd) is 0; just after,
    sgn(qd_i(0+)) = sgn(chi_i(0)) because qdd = chi under exact feedback linearization,
    so tau_i(0+) = tau_i(0) + Fs sgn(chi_i(0)). A fixed-step run holds sgn(qd(0)) = 0 over
    its first step and never samples tau(0+); a continuous-time Simulink run does.
    """
    q0 = np.zeros(3)
    chi0 = alpha * (np.asarray(THESIS_TARGET) - q0)
    tau0 = model.inertia(q0) @ chi0 + model.bias(q0, np.zeros(3))
    return tau0, tau0 + model.params.coulomb * np.sign(chi0)


def _reason(entry: dict[str, Any]) -> str:
    """One line on why an entry is more than REASON_THRESHOLD off the printed value."""
    ours, printed, start, kind = entry["computed"], entry["printed"], entry["tau_start"], entry["extreme"]
    if (kind == "min" and printed > start + 1e-9) or (kind == "max" and printed < start - 1e-9):
        rel = "above" if kind == "min" else "below"
        return (
            f"the printed {kind} lies {rel} tau(0) = M(0) chi(0) + G(0) = {start:.4f}, where every run "
            "starts, so the printed range cannot include t = 0 (a different window or run)"
        )
    if abs(ours - printed) < 0.01:
        return f"a near-zero value: the difference is only {abs(ours - printed):.4f} N m"
    beyond = ours < printed if kind == "min" else ours > printed
    if beyond:
        return (
            f"our torque reaches further (at t = {entry['time']:.3f} s): exact FL gives the exact "
            "second-order response (3.1 % overshoot at xi = 0.74), the thesis's runs are not (0.275 %, notes sec. 6)"
        )
    where = "starts at its extreme" if entry["where"] != "transient" else f"peaks at t = {entry['time']:.3f} s"
    return (
        f"the thesis's torque goes further than ours (as its tau1 at 7.5 rad/s climbs from 22.3378 at t = 0 to "
        f"22.9040, Table 5.6); under exact FL ours {where}: the printed run is not the exact-FL one"
    )


def table_4_1_comparison(
    *, model: str | ArmModel = "thesis", xi: float = 0.74, seconds: float = 5.0, dt: float = 1e-3
) -> list[dict[str, Any]]:
    """All 30 torque extremes of Table 4.1, ours next to the printed ones.

    Runs the five omega0 rows (step from rest, no disturbance) in one recorded batch.
    Each entry: ``omega0``, ``alpha``, ``beta``, ``joint`` (1-3), ``extreme``
    (``"min"``/``"max"``), ``computed`` (our applied-torque extreme), ``time`` (when it
    occurs), ``printed``, ``rel_diff`` ((computed - printed) / |printed|), ``where``,
    ``exact``, ``tau_start`` (tau_i(0)) and ``reason``.

    ``where`` is ``"t=0"`` when the extreme is tau(0) itself, fixed exactly by the
    equations (tau(0) = M(0) chi(0) + G(0)); ``"t=0+"`` when it is the right limit at 0,
    where the Coulomb term Fs sgn(qd) switches on toward the extreme (the fixed-step run
    samples it one step late; ``exact`` is the limit tau(0) + Fs sgn(chi(0))); otherwise
    ``"transient"`` (``exact`` None). ``reason`` is one line for entries more than 3 % off,
    else "".
    """
    from arm3dof.simulation import simulate_batch

    plant = make_model(model)
    om = sorted(TABLE_4_1)
    batch = simulate_batch([MPCController(o, xi) for o in om], plant=plant, seconds=seconds, dt=dt, record=True)
    entries = []
    for k, o in enumerate(om):
        rec = batch.recordings[k]  # type: ignore[index]
        par = mpc_parameters(o, xi)
        tau0, tau0p = _start_torques(plant, par.alpha)
        for j in range(3):
            for e, kind in enumerate(("min", "max")):
                series = rec.tau[:, j]
                idx = int(np.argmin(series) if kind == "min" else np.argmax(series))
                value = float(batch.tau_min[k, j] if kind == "min" else batch.tau_max[k, j])
                toward = (tau0p[j] < tau0[j]) if kind == "min" else (tau0p[j] > tau0[j])
                if idx == 0 and not toward:
                    where, exact = "t=0", float(tau0[j])
                elif idx <= 1 and toward:
                    where, exact = "t=0+", float(tau0p[j])
                else:
                    where, exact = "transient", None
                printed = TABLE_4_1[o][j][e]
                entry = {
                    "omega0": o,
                    "alpha": par.alpha,
                    "beta": par.beta,
                    "joint": j + 1,
                    "extreme": kind,
                    "computed": value,
                    "time": float(rec.t[idx]),
                    "printed": printed,
                    "rel_diff": (value - printed) / abs(printed),
                    "where": where,
                    "exact": exact,
                    "tau_start": float(tau0[j]),
                }
                entry["reason"] = _reason(entry) if abs(entry["rel_diff"]) > REASON_THRESHOLD else ""
                entries.append(entry)
    return entries


def format_table_4_1(entries: Sequence[dict[str, Any]]) -> str:
    """Markdown: the 30 entries of :func:`table_4_1_comparison`, ours next to the thesis's."""
    lines = [
        "| omega0 | joint | extreme | ours [N m] | at t [s] | where | exact [N m] | thesis [N m] | diff | reason |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for e in entries:
        exact = "" if e["exact"] is None else f"{e['exact']:.4f}"
        lines.append(
            f"| {e['omega0']:g} | {e['joint']} | {e['extreme']} | {e['computed']:.4f} | {e['time']:.3f} | "
            f"{e['where']} | {exact} | {e['printed']:g} | {100 * e['rel_diff']:+.2f} % | {e['reason']} |"
        )
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- the command


def tune_mpc(config: TuneConfig, gains: dict[str, Sequence[float]] | None = None) -> dict[str, Any]:
    """Sweep, bound and edge search; returns the ``result.json`` document.

    ``gains``: PID gains of a ``--budget FILE`` (ignored for ``limit`` and ``pidga``).
    """
    from arm3dof.experiments import run_experiment
    from arm3dof.metrics import compute_metrics

    if config.budget == "limit":
        budget = np.full(3, config.torque_limit)
    elif config.budget == "pidga":
        budget = pid_budget(config)
    else:
        if gains is None:
            gains = load_pid_gains(config.budget)
        budget = pid_budget(config, gains)

    sweep = run_sweep(config.grid, config)
    known = {float(o): (pk, sf > 0) for o, pk, sf in zip(sweep.omega0, sweep.peak, sweep.saturated_fraction)}

    def peaks(omegas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        new = [float(o) for o in omegas if float(o) not in known]
        if new:
            s = run_sweep(new, config)
            known.update({float(o): (pk, sf > 0) for o, pk, sf in zip(s.omega0, s.peak, s.saturated_fraction)})
        return np.array([known[float(o)][0] for o in omegas]), np.array([known[float(o)][1] for o in omegas])

    search = find_edge(peaks, budget, config.grid, tol=config.tol)
    doc: dict[str, Any] = {"omega0": search.omega0, "xi": config.xi, "budget": budget.tolist()}
    if search.omega0 is not None:
        par = mpc_parameters(search.omega0, config.xi)
        doc.update(p=par.p, w=par.w, alpha=par.alpha, beta=par.beta)
        kw = config.experiment()
        res = run_experiment(
            MPCController(search.omega0, config.xi),
            config.reference,
            plant=config.plant(),
            disturbance=config.disturbance,
            seconds=kw["seconds"],
            dt=config.dt,
            seed=config.seed,
        )
        metrics = compute_metrics(res)
    else:
        doc.update(p=None, w=None, alpha=None, beta=None)
        metrics = {}
    metrics["search"] = search.as_dict()
    doc["sweep"] = sweep.rows(config.xi)
    doc["metrics"] = metrics
    doc["config"] = config.as_dict()
    doc["versions"] = _versions()
    return doc


def _versions() -> dict[str, str]:
    import matplotlib
    import numba
    import scipy

    from arm3dof import __version__

    return {
        "arm3dof": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "matplotlib": matplotlib.__version__,
    }


def _plot(doc: dict[str, Any]) -> bytes:
    """PNG: peak |tau_i| against omega0 (sweep and search probes), the bound, the edge."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    probes = doc["metrics"]["search"]["probes"]
    om = np.array([p["omega0"] for p in probes])
    pk = np.array([p["peak"] for p in probes]).reshape(-1, 3)
    order = np.argsort(om)
    om, pk = om[order], pk[order]
    keep = om <= max(max(doc["config"]["grid"]), doc["omega0"] or 0.0) * 1.05
    om, pk = om[keep], pk[keep]
    grid = np.array([r["omega0"] for r in doc["sweep"]])
    gpk = np.array([np.maximum(np.abs(r["tau_min"]), np.abs(r["tau_max"])) for r in doc["sweep"]])
    budget = doc["budget"]
    fig, ax = plt.subplots(figsize=(7.0, 4.2), dpi=110)
    colors = ("tab:blue", "tab:orange", "tab:green")
    for j in range(3):
        ax.plot(om, pk[:, j], "-", color=colors[j], lw=1.4, label=f"joint {j + 1} peak |tau|")
        ax.plot(grid, gpk[:, j], "o", color=colors[j], ms=4)
        ax.axhline(budget[j], color=colors[j], ls="--", lw=1.0, label=f"bound joint {j + 1} ({budget[j]:.4g} N m)")
    if doc["omega0"] is not None:
        ax.axvline(doc["omega0"], color="k", ls=":", lw=1.0)
        at = doc["metrics"]["torque"]
        peak_at = np.maximum(np.abs(at["min"]), np.abs(at["max"]))
        ax.plot([doc["omega0"]] * 3, peak_at, "k*", ms=9, label=f"chosen omega0 = {doc['omega0']:.4g} rad/s")
    ax.set_xlabel("omega0 [rad/s]")
    ax.set_ylabel("peak applied |tau_i| [N m]")
    ax.set_title(f"MPC law, xi = {doc['xi']:g}: peak torque over the {doc['config']['reference']} response")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _fmt(v: float | None, digits: int = 4) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _start_edge(doc: dict[str, Any]) -> float | None:
    """omega0 at which the binding joint's start torque reaches its bound (step only), or None.

    For a step from rest tau_j(0) = alpha sum_k M_jk(0) e_k(0) + G_j(0) (chi(0) = alpha e(0)),
    so it reaches the bound b_j at alpha = (+-b_j - G_j(0)) / sum_k M_jk(0) e_k(0). With a
    PID budget set by PID's own start torque (chi(0) = Kp e(0)), that alpha is the
    M(0)-row-weighted mean of the Kp gains.
    """
    cfg = doc["config"]
    joint = doc["metrics"]["search"]["binding_joint"]
    if cfg["reference"] != "step" or cfg["disturbance"] != "none" or joint is None:
        return None
    model = make_model(cfg["model"], ArmParams().replace(torque_limit=cfg["torque_limit"]))
    q0 = np.zeros(3)
    slope = float(model.inertia(q0)[joint - 1] @ np.asarray(THESIS_TARGET))
    grav = float(model.bias(q0, q0)[joint - 1])
    if slope == 0:
        return None
    bound = doc["budget"][joint - 1]
    alpha = (math.copysign(bound, slope) - grav) / slope
    return math.sqrt(alpha) if alpha > 0 else None


def _start_edge_line(doc: dict[str, Any]) -> list[str]:
    star = _start_edge(doc)
    if star is None or doc["omega0"] is None or abs(star - doc["omega0"]) > 2.0 * doc["config"]["tol"]:
        return []
    joint = doc["metrics"]["search"]["binding_joint"]
    text = (
        f"- The binding torque is joint {joint}'s start torque tau(0) = M(0) chi(0) + G(0), chi(0) = alpha e(0): "
        f"it reaches the bound at alpha = {star**2:.4f}, omega0 = {star:.4f} rad/s"
    )
    if doc["config"]["budget"] == "limit":
        text += (
            "; the thesis's 'about 10 rad/s' is the same edge (its Table 4.1 has tau1 max = 39.8488 N m at 10 rad/s, "
            "ours 39.7117)."
        )
    elif _pid_peak_is_start(doc, joint):
        text += (
            ". PID starts from the same formula with chi(0) = Kp e(0), so the edge is where alpha equals the "
            "M(0)-row-weighted mean of its Kp gains (the thesis's alpha = 56.25 is below it); the Coulomb step at "
            "t = 0+ adds the same 0.04 N m to both."
        )
    else:
        text += "."
    return [text]


def _pid_peak_is_start(doc: dict[str, Any], joint: int) -> bool:
    """True when the PID budget on ``joint`` is PID's own start torque |M(0) Kp e(0) + G(0)|."""
    cfg = doc["config"]
    gains = cfg.get("budget_gains")
    if not gains:
        return False
    model = make_model(cfg["model"], ArmParams().replace(torque_limit=cfg["torque_limit"]))
    q0 = np.zeros(3)
    tau0 = model.inertia(q0) @ (np.asarray(gains["kp"]) * np.asarray(THESIS_TARGET)) + model.bias(q0, q0)
    b = doc["budget"][joint - 1]
    return abs(abs(float(tau0[joint - 1])) - b) <= 1e-6 * b


def _why_not_7_5(doc: dict[str, Any]) -> list[str]:
    om = doc["omega0"]
    search = doc["metrics"]["search"]
    if om is None:
        return []
    joint = search["binding_joint"]
    lines = [
        f"**The edge under the PIDGA bound is omega0 = {om:.3f} rad/s** (joint {joint} binds), "
        + ("close to" if abs(om - 7.5) < 0.5 else "not near")
        + " the thesis's 7.5 rad/s.",
        "",
        "- It differs from 7.5 because the thesis only compared its five grid values (1, 4, 7, 7.5, 10): 7.5 is "
        "the largest of them within PIDGA's torques, while this search finds the continuous edge to 1e-3 rad/s.",
    ]
    lines += _start_edge_line(doc)
    ok_75 = all(abs(v) <= p for v, p in zip((22.909, 8.4806, 6.3164), THESIS_PIDGA_PEAK))
    lines.append(
        "- With the thesis's own printed numbers the same holds: its MPC extremes at 7.5 (22.909, -8.4806, -6.3164) "
        f"are {'within' if ok_75 else 'not within'} its PIDGA peaks {list(THESIS_PIDGA_PEAK)} and those at 10 are "
        "not, so on its grid 7.5 is the answer."
    )
    lines.append(
        f"- The bound here is our PID run's peak |tau| {np.round(doc['budget'], 4).tolist()} N m, not the printed "
        f"{list(THESIS_PIDGA_PEAK)}: the thesis's runs are not exact feedback linearization (see the Table 4.1 notes)."
    )
    return lines


def _report(doc: dict[str, Any], table41: list[dict[str, Any]]) -> str:
    cfg = doc["config"]
    search = doc["metrics"]["search"]
    out = [
        "# tune-mpc: MPC natural frequency under the torque bound",
        "",
        f"Experiment: {cfg['reference']} on the {cfg['model']} model, disturbance {cfg['disturbance']}, "
        f"{cfg['horizon']:g} s at dt = {cfg['dt']:g} s; xi = {doc['xi']:g}; torque limit {cfg['torque_limit']:g} N m; "
        f"budget `{cfg['budget']}` = {np.round(doc['budget'], 4).tolist()} N m (peak |tau_i| per joint).",
        "",
        f"Search: **{search['status']}**. {search['message']}.",
        "",
        *(f"Note: {w}." for w in search["warnings"]),
        *([""] if search["warnings"] else []),
    ]
    if doc["omega0"] is not None:
        m = doc["metrics"]
        out += [
            "| omega0 [rad/s] | p [s] | w | alpha | beta |",
            "|---|---|---|---|---|",
            f"| {doc['omega0']:.3f} | {doc['p']:.6g} | {doc['w']:.6g} | {doc['alpha']:.6g} | {doc['beta']:.6g} |",
            "",
            "Step metrics at the chosen omega0 (`arm3dof.metrics.compute_metrics`):",
            "",
            "| joint | rise time [s] | settling time [s] | overshoot [%] | steady-state error [rad] | peak |tau| [N m] |",
            "|---|---|---|---|---|---|",
        ]
        for j, jm in enumerate(m["joints"]):
            pk = max(abs(m["torque"]["min"][j]), abs(m["torque"]["max"][j]))
            out.append(
                f"| {j + 1} | {_fmt(jm['rise_time'])} | {_fmt(jm['settling_time'])} | {_fmt(jm['overshoot'], 3)} | "
                f"{jm['steady_state_error']:.2e} | {pk:.4f} |"
            )
        out += ["", f"IAE = {m['iae']:.4f}; saturated fraction = {m['saturated_fraction']:.4f}.", ""]
    if cfg["budget"] == "pidga":
        out += [*_why_not_7_5(doc), ""]
    elif _start_edge_line(doc):
        out += [*_start_edge_line(doc), ""]
    out += [
        "![peak torque per joint against omega0](peak_torque.png)",
        "",
        "## Sweep (thesis Table 4.1 columns)",
        "",
        "| omega0 | alpha | beta | p [s] | w | tau1 min | tau1 max | tau2 min | tau2 max | tau3 min | tau3 max |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["sweep"]:
        taus = " | ".join(f"{r[k][j]:.4f}" for j in range(3) for k in ("tau_min", "tau_max"))
        out.append(f"| {r['omega0']:g} | {r['alpha']:.4g} | {r['beta']:.4g} | {r['p']:.5f} | {r['w']:.4e} | {taus} |")
    out += [
        "",
        "## Next to the thesis's Table 4.1",
        "",
        "The thesis experiment (step from rest, no disturbance, 5 s, xi = 0.74, the thesis model with its 40 N m "
        "limit), whatever the options above. `where`: `t=0` extremes are tau(0) = M(0) chi(0) + G(0), fixed "
        "exactly by the equations; `t=0+` ones are the right limit tau(0) + Fs sgn(chi(0)) where the Coulomb "
        "term switches on (`exact`); our fixed-step run holds sgn(qd(0)) = 0 over its first step and samples "
        "them one step late.",
        "",
    ]
    out.append(format_table_4_1(table41))
    out += [_table_summary(table41), ""]
    return "\n".join(out)


def _table_summary(table41: Sequence[dict[str, Any]]) -> str:
    def name(e):
        return f"tau{e['joint']} {e['extreme']} at {e['omega0']:g}"

    t0 = [e for e in table41 if e["where"] == "t=0"]
    ok = [e for e in t0 if _sig4(e["computed"], e["printed"])]
    t0p = [e for e in table41 if e["where"] == "t=0+"]
    okp = [e for e in t0p if _sig4(e["exact"], e["printed"])]
    far = [e for e in table41 if e["reason"]]
    text = (
        f"{len(ok)} of the {len(t0)} t = 0 extremes match the printed values to 4 significant digits. "
        f"Of the {len(t0p)} t = 0+ ones, {len(okp)} match with their exact right limit "
        f"({', '.join(map(name, okp)) or 'none'})"
    )
    rest = [e for e in t0p if e not in okp]
    if rest:
        text += f"; the thesis's run goes further for {', '.join(map(name, rest))}"
    return text + f". {len(far)} of the 30 entries are more than 3 % off; each has its reason above."


def _sig4(a: float, b: float) -> bool:
    """a and b agree to 4 significant digits (half a unit in the 4th digit of b)."""
    return abs(a - b) <= 0.5 * 10.0 ** (math.floor(math.log10(abs(b))) - 3) + 1e-12


def _print_human(doc: dict[str, Any]) -> None:
    print(
        f"{'omega0':>7} {'alpha':>8} {'beta':>7} {'p':>8} {'w':>10}   tau1 min/max      tau2 min/max      tau3 min/max"
    )
    for r in doc["sweep"]:
        taus = "  ".join(f"{r['tau_min'][j]:8.4f} {r['tau_max'][j]:8.4f}" for j in range(3))
        print(f"{r['omega0']:7g} {r['alpha']:8.4g} {r['beta']:7.4g} {r['p']:8.5f} {r['w']:10.4e}   {taus}")
    search = doc["metrics"]["search"]
    print(f"budget {np.round(doc['budget'], 4).tolist()} N m; search {search['status']}: {search['message']}")
    for w in search["warnings"]:
        print(f"note: {w}")
    if doc["omega0"] is not None:
        print(
            f"omega0 = {doc['omega0']:.3f} rad/s  p = {doc['p']:.6g} s  w = {doc['w']:.6g}  "
            f"alpha = {doc['alpha']:.6g}  beta = {doc['beta']:.6g}"
        )


def _grid(text: str) -> list[float]:
    out = []
    for part in text.replace(",", " ").split():
        try:
            out.append(positive_float(part))
        except argparse.ArgumentTypeError as exc:
            raise CommandError(f"{PROG}: argument --grid: {exc}") from None
    if not out:
        raise CommandError(f"{PROG}: argument --grid: empty value {text!r}")
    return out


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    p.add_argument("--xi", type=float, default=0.74, help="damping ratio, >= 1/sqrt(2) (default 0.74)")
    p.add_argument("--torque-limit", type=positive_float, default=40.0, help="plant torque limit [N m] (default 40)")
    p.add_argument("--budget", default="limit", help="limit | pidga | FILE (a tune-pid result.json); default limit")
    p.add_argument(
        "--grid",
        nargs="+",
        default=None,
        help=f"omega0 values of the sweep [rad/s] (space or comma separated; default {' '.join(f'{g:g}' for g in DEFAULT_GRID)})",
    )
    p.add_argument("--model", choices=sorted(MODEL_NAMES), default="thesis", help="plant and nominal model")
    p.add_argument("--reference", choices=("step", "ramp", "sine"), default="step")
    p.add_argument("--disturbance", choices=list(DISTURBANCE_NAMES), default="none")
    p.add_argument(
        "--horizon", type=positive_float, default=None, help="simulated time [s] (default: the experiment's)"
    )
    p.add_argument("--dt", type=positive_float, default=1e-3, help="integration step [s] (default 1e-3)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the noise disturbance (default 0)")
    p.add_argument("--out", default="reports/tune-mpc", help="output directory (default reports/tune-mpc)")
    p.add_argument("--json", action="store_true", help="print result.json on stdout instead of the table")
    return p


def _run(argv: list[str] | None) -> int:
    args = _parser().parse_args(argv)
    if not math.isfinite(args.xi) or args.xi < XI_MIN:
        raise CommandError(f"--xi must be >= 1/sqrt(2) = {XI_MIN:.6f} (eq. 4.29), got {args.xi!r}")
    grid = DEFAULT_GRID if args.grid is None else tuple(g for text in args.grid for g in _grid(text))
    gains = None
    if args.budget not in ("limit", "pidga"):
        if not Path(args.budget).is_file():
            raise CommandError(f"--budget must be limit, pidga or a tune-pid result file; {args.budget!r} is none")
        gains = load_pid_gains(args.budget)
        PIDController(**gains)  # validates the gains before any work
    config = TuneConfig(
        xi=args.xi,
        torque_limit=args.torque_limit,
        budget=args.budget,
        model=args.model,
        reference=args.reference,
        disturbance=args.disturbance,
        horizon=args.horizon,
        dt=args.dt,
        seed=args.seed,
        grid=grid,
    )
    config.experiment()  # validates the horizon against the experiment
    out = check_writable_dir(args.out)

    doc = tune_mpc(config, gains)
    table41 = table_4_1_comparison()
    png = _plot(doc)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "peak_torque.png", png)
    atomic_write_text(out / "report.md", _report(doc, table41))
    atomic_write_text(out / "result.json", dumps_json(doc))
    if args.json:
        sys.stdout.write(dumps_json(doc))
    else:
        _print_human(doc)
        print(f"wrote {out / 'result.json'}, {out / 'report.md'}, {out / 'peak_torque.png'}")
    if doc["omega0"] is None:
        msg = doc["metrics"]["search"]["message"]
        print(f"{PROG}: no edge: {msg}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``arm3dof tune-mpc`` (see the module docstring)."""
    return run_command(PROG, lambda: _run(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
