"""Genetic-algorithm PID tuning (the thesis's PIDGA, section 4.4 and Appendix B) with pygad.

The thesis ran MATLAB ``ga`` over Simulink: nine genes ``x = (Kp1, Kp2, Kp3, Ki1, Ki2, Ki3,
Kd1, Kd2, Kd3)``, population 40, 50 generations, bounds Kp in [0, 60], Ki in [0, 3],
Kd in [0, 15], fitness the IAE of the step response (eq. 4.31). Here each generation's
population is one call of :func:`arm3dof.simulate_batch` (pygad's ``fitness_batch_size``),
so the default run (40 + 50 x 38 closed-loop simulations of 5 s) takes seconds, where
pygad's own work is about 2 ms per generation.

Fitness and cost
----------------
pygad *maximises*; the GA is given ``fitness = -cost`` (negative IAE by default), and
everything reported (``fitness``, ``history``) is the **cost**, the number MATLAB's ``ga``
minimised. The cost of a candidate is

* its objective (IAE, ISE or ITAE of the run, trapezoid rule as the kernel's metrics), or
* ``DIVERGED_FACTOR * C0`` when the simulation diverged or returned a non-finite value
  (explicit and finite, never NaN), where ``C0`` is the objective of an arm that does not
  move at all (q = q0 over the horizon; 14.4 for the thesis's IAE over 5 s), or
* with constraints (torque limit, overshoot and settling-time bounds, evaluated in the
  kernel): ``J + penalty_weight * C0 * v`` ("penalize") or ``REJECTED_FACTOR * C0 + C0 * v``
  ("reject"), with ``v`` the normalised violation (see :meth:`PIDObjective.violation`).
  A rejected candidate always ranks below every feasible one; its violation still orders
  the rejected among themselves, so the search is led back toward feasibility.

Randomness and caching
----------------------
pygad's ``random_seed`` (initial population, selection) and a numpy Generator seeded with the
same seed (crossover, mutation) make every GA draw; the fitness is a deterministic function
of the genes, and the batch kernel gives the same result for a simulation whatever batch it is in:
the same seed gives the same gains and history bit for bit. A random (noise) disturbance
uses *common random numbers*: a single noise realisation, drawn from ``noise_seed``, is
shared by every simulation of the run (``simulate_batch(seeds=<one int>)``). The fitness is
then still a deterministic function of the genes, so every fitness that pygad stores and
reuses instead of simulating again was computed on the very same noise draw as a fresh one
would be. pygad reuses a stored fitness for a candidate equal to one of the previous
generation's elite (``keep_elitism``, here ceil(0.05 N)) or parents (``keep_parents``, left
at pygad's default, whose cache lookup stays active even though elitism decides who
survives); ``save_solutions`` and ``save_best_solutions`` are off, so nothing older than one
generation is ever looked up. (A fresh realisation per generation would need those caches
off too, ``keep_elitism=0`` and ``keep_parents=0``: otherwise the elite would carry a
fitness measured on the previous generation's draw.)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from arm3dof.control import PIDController
from arm3dof.model.disturbance import DISTURBANCE_NAMES, make_disturbance
from arm3dof.model.dynamics import MODEL_NAMES, make_model
from arm3dof.model.reference import REFERENCE_NAMES, make_reference
from arm3dof.simulation import BatchResult, check_dt, simulate_batch

__all__ = [
    "CONSTRAINT_MODES",
    "DIVERGED_FACTOR",
    "GA_SETTINGS",
    "OBJECTIVES",
    "REJECTED_FACTOR",
    "THESIS_BOUNDS",
    "PIDObjective",
    "TunePIDConfig",
    "TunePIDResult",
    "genes_to_gains",
    "polynomial_mutation",
    "sbx_crossover",
    "tune_pid",
]

#: Thesis Appendix B: LB = 0, UB = (60, 60, 60, 3, 3, 3, 15, 15, 15).
THESIS_BOUNDS = {"kp": (0.0, 60.0), "ki": (0.0, 3.0), "kd": (0.0, 15.0)}
OBJECTIVES = ("iae", "ise", "itae")
CONSTRAINT_MODES = ("penalize", "reject")
#: cost of a diverged / non-finite run, in units of C0 (the cost of not moving at all)
DIVERGED_FACTOR = 100.0
#: base cost of a rejected (constraint-violating) run, in units of C0
REJECTED_FACTOR = 10.0

#: GA settings. MATLAB's ``ga`` defaults (rank scaling + stochastic uniform selection,
#: scattered crossover with fraction 0.8, adaptive-feasible mutation, elite count
#: ceil(0.05 N)) translate here to tournament selection (rank-based, so the sign of the
#: fitness does not matter), simulated binary crossover (SBX) and polynomial mutation (both
#: stay inside the bounds, like MATLAB's feasible mutation) and an elite of ceil(0.05 N).
#: In trials on the thesis problem this combination reached the optimum's neighbourhood
#: for every seed tried; rank selection with scattered crossover (closer to MATLAB's
#: operators) stalled at IAE 0.61-0.62 for some seeds within 50 generations.
#: SBX and polynomial mutation are pygad's formulas (``sbx_crossover``,
#: ``polynomial_mutation``), vectorised over the population (:func:`sbx_crossover`,
#: :func:`polynomial_mutation`): pygad's own versions loop over genes in Python, about
#: 25 ms per generation, as long as simulating the generation.
GA_SETTINGS: dict[str, Any] = {
    "parent_selection_type": "tournament",
    "K_tournament": 3,
    "crossover": "sbx",
    "sbx_eta": 30.0,
    "mutation": "polynomial",
    "polynomial_eta": 20.0,
    "mutation_probability": 1.0 / 9.0,
}

#: [rad] initial joint angles of every run (the thesis's rest pose)
Q0 = np.zeros(3)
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


def _choice(name: str, value: str, choices: tuple[str, ...]) -> str:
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

    def __post_init__(self) -> None:
        for name, lowest in (("population", 2), ("generations", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lowest:
                raise ValueError(f"{name} must be an integer >= {lowest}, got {value!r}")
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
        if self.horizon is None:
            from arm3dof.experiments import default_seconds

            object.__setattr__(self, "horizon", float(default_seconds(self.reference, self.disturbance)))
        horizon = _optional_positive("horizon", self.horizon)
        if horizon < self.dt:  # type: ignore[operator]
            raise ValueError(f"horizon ({horizon!r} s) must be at least one step of dt ({self.dt!r} s)")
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

    @property
    def lower(self) -> np.ndarray:
        """Lower bounds of the nine genes (Kp1..3, Ki1..3, Kd1..3)."""
        return np.repeat([self.kp_bounds[0], self.ki_bounds[0], self.kd_bounds[0]], 3).astype(np.float64)

    @property
    def upper(self) -> np.ndarray:
        """Upper bounds of the nine genes."""
        return np.repeat([self.kp_bounds[1], self.ki_bounds[1], self.kd_bounds[1]], 3).astype(np.float64)

    @property
    def has_constraints(self) -> bool:
        return any(v is not None for v in (self.torque_limit, self.max_overshoot, self.max_settling))

    @property
    def elitism(self) -> int:
        """MATLAB ``ga``'s default elite count, ceil(0.05 N), at least 1 and below N."""
        return max(1, min(math.ceil(0.05 * self.population), self.population - 1))

    @property
    def parents_mating(self) -> int:
        return max(2, self.population // 2)

    def to_dict(self) -> dict[str, Any]:
        """The settings, plus the GA operators, for ``result.json``."""
        doc = asdict(self)
        doc.update(
            genes=["kp1", "kp2", "kp3", "ki1", "ki2", "ki3", "kd1", "kd2", "kd3"],
            ga={
                **GA_SETTINGS,
                "keep_elitism": self.elitism,
                "num_parents_mating": self.parents_mating,
                "fitness_batch_size": self.population,
                "save_solutions": False,
                "save_best_solutions": False,
                "keep_parents": "pygad default (-1)",
                "fitness": "-cost (pygad maximises)",
            },
            cost={
                "diverged": f"{DIVERGED_FACTOR:g} * C0",
                "rejected": f"{REJECTED_FACTOR:g} * C0 + C0 * violation",
                "penalized": "objective + penalty_weight * C0 * violation",
                "C0": "objective of q = q0 over the horizon",
            },
            common_random_numbers=make_disturbance(self.disturbance).is_random,
        )
        return doc


def sbx_crossover(
    parents: np.ndarray, n_offspring: int, rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray, eta: float
) -> np.ndarray:
    """Bounded simulated binary crossover (Deb and Agrawal 1995), as pygad's ``sbx_crossover``.

    Offspring k mates parents k and k + 1 (cyclically); on every gene the child is one of
    the two SBX children (chosen at random) of spread factor beta_q, clipped to the bounds.
    """
    n_par, n_genes = parents.shape
    k = np.arange(n_offspring)
    p1 = np.clip(parents[k % n_par], lower, upper)
    p2 = np.clip(parents[(k + 1) % n_par], lower, upper)
    y1, y2 = np.minimum(p1, p2), np.maximum(p1, p2)
    span = y2 - y1
    same = span < 1e-14
    span_safe = np.where(same, 1.0, span)
    beta = 1.0 + 2.0 * np.minimum(y1 - lower, upper - y2) / span_safe
    alpha = 2.0 - beta ** -(eta + 1.0)
    u = rng.random((n_offspring, n_genes))
    inner = u <= 1.0 / alpha
    # u < 1 and alpha <= 2, so 2 - u alpha > 0
    beta_q = np.where(inner, u * alpha, 1.0 / (2.0 - u * alpha)) ** (1.0 / (eta + 1.0))
    side = np.where(rng.random((n_offspring, n_genes)) < 0.5, -1.0, 1.0)
    child = np.clip(0.5 * ((y1 + y2) + side * beta_q * span), lower, upper)
    return np.where(same, p1, child)


def polynomial_mutation(
    offspring: np.ndarray,
    rng: np.random.Generator,
    lower: np.ndarray,
    upper: np.ndarray,
    eta: float,
    probability: float,
) -> np.ndarray:
    """Bounded polynomial mutation (Deb and Goyal 1996), as pygad's ``polynomial_mutation``.

    Each gene mutates with ``probability``; the step is drawn so that the value stays in
    [lower, upper]. Genes with lower == upper are set to the bound.
    """
    x = np.clip(np.array(offspring, dtype=np.float64), lower, upper)
    width = upper - lower
    fixed = width < 1e-14
    w = np.where(fixed, 1.0, width)
    mutate = rng.random(x.shape) < probability
    u = rng.random(x.shape)
    low_side = u <= 0.5
    dist = np.where(low_side, 1.0 - (x - lower) / w, 1.0 - (upper - x) / w)
    e1 = eta + 1.0
    spread = np.where(low_side, 2.0 * u + (1.0 - 2.0 * u) * dist**e1, 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * dist**e1)
    change = np.where(low_side, spread ** (1.0 / e1) - 1.0, 1.0 - spread ** (1.0 / e1))
    mutated = np.clip(x + change * w, lower, upper)
    out = np.where(mutate, mutated, x)
    return np.where(fixed, lower, out)


def genes_to_gains(genes) -> dict[str, tuple[float, float, float]]:
    """``{"kp", "ki", "kd"}`` of one gene vector (Kp1..3, Ki1..3, Kd1..3)."""
    g = [float(v) for v in np.asarray(genes, dtype=np.float64).reshape(9)]
    return {"kp": tuple(g[0:3]), "ki": tuple(g[3:6]), "kd": tuple(g[6:9])}  # type: ignore[dict-item]


class PIDObjective:
    """The batch cost function of a configuration: genes (N, 9) -> cost (N,).

    Counts the simulations it runs in :attr:`simulations`.
    """

    def __init__(self, config: TunePIDConfig) -> None:
        self.config = config
        self.model = make_model(config.model)
        self.reference = make_reference(config.reference)
        self.disturbance = make_disturbance(config.disturbance)
        self.seeds = config.noise_seed if self.disturbance.is_random else None
        n = int(round(config.horizon / config.dt))  # type: ignore[operator]
        table = self.reference.table(config.dt, n)
        r = table[::2, :3]  # r at the samples t_k = k dt
        self.t = np.arange(n + 1) * config.dt
        self.step = r[-1] - Q0
        self.baseline = self._integral(r - Q0)
        if not (math.isfinite(self.baseline) and self.baseline > 0):
            self.baseline = 1.0
        self.simulations = 0

    def _integral(self, e: np.ndarray) -> float:
        obj = self.config.objective
        if obj == "iae":
            y = np.abs(e).sum(axis=1)
        elif obj == "ise":
            y = (e * e).sum(axis=1)
        else:
            y = self.t * np.abs(e).sum(axis=1)
        return float(np.sum(0.5 * self.config.dt * (y[1:] + y[:-1])))

    def simulate(self, genes: np.ndarray) -> BatchResult:
        """One batch simulation of the candidates ``genes`` (N, 9)."""
        genes = np.asarray(genes, dtype=np.float64).reshape(-1, 9)
        controllers = [PIDController(kp=g[0:3], ki=g[3:6], kd=g[6:9]) for g in genes]
        self.simulations += len(controllers)
        return simulate_batch(
            controllers,
            plant=self.model,
            reference=self.reference,
            disturbance=self.disturbance,
            seconds=self.config.horizon,  # type: ignore[arg-type]
            dt=self.config.dt,
            q0=Q0,
            seeds=self.seeds,
        )

    def violation(self, res: BatchResult) -> np.ndarray:
        """Normalised constraint violation per run (0 when feasible).

        torque: (max_j |tau_j| - limit) / limit, plus the share of samples at which the
        commanded torque exceeded the plant's saturation; overshoot: sum over joints of the
        excess over the bound in percentage points / 100, from the kernel's peak excursion;
        settling: sum over joints of (t_s - bound) / bound, with t_s one step after the last
        sample outside the 2 % band (the kernel's estimate of ``stepinfo``'s settling time).
        """
        cfg = self.config
        v = np.zeros(res.iae.shape[0])
        if cfg.torque_limit is not None:
            peak = res.tau_peak_abs.max(axis=1)
            v += np.maximum(0.0, peak - cfg.torque_limit) / cfg.torque_limit + res.saturated_fraction
        moving = np.abs(self.step) > 0
        if cfg.max_overshoot is not None and moving.any():
            size = np.abs(self.step[moving])
            overshoot = 100.0 * np.maximum(0.0, res.peak_excursion[:, moving] - size) / size
            v += np.maximum(0.0, overshoot - cfg.max_overshoot).sum(axis=1) / 100.0
        if cfg.max_settling is not None and moving.any():
            settle = res.last_outside_band[:, moving] + cfg.dt
            v += np.maximum(0.0, settle - cfg.max_settling).sum(axis=1) / cfg.max_settling
        return v

    def objective_values(self, res: BatchResult) -> np.ndarray:
        return np.asarray(getattr(res, self.config.objective), dtype=np.float64)

    def costs(self, res: BatchResult) -> np.ndarray:
        """Cost of each run of ``res`` (finite; see the module documentation)."""
        cfg = self.config
        c0 = self.baseline
        j = self.objective_values(res)
        cost = j.copy()
        if cfg.has_constraints:
            v = self.violation(res)
            bad = v > 0
            if cfg.constraint == "reject":
                cost[bad] = REJECTED_FACTOR * c0 + c0 * v[bad]
            else:
                cost = cost + cfg.penalty_weight * c0 * v
        broken = res.diverged | ~np.isfinite(cost)
        cost[broken] = DIVERGED_FACTOR * c0
        return cost

    def __call__(self, genes: np.ndarray) -> np.ndarray:
        return self.costs(self.simulate(genes))


@dataclass
class TunePIDResult:
    """Outcome of :func:`tune_pid` (costs: lower is better)."""

    config: TunePIDConfig
    gains: dict[str, tuple[float, float, float]]
    fitness: float  #: cost of the best candidate (its IAE when unconstrained)
    history_best: list[float]  #: best cost of generation 0 (initial population) .. G
    history_mean: list[float]  #: mean cost of each generation
    simulations: int  #: closed-loop simulations run (cached elite fitnesses not counted)
    ga_seconds: float  #: wall time of the GA (pygad + batch simulations)
    warmup_seconds: float  #: loading (or compiling) the batch kernel before the GA
    best: BatchResult  #: kernel metrics of the best candidate (one run)
    violation: float  #: its normalised constraint violation (0: feasible)


ProgressCallback = Callable[[int, float, float, float], None]


def _num_threads(workers: int | None):
    import numba

    if workers is None:
        return None
    limit = numba.config.NUMBA_NUM_THREADS
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or not 1 <= workers <= limit:
        raise ValueError(f"workers must be an integer in [1, {limit}] (cores numba may use), got {workers!r}")
    return int(workers)


def tune_pid(
    config: TunePIDConfig | None = None,
    *,
    progress: ProgressCallback | None = None,
    workers: int | None = None,
    objective: PIDObjective | None = None,
) -> TunePIDResult:
    """Tune the nine PID gains with pygad (see the module documentation).

    Parameters
    ----------
    config
        The run's settings (default: the thesis's PIDGA).
    progress
        Called after each generation as ``progress(generation, best, mean, elapsed)``
        (costs; ``elapsed`` in seconds since the GA started). It may raise
        ``KeyboardInterrupt`` to abort.
    workers
        Threads of the batch kernel (numba); None: all. The result does not depend on it.
    objective
        The cost function (default ``PIDObjective(config)``); the benchmark passes one that
        simulates in plain Python.

    Returns
    -------
    TunePIDResult
    """
    import numba
    import pygad

    config = TunePIDConfig() if config is None else config
    n_threads = _num_threads(workers)
    if objective is None:
        objective = PIDObjective(config)
    elif objective.config != config:
        raise ValueError("objective was built for another configuration")
    best_hist: list[float] = []
    mean_hist: list[float] = []
    t_start = [0.0]

    def fitness_func(ga, solutions, solution_indices):
        return -objective(np.asarray(solutions, dtype=np.float64))

    def record(ga) -> None:
        cost = -np.asarray(ga.last_generation_fitness, dtype=np.float64)
        best_hist.append(float(cost.min()))
        mean_hist.append(float(cost.mean()))
        if progress is not None:
            progress(len(best_hist) - 1, best_hist[-1], mean_hist[-1], time.perf_counter() - t_start[0])

    def on_fitness(ga, fitness):
        if ga.generations_completed == 0 and not best_hist:
            record(ga)

    rng = np.random.default_rng(config.seed)  # the operators' stream; pygad's own is seeded too
    lower, upper = config.lower, config.upper
    settings = GA_SETTINGS

    def crossover(parents, offspring_size, ga):
        return sbx_crossover(
            np.asarray(parents, dtype=np.float64), offspring_size[0], rng, lower, upper, settings["sbx_eta"]
        )

    def mutation(offspring, ga):
        return polynomial_mutation(
            offspring, rng, lower, upper, settings["polynomial_eta"], settings["mutation_probability"]
        )

    ga = pygad.GA(
        num_generations=config.generations,
        num_parents_mating=config.parents_mating,
        sol_per_pop=config.population,
        num_genes=9,
        fitness_func=fitness_func,
        fitness_batch_size=config.population,
        gene_type=float,
        gene_space=[{"low": float(lo), "high": float(hi)} for lo, hi in zip(config.lower, config.upper)],
        keep_elitism=config.elitism,
        save_solutions=False,
        save_best_solutions=False,
        random_seed=config.seed,
        suppress_warnings=True,
        on_fitness=on_fitness,
        on_generation=record,
        parent_selection_type=settings["parent_selection_type"],
        K_tournament=settings["K_tournament"],
        crossover_type=crossover,
        mutation_type=mutation,
    )
    previous = numba.get_num_threads()
    if n_threads is not None:
        numba.set_num_threads(n_threads)
    try:
        # Load the compiled kernel (on-disk cache, or compile) outside the GA's timing.
        t_warm = time.perf_counter()
        simulate_batch([PIDController()], plant=objective.model, seconds=config.dt, dt=config.dt)
        warmup_seconds = time.perf_counter() - t_warm
        t_start[0] = time.perf_counter()
        ga.run()
        ga_seconds = time.perf_counter() - t_start[0]
    finally:
        numba.set_num_threads(previous)
    fitness = -np.asarray(ga.last_generation_fitness, dtype=np.float64)
    k = int(np.argmin(fitness))
    genes = np.asarray(ga.population[k], dtype=np.float64)
    sims = objective.simulations
    best = objective.simulate(genes[None])
    objective.simulations = sims
    return TunePIDResult(
        config=config,
        gains=genes_to_gains(genes),
        fitness=float(fitness[k]),
        history_best=best_hist,
        history_mean=mean_hist,
        simulations=sims,
        ga_seconds=ga_seconds,
        warmup_seconds=warmup_seconds,
        best=best,
        violation=float(objective.violation(best)[0]),
    )
