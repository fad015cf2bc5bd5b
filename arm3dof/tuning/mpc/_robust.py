"""Robust tuning of the MPC laws over sampled plants (``arm3dof tune-mpc --plants N``).

PID's robust tuner (``tune-pid --plants``) gives PID freedoms that every feedback-linearizing
law can use; this module gives them to the two MPC laws, with the same GA
(:mod:`arm3dof.tuning._ga`), the same plants for the same ``plant_seed``, the same common
random numbers, penalties and objectives (:class:`arm3dof.tuning._robust.RobustObjective`):

* ``controller="mpc"``, the thesis's analytic law (:class:`~arm3dof.control.MPCController`):
  genes ``omega0`` of each joint, one ``xi`` and the friction fraction. omega0 is **per joint**:
  the joints' torque needs differ (on the thesis step joint 1 reaches the 40 N m limit at
  omega0 of about 10 rad/s while joints 2 and 3 use a fraction of it), so one shared omega0 is
  set by the joint that saturates first and leaves the others slower than the limit allows;
  PID's gains are per joint too. xi stays shared, as the law's horizon relation (eq. 4.29) is
  one per law in the thesis.
* ``controller="cmpc"``, the constrained MPC (:class:`~arm3dof.control.ConstrainedMPC`):
  genes the base-10 logarithms of the position, velocity and move weights of each joint (the
  weights span decades: the defaults are 1, 1e-3 and 1e-7), the observer gain and the
  friction fraction. Scaling all nine weights by one number leaves every plan unchanged, so one
  direction of the search is flat; it is kept so that each weight has its own bounds. The
  horizon and the control period are settings, not genes: the compiled law's memory and
  parameter row sizes depend on the horizon (:func:`arm3dof.control._cmpc_qp.cmpc_state_size`)
  and the driver runs one control period per batch, so a generation of candidates with
  different horizons or periods could not run as one batch.

The friction fraction is :func:`~arm3dof.tuning._robust.nominal_with_friction`, PID's
``friction_fraction``: the nominal model's viscous friction scaled, used by the feedback
linearization and, for cmpc, by the torque constraint's M and h.

The torque limit holds on every tuning plant: spec v1 fails a plant on which a commanded
torque exceeds 40 N m at any sample, so a candidate that saturates on a plant pays ``C0`` for
it, as for a missed final-error bound (the analytic law meets the limit only through its
gains; cmpc's QP keeps its commanded torque within it by construction).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, TypeGuard

import numpy as np

from arm3dof.control import XI_MIN, ConstrainedMPC, MPCController
from arm3dof.control.cmpc import DEFAULT_HORIZON
from arm3dof.control.laws import XI_MAX
from arm3dof.limits import MAX_CONTROL_PERIOD, MAX_GENERATIONS, MAX_MPC_HORIZON, MAX_PLANTS, MAX_POPULATION
from arm3dof.model import ThesisModel
from arm3dof.robust.evaluate import DEFAULT_CHUNK
from arm3dof.robust.plants import DT, SECONDS, SPEC_TEXT, check_spread
from arm3dof.tuning._ga import ProgressCallback, check_workers, ga_record, numba_threads, run_ga
from arm3dof.tuning._robust import RobustObjective, nominal_with_friction

__all__ = [
    "CONTROLLERS",
    "DEFAULT_BOUNDS",
    "ROBUST_OBJECTIVES",
    "RobustMPCConfig",
    "RobustMPCObjective",
    "RobustMPCResult",
    "controller_from_design",
    "design_of",
    "tune_robust",
]

#: the laws ``tune-mpc --controller`` tunes over plants
CONTROLLERS = ("mpc", "cmpc")
#: as ``tune-pid --robust-objective``
ROBUST_OBJECTIVES = ("mean", "cvar", "pass")
#: default bounds of each law's design variables (the log-scale genes take the bounds of the weights)
DEFAULT_BOUNDS: dict[str, dict[str, tuple[float, float]]] = {
    "mpc": {"omega0": (1.0, 30.0), "xi": (XI_MIN, 2.0), "friction_fraction": (0.0, 1.0)},
    "cmpc": {
        "position_weight": (1e-2, 1e2),
        "velocity_weight": (1e-6, 1.0),
        "move_weight": (1e-10, 1e-4),
        "observer_gain": (0.0, 1.0),
        "friction_fraction": (0.0, 1.0),
    },
}
_SEED_MAX = 2**32 - 1
_WEIGHTS = ("position_weight", "velocity_weight", "move_weight")


def _bounds(name: str, value: Any, lowest: float, highest: float, *, open_low: bool = False) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} bounds must be two numbers (lower, upper), got {value!r}") from None
    low_ok = lo > lowest if open_low else lo >= lowest
    if not (math.isfinite(lo) and math.isfinite(hi)) or not low_ok or hi > highest:
        interval = f"{'(' if open_low else '['}{lowest:g}, {highest:g}]"
        raise ValueError(f"{name} bounds must lie in {interval}, got ({lo!r}, {hi!r})")
    if lo > hi:
        raise ValueError(f"{name} bounds: the lower bound {lo!r} is above the upper bound {hi!r}")
    return lo, hi


def _integer(name: str, value: Any, lowest: int, highest: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lowest <= value <= highest:
        raise ValueError(f"{name} must be an integer in [{lowest}, {highest}], got {value!r}")
    return int(value)


#: valid range of each design variable: (lowest, highest, lowest excluded)
_RANGES: dict[str, tuple[float, float, bool]] = {
    "omega0": (0.0, 1e3, True),
    "xi": (XI_MIN, 1e3, False),
    "friction_fraction": (0.0, 1.0, False),
    "position_weight": (0.0, 1e12, True),
    "velocity_weight": (0.0, 1e12, True),
    "move_weight": (0.0, 1e12, True),
    "observer_gain": (0.0, 1.0, False),
}


@dataclass(frozen=True)
class RobustMPCConfig:
    """Everything that determines a robust MPC tuning run (the ``config`` of ``result.json``).

    ``bounds`` maps each design variable of the law to its (lower, upper) bounds (missing ones:
    :data:`DEFAULT_BOUNDS`); a weight's bounds are the weight's, its gene their base-10 logarithm.
    """

    controller: str = "mpc"
    plants: int = 100
    population: int = 40
    generations: int = 50
    seed: int = 0
    plant_seed: int = 1  #: seed of the tuning plants and their noise (common random numbers)
    mass_spread: float = 0.3
    friction_spread: float = 0.5
    robust_objective: str = "mean"
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    horizon_steps: int | None = None  #: cmpc: N control periods (default ConstrainedMPC's 25)
    control_period: float | None = None  #: cmpc: [s] (default ConstrainedMPC's 0.01)

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"unknown controller {self.controller!r}; expected one of {', '.join(CONTROLLERS)}")
        object.__setattr__(self, "plants", _integer("plants", self.plants, 1, MAX_PLANTS))
        object.__setattr__(self, "population", _integer("population", self.population, 2, MAX_POPULATION))
        object.__setattr__(self, "generations", _integer("generations", self.generations, 1, MAX_GENERATIONS))
        object.__setattr__(self, "seed", _integer("seed", self.seed, 0, _SEED_MAX))
        object.__setattr__(self, "plant_seed", _integer("plant_seed", self.plant_seed, 0, _SEED_MAX))
        object.__setattr__(self, "mass_spread", check_spread("mass_spread", self.mass_spread))
        object.__setattr__(self, "friction_spread", check_spread("friction_spread", self.friction_spread))
        if self.robust_objective not in ROBUST_OBJECTIVES:
            raise ValueError(
                f"unknown robust objective {self.robust_objective!r}; expected one of {', '.join(ROBUST_OBJECTIVES)}"
            )
        defaults = DEFAULT_BOUNDS[self.controller]
        given = dict(self.bounds)
        wrong = sorted(set(given) - set(defaults))
        if wrong:
            raise ValueError(
                f"{wrong[0]} bounds apply to "
                f"{' '.join(c for c in CONTROLLERS if wrong[0] in DEFAULT_BOUNDS[c]) or 'no controller'}, "
                f"not --controller {self.controller}"
            )
        bounds = {}
        for name, default in defaults.items():
            lowest, highest, open_low = _RANGES[name]
            bounds[name] = _bounds(name.replace("_", " "), given.get(name, default), lowest, highest, open_low=open_low)
        object.__setattr__(self, "bounds", bounds)
        if self.controller == "mpc":
            if self.horizon_steps is not None or self.control_period is not None:
                raise ValueError("horizon steps and control period apply to --controller cmpc, not mpc")
            return
        steps = DEFAULT_HORIZON if self.horizon_steps is None else self.horizon_steps
        object.__setattr__(self, "horizon_steps", _integer("horizon_steps", steps, 1, MAX_MPC_HORIZON))
        period = 0.01 if self.control_period is None else self.control_period
        try:
            period = float(period)
        except (TypeError, ValueError):
            raise ValueError(f"control_period must be a number, got {period!r}") from None
        n_sub = round(period / DT) if math.isfinite(period) else 0
        if not 0 < period <= MAX_CONTROL_PERIOD or n_sub < 1 or abs(n_sub * DT - period) > 1e-9 * period:
            raise ValueError(
                f"control_period must be a whole number of the plants' {DT:g} s steps in (0, "
                f"{MAX_CONTROL_PERIOD:g}] s, got {self.control_period!r}"
            )
        object.__setattr__(self, "control_period", period)

    @property
    def genes(self) -> list[str]:
        """The genes' names, in order."""
        if self.controller == "mpc":
            return ["omega0_1", "omega0_2", "omega0_3", "xi", "friction_fraction"]
        logs = [f"log10_{w}_{j}" for w in _WEIGHTS for j in (1, 2, 3)]
        return [*logs, "observer_gain", "friction_fraction"]

    @property
    def n_genes(self) -> int:
        return len(self.genes)

    def _gene_bounds(self, k: int) -> np.ndarray:
        b = self.bounds
        if self.controller == "mpc":
            out = [b["omega0"][k]] * 3 + [b["xi"][k], b["friction_fraction"][k]]
        else:
            out = [math.log10(b[w][k]) for w in _WEIGHTS for _ in range(3)]
            out += [b["observer_gain"][k], b["friction_fraction"][k]]
        return np.asarray(out, dtype=np.float64)

    @property
    def lower(self) -> np.ndarray:
        return self._gene_bounds(0)

    @property
    def upper(self) -> np.ndarray:
        return self._gene_bounds(1)

    @property
    def mutation_probability(self) -> float:
        """1 / genes, PID's 1/9 for its nine gains."""
        return 1.0 / self.n_genes

    def to_dict(self) -> dict[str, Any]:
        """Return the settings, the genes and the GA's operators, for ``result.json``."""
        doc: dict[str, Any] = {
            "controller": self.controller,
            "plants": self.plants,
            "population": self.population,
            "generations": self.generations,
            "seed": self.seed,
            "plant_seed": self.plant_seed,
            "mass_spread": self.mass_spread,
            "friction_spread": self.friction_spread,
            "robust_objective": self.robust_objective,
            "bounds": {k: list(v) for k, v in self.bounds.items()},
            "genes": self.genes,
            "ga": ga_record(self.population, self.mutation_probability),
            "experiment": f"spec v1: the disturbed {SECONDS:g} s thesis step, RK4 at {DT:g} s",
            "spec": SPEC_TEXT,
            "cost": {
                "per_plant": "min(IAE, C0) + C0 if the plant misses spec v1 (a saturating plant misses it)",
                "C0": "IAE of q = q0 over the horizon",
            },
            "common_random_numbers": True,
        }
        if self.controller == "cmpc":
            doc["horizon_steps"] = self.horizon_steps
            doc["control_period"] = self.control_period
        return doc


def design_of(config: RobustMPCConfig, genes: Any) -> dict[str, Any]:
    """Return the ``design`` of ``result.json`` for one gene vector (what :func:`controller_from_design` reads)."""
    g = [float(v) for v in np.asarray(genes, dtype=np.float64).reshape(-1)]
    if config.controller == "mpc":
        return {"omega0": g[0:3], "xi": g[3], "friction_fraction": g[4]}
    design: dict[str, Any] = {w: [10.0 ** g[3 * i + j] for j in range(3)] for i, w in enumerate(_WEIGHTS)}
    design.update(
        observer_gain=g[9],
        friction_fraction=g[10],
        horizon=config.horizon_steps,
        control_period=config.control_period,
    )
    return design


def build_controller(controller: str, design: dict[str, Any], nominal=None):
    """Build the controller of a checked ``design``: the law with the friction-scaled nominal model."""
    model = nominal_with_friction(ThesisModel() if nominal is None else nominal, design["friction_fraction"])
    if controller == "mpc":
        return MPCController(tuple(design["omega0"]), design["xi"], model=model)
    return ConstrainedMPC(
        design["horizon"],
        design["control_period"],
        model=model,
        position_weight=design["position_weight"],
        velocity_weight=design["velocity_weight"],
        move_weight=design["move_weight"],
        observer_gain=design["observer_gain"],
    )


# --------------------------------------------------------------------------- the design document


def _json_number(value: object) -> TypeGuard[float]:
    """Whether ``value`` is a finite JSON number (an int or a float, not a bool)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def controller_from_design(doc: dict, *, source: str = "design document") -> MPCController | ConstrainedMPC:
    """Build the controller of a robust ``tune-mpc`` result (its ``result.json`` as a dict).

    Reads ``controller`` (``"mpc"`` or ``"cmpc"``) and ``design``: for mpc ``omega0`` (three
    positive numbers, one per joint), ``xi`` (>= 1/sqrt(2)) and ``friction_fraction`` in [0, 1];
    for cmpc ``position_weight``, ``velocity_weight``, ``move_weight`` (three positive numbers
    each), ``observer_gain`` in [0, 1], ``friction_fraction`` in [0, 1], ``horizon`` (control
    periods) and ``control_period`` [s]. Numbers must be JSON numbers (not text, not ``true``),
    finite and in range. Returns the :class:`~arm3dof.control.MPCController` or
    :class:`~arm3dof.control.ConstrainedMPC` whose nominal model is the thesis's with its viscous
    friction scaled by ``friction_fraction``.

    Raises
    ------
    ValueError
        Naming ``source`` (the file) and the key that is missing, of the wrong type or out of range.
    """
    where = f"design file {source!r}"
    if not isinstance(doc, dict):
        raise ValueError(f"{where} must hold a JSON object, got {type(doc).__name__}")
    kind = doc.get("controller")
    if kind not in CONTROLLERS:
        raise ValueError(f"{where}: controller must be one of {', '.join(CONTROLLERS)}, got {kind!r}")
    design = doc.get("design")
    if not isinstance(design, dict):
        raise ValueError(f"{where}: 'design' must be an object, got {design!r}")

    def number(key: str) -> float:
        lowest, highest, open_low = _RANGES[key]
        value = design.get(key)
        if not (_json_number(value) and (value > lowest if open_low else value >= lowest) and not value > highest):
            interval = f"{'(' if open_low else '['}{lowest:g}, {highest:g}]"
            raise ValueError(f"{where}: design.{key} must be a number in {interval}, got {value!r}")
        return float(value)

    def three(key: str) -> list[float]:
        lowest, highest, _ = _RANGES[key]
        value = design.get(key)
        if not (
            isinstance(value, list)
            and len(value) == 3
            and all(_json_number(v) and lowest < v <= highest for v in value)
        ):
            raise ValueError(
                f"{where}: design.{key} takes three numbers (one per joint) in ({lowest:g}, {highest:g}], got {value!r}"
            )
        return [float(v) for v in value]

    checked: dict[str, Any] = {"friction_fraction": number("friction_fraction")}
    if kind == "mpc":
        checked.update(omega0=three("omega0"), xi=number("xi"))
        if checked["xi"] > XI_MAX:
            raise ValueError(f"{where}: design.xi must be at most {XI_MAX:g}, got {checked['xi']!r}")
    else:
        checked.update({w: three(w) for w in _WEIGHTS}, observer_gain=number("observer_gain"))
        steps = design.get("horizon")
        if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_MPC_HORIZON:
            raise ValueError(f"{where}: design.horizon must be an integer in [1, {MAX_MPC_HORIZON}], got {steps!r}")
        period = design.get("control_period")
        if not _json_number(period) or not 0 < period <= MAX_CONTROL_PERIOD:
            raise ValueError(
                f"{where}: design.control_period must be a number in (0, {MAX_CONTROL_PERIOD:g}] s, got {period!r}"
            )
        checked.update(horizon=steps, control_period=float(period))
    try:
        return build_controller(kind, checked)
    except ValueError as exc:  # pragma: no cover - every range is checked above
        raise ValueError(f"{where}: {exc}") from None


# --------------------------------------------------------------------------- the objective and the GA


class RobustMPCObjective(RobustObjective):
    """genes (C, n_genes) -> cost (C,) of MPC or cmpc designs over the configuration's plants."""

    def __init__(self, config: RobustMPCConfig, executor: Any = None, chunk_size: int = DEFAULT_CHUNK) -> None:
        super().__init__(config, executor=executor, chunk_size=chunk_size)

    def controllers(self, genes: np.ndarray) -> list:
        genes = np.asarray(genes, dtype=np.float64).reshape(-1, self.config.n_genes)
        return [build_controller(self.config.controller, design_of(self.config, g), self.model) for g in genes]


@dataclass
class RobustMPCResult:
    """Outcome of :func:`tune_robust` (costs: lower is better)."""

    config: RobustMPCConfig
    design: dict[str, Any]  #: the best candidate's design (:func:`design_of`)
    fitness: float  #: its cost
    history_best: list[float]
    history_mean: list[float]
    simulations: int  #: closed-loop simulations of the GA (cached elite fitnesses not counted)
    ga_seconds: float
    warmup_seconds: float  #: loading (or compiling) the law's kernel before the GA
    robust: dict[str, Any]  #: the best design's outcome on the tuning plants
    threads: int = 1
    backend: dict[str, Any] | None = None


def tune_robust(
    config: RobustMPCConfig,
    *,
    progress: ProgressCallback | None = None,
    workers: int | None = None,
    executor: Any = None,
) -> RobustMPCResult:
    """Tune the law of ``config`` over its plants with the shared GA (see the module documentation).

    Parameters
    ----------
    config
        The run's settings.
    progress
        ``progress(generation, best, mean, elapsed)`` after each generation.
    workers
        numba threads of the local executor (None: all); the result does not depend on it.
    executor
        Where the chunks run (:mod:`arm3dof.distributed`; default local); the result does not depend on it.
    """
    n_threads = check_workers(workers)
    objective = RobustMPCObjective(config, executor=executor)
    with numba_threads(n_threads) as threads:
        t_warm = time.perf_counter()  # load (or compile) the law's kernel outside the GA's timing
        objective.outcomes_of(objective.controllers(config.lower[None]))
        objective.simulations = 0
        warmup = time.perf_counter() - t_warm
        run = run_ga(config, objective, progress=progress, mutation_probability=config.mutation_probability)
        sims = objective.simulations
        robust = objective.summary(run.genes)
    return RobustMPCResult(
        config=config,
        design=design_of(config, run.genes),
        fitness=run.fitness,
        history_best=run.history_best,
        history_mean=run.history_mean,
        simulations=sims,
        ga_seconds=run.seconds,
        warmup_seconds=warmup,
        robust=robust,
        threads=threads,
        backend=executor.describe() if executor is not None and hasattr(executor, "describe") else None,
    )
