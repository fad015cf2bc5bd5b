"""Settings of a PID tuning run (the thesis's PIDGA, section 4.4 and Appendix B), validated once.

:class:`TunePIDConfig` is the frozen record of everything that determines a run: the GA's
population, generations and seed, the bounds of the nine genes (Kp1..3, Ki1..3, Kd1..3;
the thesis's are Kp in [0, 60], Ki in [0, 3], Kd in [0, 15]), the experiment (model,
reference, disturbance, horizon, dt) and the cost (objective, constraints and how a
violation is handled). It checks every value when it is built, so a bad setting fails
before anything is simulated, and :meth:`TunePIDConfig.to_dict` is the ``config`` of
``result.json``, with the GA operators and cost rules spelled out.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from arm3dof.experiments import default_seconds
from arm3dof.limits import MAX_GENERATIONS, MAX_PLANTS, MAX_POPULATION, check_steps
from arm3dof.model.disturbance import DISTURBANCE_NAMES, make_disturbance
from arm3dof.model.dynamics import MODEL_NAMES, make_model
from arm3dof.model.reference import REFERENCE_NAMES
from arm3dof.robust.plants import SECONDS, check_spread
from arm3dof.simulation import check_dt
from arm3dof.tuning._ga import GA_SETTINGS, elitism, ga_record, parents_mating

__all__ = [
    "CONSTRAINT_MODES",
    "DIVERGED_FACTOR",
    "GA_SETTINGS",
    "OBJECTIVES",
    "REJECTED_FACTOR",
    "ROBUST_OBJECTIVES",
    "THESIS_BOUNDS",
    "TunePIDConfig",
]

#: Thesis Appendix B: LB = 0, UB = (60, 60, 60, 3, 3, 3, 15, 15, 15).
THESIS_BOUNDS = {"kp": (0.0, 60.0), "ki": (0.0, 3.0), "kd": (0.0, 15.0)}
OBJECTIVES = ("iae", "ise", "itae")
CONSTRAINT_MODES = ("penalize", "reject")
#: scores of a candidate over N plants (``tune-pid --robust-objective``, see :mod:`arm3dof.tuning.pid._objective`)
ROBUST_OBJECTIVES = ("mean", "cvar", "pass")
#: the fields that only a robust or extended-design run sets; left out of ``config`` otherwise,
#: so that a nominal run's result.json is what it has always been
_ROBUST_FIELDS = (
    "plants",
    "plant_seed",
    "mass_spread",
    "friction_spread",
    "robust_objective",
    "friction_bounds",
    "clamp_bounds",
)
#: cost of a diverged / non-finite run, in units of C0 (the cost of not moving at all)
DIVERGED_FACTOR = 100.0
#: base cost of a rejected (constraint-violating) run, in units of C0
REJECTED_FACTOR = 10.0

#: GA settings (:mod:`arm3dof.tuning._ga`, shared by every tuner): tournament selection, SBX
#: crossover and polynomial mutation, the translation of MATLAB ``ga``'s defaults.

_SEED_MAX = 2**32 - 1  # numpy RandomState, which pygad seeds, takes 32-bit seeds


def _bounds(name: str, value) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} bounds must be two numbers (lower, upper), got {value!r}") from None
    for v in (lo, hi):
        if not math.isfinite(v):
            raise ValueError(f"{name} bounds must be finite, got ({lo!r}, {hi!r})")
        if v < 0:
            raise ValueError(f"{name} bounds must be non-negative (gains are >= 0), got ({lo!r}, {hi!r})")
    if lo > hi:
        raise ValueError(f"{name} lower bound {lo!r} is above its upper bound {hi!r}")
    return lo, hi


def _choice(name: str, value: str, choices: tuple[str, ...] | dict[str, Any]) -> str:
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; expected one of {', '.join(choices)}")
    return value


def _optional_positive(name: str, value, *, allow_zero: bool = False) -> float | None:
    if value is None:
        return None
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{name} must be a {kind} finite number, got {value!r}")
    return value


@dataclass(frozen=True)
class TunePIDConfig:
    """Everything that determines a tuning run (the ``config`` of ``result.json``).

    Defaults reproduce the thesis: population 40, 50 generations, the thesis's bounds, the
    thesis model under feedback linearization + PID (plant and nominal model the same),
    the step (0, 0, 0) -> (pi/2, -pi/6, -pi/4) rad, IAE over 5 s with fixed-step RK4 at
    1 ms, no constraints, seed 0.
    """

    population: int = 40
    generations: int = 50
    seed: int = 0
    kp_bounds: tuple[float, float] = THESIS_BOUNDS["kp"]
    ki_bounds: tuple[float, float] = THESIS_BOUNDS["ki"]
    kd_bounds: tuple[float, float] = THESIS_BOUNDS["kd"]
    #: [s] simulated horizon; None: 5 s for the step, 10 s for ramp, sine or a disturbance
    horizon: float | None = None
    dt: float = 1e-3  #: [s] RK4 step (and sample step of the IAE)
    model: str = "thesis"
    reference: str = "step"
    disturbance: str = "none"
    objective: str = "iae"
    #: [N m] reject/penalise candidates whose applied torque exceeds this (<= plant limit)
    torque_limit: float | None = None
    max_overshoot: float | None = None  #: [%] of the step, per joint (step reference only)
    max_settling: float | None = None  #: [s] 2 % settling time, per joint (step reference only)
    constraint: str = "penalize"  #: how a violated constraint is handled: penalize | reject
    penalty_weight: float = 10.0  #: weight of the normalised violation, in units of C0
    noise_seed: int | None = None  #: seed of the one noise realisation; None: ``seed``
    #: robust tuning: score every candidate over this many sampled plants (None: the one nominal plant)
    plants: int | None = None
    plant_seed: int = 1  #: seed of the tuning plants and their noise (common random numbers)
    mass_spread: float = 0.3  #: s_m of the plant distribution (:mod:`arm3dof.robust.plants`)
    friction_spread: float = 0.5  #: s_f of the plant distribution
    robust_objective: str = "mean"  #: mean | cvar | pass (see :mod:`arm3dof.tuning.pid._objective`)
    #: gene: fraction of the nominal viscous friction the linearization cancels, in these bounds (None: 1)
    friction_bounds: tuple[float, float] | None = None
    #: gene: integrator clamp |int e| <= limit [rad s], in these bounds (None: no clamp)
    clamp_bounds: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name, lowest, highest in (("population", 2, MAX_POPULATION), ("generations", 1, MAX_GENERATIONS)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lowest:
                raise ValueError(f"{name} must be an integer >= {lowest}, got {value!r}")
            if value > highest:
                raise ValueError(
                    f"{name} must be at most {highest} (each individual of each generation is one simulation), "
                    f"got {value!r}"
                )
            object.__setattr__(self, name, int(value))
        if self.noise_seed is None:
            object.__setattr__(self, "noise_seed", self.seed)
        for name in ("seed", "noise_seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ValueError(f"{name} must be an integer, got {value!r}")
            if not 0 <= value <= _SEED_MAX:
                raise ValueError(f"{name} must be in [0, 2**32 - 1], got {value!r}")
            object.__setattr__(self, name, int(value))
        for gain in ("kp", "ki", "kd"):
            object.__setattr__(self, f"{gain}_bounds", _bounds(gain, getattr(self, f"{gain}_bounds")))
        _choice("model", self.model, MODEL_NAMES)
        _choice("reference", self.reference, REFERENCE_NAMES)
        _choice("disturbance", self.disturbance, DISTURBANCE_NAMES)
        _choice("objective", self.objective, OBJECTIVES)
        _choice("constraint mode", self.constraint, CONSTRAINT_MODES)
        object.__setattr__(self, "dt", check_dt(self.dt))
        if self.horizon is None and self.plants is not None:
            object.__setattr__(self, "horizon", 10.0)  # spec v1 reads e(10 s)
        elif self.horizon is None:
            object.__setattr__(self, "horizon", float(default_seconds(self.reference, self.disturbance)))
        horizon = _optional_positive("horizon", self.horizon)
        assert horizon is not None  # set just above
        if horizon < self.dt:
            raise ValueError(f"horizon ({horizon!r} s) must be at least one step of dt ({self.dt!r} s)")
        check_steps(horizon, self.dt, seconds_name="horizon")  # before any reference table is built
        object.__setattr__(self, "horizon", horizon)
        limit = _optional_positive("torque_limit", self.torque_limit)
        plant_limit = make_model(self.model).params.torque_limit
        if limit is not None and limit > plant_limit:
            raise ValueError(
                f"torque_limit {limit!r} N m is above the plant's saturation {plant_limit:g} N m, "
                "where the applied torque is clipped anyway"
            )
        object.__setattr__(self, "torque_limit", limit)
        object.__setattr__(
            self, "max_overshoot", _optional_positive("max_overshoot", self.max_overshoot, allow_zero=True)
        )
        object.__setattr__(self, "max_settling", _optional_positive("max_settling", self.max_settling))
        if self.reference != "step" and (self.max_overshoot is not None or self.max_settling is not None):
            raise ValueError(f"overshoot and settling-time bounds need the step reference, not {self.reference!r}")
        weight = _optional_positive("penalty_weight", self.penalty_weight)
        object.__setattr__(self, "penalty_weight", weight)
        self._check_design()

    def _check_design(self) -> None:
        if self.friction_bounds is not None:
            lo, hi = _bounds("friction fraction", self.friction_bounds)
            if hi > 1.0:
                raise ValueError(f"friction fraction bounds must lie in [0, 1], got ({lo!r}, {hi!r})")
            object.__setattr__(self, "friction_bounds", (lo, hi))
        if self.clamp_bounds is not None:
            lo, hi = _bounds("integrator clamp", self.clamp_bounds)
            if lo <= 0:
                raise ValueError(f"integrator clamp bounds must be positive [rad s], got ({lo!r}, {hi!r})")
            object.__setattr__(self, "clamp_bounds", (lo, hi))
        object.__setattr__(self, "mass_spread", check_spread("mass_spread", self.mass_spread))
        object.__setattr__(self, "friction_spread", check_spread("friction_spread", self.friction_spread))
        _choice("robust objective", self.robust_objective, ROBUST_OBJECTIVES)
        value = self.plant_seed
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value <= _SEED_MAX:
            raise ValueError(f"plant_seed must be an integer in [0, 2**32 - 1], got {value!r}")
        object.__setattr__(self, "plant_seed", int(value))
        if self.plants is None:
            return
        n = self.plants
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"plants must be a positive integer, got {n!r}")
        if n > MAX_PLANTS:
            raise ValueError(f"plants must be at most {MAX_PLANTS}, got {n!r}")
        object.__setattr__(self, "plants", int(n))
        # The plants' experiment is spec v1's: the disturbed 10 s step on the thesis model.
        if self.model != "thesis" or self.reference != "step" or self.disturbance != "none":
            raise ValueError(
                "plants: robust tuning runs spec v1's experiment (thesis model, step, the plants' own "
                f"pulse and noise), not model {self.model!r}, reference {self.reference!r}, "
                f"disturbance {self.disturbance!r}"
            )
        if self.objective != "iae" or self.has_constraints:
            raise ValueError("plants: robust tuning scores the IAE and spec v1; drop --objective and the constraints")
        if self.horizon != SECONDS:
            raise ValueError(f"plants: the horizon is spec v1's {SECONDS:g} s, got {self.horizon!r}")
        if self.dt != 1e-3:
            raise ValueError(f"plants: dt is the plants' 1 ms disturbance step, got {self.dt!r}")

    @property
    def robust(self) -> bool:
        """Scored over sampled plants (``plants`` set)."""
        return self.plants is not None

    @property
    def design_genes(self) -> tuple[str, ...]:
        """The genes after the nine gains: ``friction_fraction`` and/or ``integrator_limit``."""
        return tuple(
            name
            for name, bounds in (("friction_fraction", self.friction_bounds), ("integrator_limit", self.clamp_bounds))
            if bounds is not None
        )

    @property
    def n_genes(self) -> int:
        return 9 + len(self.design_genes)

    def _extra(self, k: int) -> list[float]:
        bounds = {"friction_fraction": self.friction_bounds, "integrator_limit": self.clamp_bounds}
        return [bounds[name][k] for name in self.design_genes]  # type: ignore[index]

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of the genes (Kp1..3, Ki1..3, Kd1..3, then the design genes)."""
        gains = np.repeat([self.kp_bounds[0], self.ki_bounds[0], self.kd_bounds[0]], 3)
        return np.concatenate([gains, self._extra(0)]).astype(np.float64)

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of the genes."""
        gains = np.repeat([self.kp_bounds[1], self.ki_bounds[1], self.kd_bounds[1]], 3)
        return np.concatenate([gains, self._extra(1)]).astype(np.float64)

    @property
    def has_constraints(self) -> bool:
        return any(v is not None for v in (self.torque_limit, self.max_overshoot, self.max_settling))

    @property
    def elitism(self) -> int:
        """MATLAB ``ga``'s default elite count, ceil(0.05 N), at least 1 and below N."""
        return elitism(self.population)

    @property
    def parents_mating(self) -> int:
        return parents_mating(self.population)

    def to_dict(self) -> dict[str, Any]:
        """Return the settings, plus the GA operators, for ``result.json``."""
        doc = asdict(self)
        if not self.robust and not self.design_genes:
            for name in _ROBUST_FIELDS:
                del doc[name]
        doc.update(
            genes=["kp1", "kp2", "kp3", "ki1", "ki2", "ki3", "kd1", "kd2", "kd3", *self.design_genes],
            ga=ga_record(self.population),
            cost={
                "diverged": f"{DIVERGED_FACTOR:g} * C0",
                "rejected": f"{REJECTED_FACTOR:g} * C0 + C0 * violation",
                "penalized": "objective + penalty_weight * C0 * violation",
                "C0": "objective of q = q0 over the horizon",
            },
            common_random_numbers=make_disturbance(self.disturbance).is_random or self.robust,
        )
        return doc
