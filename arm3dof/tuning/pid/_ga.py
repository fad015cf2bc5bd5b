"""Genetic-algorithm PID tuning (the thesis's PIDGA, section 4.4 and Appendix B) with pygad.

The thesis ran MATLAB ``ga`` over Simulink: nine genes ``x = (Kp1, Kp2, Kp3, Ki1, Ki2, Ki3,
Kd1, Kd2, Kd3)``, population 40, 50 generations, bounds Kp in [0, 60], Ki in [0, 3],
Kd in [0, 15], fitness the IAE of the step response (eq. 4.31). Here each generation's
population is one call of :func:`arm3dof.simulate_batch` (pygad's ``fitness_batch_size``),
so the default run (1910 closed-loop simulations of 5 s: at most 40 + 50 x 38, as pygad
simulates neither the two elites again nor an offspring it already has a fitness for)
takes seconds, where pygad's own work is about 2 ms per generation.

The pieces: the settings in :mod:`arm3dof.tuning.pid._config`, the cost (objective,
penalties, divergence, nominal or over plants) in :mod:`arm3dof.tuning.pid._objective`;
this module holds the crossover and mutation and runs pygad with them.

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

Operators
---------
Simulated binary crossover (Deb and Agrawal 1995) and polynomial mutation (Deb and Goyal
1996) with pygad's formulas (``sbx_crossover``, ``polynomial_mutation``), written over whole
arrays: pygad's own versions loop over genes in Python, about 25 ms per generation, as long
as simulating the generation. Both keep every gene inside its bounds, like the feasible
mutation of MATLAB's ``ga``; every draw comes from the ``numpy.random.Generator`` passed in.

Powers go through :func:`_power` (the C library's ``pow``, element by element), not numpy's
``**``: on AVX-512 CPUs numpy evaluates float64 powers with its own vectorised routine,
whose last bits differ from ``pow``'s, and the GA's gains then differed between CPUs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arm3dof.control import PIDController
from arm3dof.simulation import BatchResult, simulate_batch
from arm3dof.tuning.pid._config import GA_SETTINGS, TunePIDConfig
from arm3dof.tuning.pid._objective import PIDObjective, RobustPIDObjective, genes_to_design, genes_to_gains

__all__ = ["ProgressCallback", "TunePIDResult", "check_workers", "polynomial_mutation", "sbx_crossover", "tune"]


@dataclass
class TunePIDResult:
    """Outcome of :func:`tune` (costs: lower is better)."""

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
    #: the best candidate's design variables (friction_fraction: 1, integrator_limit: inf without their genes)
    design: dict[str, float] = field(default_factory=dict)
    #: robust tuning: the best design's outcome on the tuning plants (None for nominal tuning)
    robust: dict[str, Any] | None = None
    threads: int = 1  #: numba threads the batches ran on
    backend: str | None = None  #: the executor's description, where one was given


ProgressCallback = Callable[[int, float, float, float], None]


def check_workers(workers: int | None) -> int | None:
    """``workers`` as an int, checked against the threads numba may use (None stays None).

    Raises
    ------
    ValueError
        If ``workers`` is not an integer in [1, ``NUMBA_NUM_THREADS``].
    """
    import numba

    if workers is None:
        return None
    # ignore: numba sets its config attributes at run time, and its stubs do not declare them
    limit = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or not 1 <= workers <= limit:
        raise ValueError(f"workers must be an integer in [1, {limit}] (cores numba may use), got {workers!r}")
    return int(workers)


def tune(
    config: TunePIDConfig | None = None,
    *,
    progress: ProgressCallback | None = None,
    workers: int | None = None,
    objective: PIDObjective | RobustPIDObjective | None = None,
    executor: Any = None,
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
        The cost function (default ``PIDObjective(config)``, or
        :class:`~arm3dof.tuning.pid.RobustPIDObjective` when ``config.plants`` is set);
        the benchmark passes one that simulates in plain Python.
    executor
        Where a robust objective runs its chunks (:mod:`arm3dof.distributed`; default local).
        The result does not depend on it.

    Returns
    -------
    TunePIDResult
    """
    import numba
    import pygad

    config = TunePIDConfig() if config is None else config
    n_threads = check_workers(workers)
    if objective is None and config.robust:
        objective = RobustPIDObjective(config, executor=executor)
    elif objective is None:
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
        num_genes=config.n_genes,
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
        threads = numba.get_num_threads()
    finally:
        numba.set_num_threads(previous)
    fitness = -np.asarray(ga.last_generation_fitness, dtype=np.float64)
    k = int(np.argmin(fitness))
    genes = np.asarray(ga.population[k], dtype=np.float64)
    sims = objective.simulations
    best = objective.simulate(genes[None])
    robust = objective.summary(genes) if config.robust else None  # type: ignore[union-attr]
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
        design=genes_to_design(config, genes),
        robust=robust,
        threads=threads,
        backend=executor.describe() if executor is not None and hasattr(executor, "describe") else None,
    )


def _power(base: np.ndarray, exponent: float) -> np.ndarray:
    """``base ** exponent`` element by element with ``math.pow`` (the same bits on every CPU)."""
    b = np.asarray(base, dtype=np.float64)
    e = float(exponent)
    return np.fromiter((math.pow(v, e) for v in b.ravel().tolist()), dtype=np.float64, count=b.size).reshape(b.shape)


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
    alpha = 2.0 - _power(beta, -(eta + 1.0))
    u = rng.random((n_offspring, n_genes))
    inner = u <= 1.0 / alpha
    # u < 1 and alpha <= 2, so 2 - u alpha > 0
    beta_q = _power(np.where(inner, u * alpha, 1.0 / (2.0 - u * alpha)), 1.0 / (eta + 1.0))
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
    dist_e1 = _power(dist, e1)
    spread = np.where(low_side, 2.0 * u + (1.0 - 2.0 * u) * dist_e1, 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * dist_e1)
    root = _power(spread, 1.0 / e1)
    change = np.where(low_side, root - 1.0, 1.0 - root)
    mutated = np.clip(x + change * w, lower, upper)
    out = np.where(mutate, mutated, x)
    return np.where(fixed, lower, out)
