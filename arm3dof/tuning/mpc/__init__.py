"""The MPC law's natural frequency omega0 under a torque bound (the search behind ``arm3dof tune-mpc``).

The thesis picked omega0 by hand from five values (Table 4.1, xi = 0.74): the torque each
joint needs over the step response grows with omega0, and it took 7.5 rad/s, "bounded by
PIDGA output", although the 40 N m limit alone allows about 10 rad/s. :func:`tune` does
that search properly:

1. the sweep: every omega0 of ``--grid`` runs the experiment (one
   :func:`arm3dof.simulate_batch` call) and gives the thesis's Table 4.1 columns
   (omega0, alpha, beta, p, w, per-joint min and max of the applied torque);
2. the bound: the torque limit (``--budget limit``), or the peak |tau_i| of the thesis's
   Table 5.1 PID gains on the same experiment (``pidga``), or of a ``tune-pid`` result
   (``FILE``);
3. the edge: the largest omega0 whose peak |tau_i| stays within the bound on every joint
   (and whose commanded torque never saturates), found by a bracketing search on a
   lattice of 1e-3 rad/s, each round's probes run as one batch
   (:func:`find_edge`).

The search trusts the bracket only if the binding ratio g(omega0) = max_i peak_i / bound_i
is non-decreasing over every probe inside it; otherwise it reports the decrease and
returns no edge, since a dip between probes could hide another crossing.

The law itself (eqs. 4.17-4.30) has no online constraint handling: the bound is met only
through the choice of omega0, which is what this search makes.

:func:`tune` returns a :class:`TuneMPCResult`; :func:`report` makes its files from it
(``report.md`` and ``peak_torque.png``, from ``_report``, and ``result.json``);
:func:`table_4_1_comparison` and :func:`format_table_4_1`
(``_table41``) give the side-by-side reproduction of Table 4.1.

Robust tuning (``tune-mpc --plants N``, ``_robust`` and ``_robust_report``): the analytic law's
omega0 per joint, xi and friction fraction, or the constrained MPC's weights, observer gain and
friction fraction (``--controller cmpc``), searched by the GA of ``tune-pid`` over sampled
plants, scored as ``tune-pid --plants`` scores: :class:`RobustMPCConfig`, :func:`tune_robust`,
:func:`robust_files`; :func:`controller_from_design` reads the result back.
"""

from __future__ import annotations

import math
import platform
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from arm3dof import __version__
from arm3dof.control import THESIS_PID_GAINS, XI_MIN, MPCController, PIDController, mpc_parameters
from arm3dof.control.base import load_pid_gains
from arm3dof.control.laws import PIDGains
from arm3dof.experiments import experiment_kwargs, run_experiment
from arm3dof.metrics import compute_metrics
from arm3dof.model.disturbance import DISTURBANCE_NAMES
from arm3dof.model.dynamics import MODEL_NAMES, ArmModel, make_model
from arm3dof.model.params import ArmParams
from arm3dof.simulation import simulate_batch
from arm3dof.tuning.mpc._edge import PROBES_PER_ROUND, TOLERANCE, EdgeSearch, find_edge
from arm3dof.tuning.mpc._report import online_constraint_comparison, report_files
from arm3dof.tuning.mpc._robust import (
    CONTROLLERS,
    DEFAULT_BOUNDS,
    RobustMPCConfig,
    RobustMPCObjective,
    RobustMPCResult,
    controller_from_design,
    design_of,
    tune_robust,
)
from arm3dof.tuning.mpc._robust_report import ROBUST_OUTPUT_FILES, robust_files
from arm3dof.tuning.mpc._table41 import TABLE_4_1, format_table_4_1, table_4_1_comparison

__all__ = [
    "CONTROLLERS",
    "DEFAULT_BOUNDS",
    "DEFAULT_GRID",
    "OUTPUT_FILES",
    "ROBUST_OUTPUT_FILES",
    "TABLE_4_1",
    "TOLERANCE",
    "EdgeSearch",
    "RobustMPCConfig",
    "RobustMPCObjective",
    "RobustMPCResult",
    "Sweep",
    "TuneConfig",
    "TuneMPCResult",
    "controller_from_design",
    "design_of",
    "find_edge",
    "format_table_4_1",
    "pid_budget",
    "report",
    "robust_files",
    "run_sweep",
    "table_4_1_comparison",
    "tune",
    "tune_robust",
]

#: [rad/s] default sweep; contains the thesis's five Table 4.1 values
DEFAULT_GRID = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 7.5, 8.0, 9.0, 10.0, 11.0, 12.0)
#: the files of a run, in the order they are written (result.json last)
OUTPUT_FILES = ("peak_torque.png", "report.md", "result.json")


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
        if self.budget == "limit":
            return None
        gains = THESIS_PID_GAINS if self.budget == "pidga" else load_pid_gains(self.budget)
        return {"kp": list(gains["kp"]), "ki": list(gains["ki"]), "kd": list(gains["kd"])}

    def plant(self) -> ArmModel:
        """Return the plant the search runs on: ``model`` with this ``torque_limit``."""
        return make_model(self.model, ArmParams().replace(torque_limit=self.torque_limit))

    def experiment(self) -> dict[str, Any]:
        """Return ``reference``, ``disturbance``, ``seconds`` for :func:`arm3dof.simulate_batch`."""
        return experiment_kwargs(self.reference, disturbance=self.disturbance, seconds=self.horizon)

    def as_dict(self) -> dict[str, Any]:
        """Return the settings for ``result.json``'s ``config`` (the horizon resolved, the budget's gains)."""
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
        """Largest |tau_i| over the run, (N, 3); inf for a diverged run."""
        peak = np.maximum(np.abs(self.tau_min), np.abs(self.tau_max))
        return np.where(self.diverged[:, None] | ~np.isfinite(peak), np.inf, peak)

    def rows(self, xi: float) -> list[dict[str, Any]]:
        """Return the ``sweep`` entries of ``result.json`` (thesis Table 4.1 columns)."""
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


def pid_budget(config: TuneConfig, gains: PIDGains | None = None) -> np.ndarray:
    """Peak |tau_i| (3,) of PID (default: thesis Table 5.1 gains) on the same experiment."""
    ctrl = PIDController() if gains is None else PIDController(**gains)
    kw = config.experiment()
    batch = simulate_batch([ctrl], plant=config.plant(), dt=config.dt, seeds=_seeds(config, kw), **kw)
    if batch.diverged[0]:
        raise ValueError("the PID run that sets the torque budget diverged")
    return batch.tau_peak_abs[0].copy()


# --------------------------------------------------------------------------- the search


@dataclass(frozen=True)
class TuneMPCResult:
    """Outcome of :func:`tune`: the bound, the sweep, the edge and the law's metrics there."""

    config: TuneConfig
    budget: np.ndarray  #: (3,) [N m] the bound on peak |tau_i|
    sweep: Sweep  #: the ``config.grid`` runs (thesis Table 4.1 columns)
    search: EdgeSearch  #: the edge search; ``search.omega0`` is the edge (None: none found)
    #: :func:`arm3dof.metrics.compute_metrics` of the law at the edge ({} without an edge)
    metrics: dict[str, Any]
    #: the analytic law at its edge against ``ConstrainedMPC`` (thesis step only, else None)
    online_constraint: dict[str, Any] | None
    versions: dict[str, str]  #: of Python and of the packages that decide the numbers

    @property
    def omega0(self) -> float | None:
        """[rad/s] the edge, or None where the search found none."""
        return self.search.omega0

    def to_dict(self) -> dict[str, Any]:
        """Return the ``result.json`` document."""
        doc: dict[str, Any] = {"omega0": self.omega0, "xi": self.config.xi, "budget": self.budget.tolist()}
        if self.omega0 is not None:
            par = mpc_parameters(self.omega0, self.config.xi)
            doc.update(p=par.p, w=par.w, alpha=par.alpha, beta=par.beta)
        else:
            doc.update(p=None, w=None, alpha=None, beta=None)
        doc["sweep"] = self.sweep.rows(self.config.xi)
        doc["metrics"] = {**self.metrics, "search": self.search.as_dict()}
        doc["config"] = self.config.as_dict()
        doc["versions"] = self.versions
        if self.online_constraint is not None:
            doc["online_constraint"] = self.online_constraint
        return doc


def tune(config: TuneConfig, gains: PIDGains | None = None) -> TuneMPCResult:
    """Sweep, bound and edge search (see the module documentation).

    Parameters
    ----------
    config
        The run's settings.
    gains
        PID gains of a ``--budget FILE`` (ignored for ``limit`` and ``pidga``; default: read
        from the file).

    Returns
    -------
    TuneMPCResult
        On the thesis's step experiment it also holds the online-constraint comparison.
    """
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
    metrics: dict[str, Any] = {}
    online = None
    if search.omega0 is not None:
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
        if config.reference == "step" and config.disturbance == "none" and config.model == "thesis":
            online = online_constraint_comparison(search.omega0, config.xi, config.torque_limit)
    return TuneMPCResult(config, budget, sweep, search, metrics, online, _versions())


def report(result: TuneMPCResult) -> dict[str, bytes]:
    """Render the files of :data:`OUTPUT_FILES`, as bytes by name.

    ``peak_torque.png``, ``report.md`` (with the Table 4.1 comparison of
    :func:`table_4_1_comparison`) and ``result.json`` (:meth:`TuneMPCResult.to_dict`).
    """
    return report_files(result.to_dict(), table_4_1_comparison())


def _versions() -> dict[str, str]:
    import matplotlib
    import numba
    import scipy

    return {
        "arm3dof": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "matplotlib": matplotlib.__version__,
    }
