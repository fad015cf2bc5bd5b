"""The genetic algorithm every tuner runs: pygad with bounded SBX crossover and polynomial mutation.

``tune-pid`` (the thesis's PIDGA, section 4.4 and Appendix B) and the robust ``tune-mpc``
tuners (the analytic law's omega0, xi and friction fraction; the constrained MPC's weights)
search their genes with this one machinery, so that two tuners given the same population,
generations and seed differ only by their genes and their cost function.

:func:`run_ga` runs pygad on a *shape* (population, generations, seed, gene bounds: any
object with the attributes of :class:`GAShape`) and a batch cost function ``genes (C, n)
-> cost (C,)`` (lower is better; pygad is given ``fitness = -cost``): each generation is one
call of the cost function (pygad's ``fitness_batch_size`` = the population).

Selection and elitism (:data:`GA_SETTINGS`): MATLAB ``ga``'s defaults (rank scaling +
stochastic uniform selection, scattered crossover with fraction 0.8, adaptive-feasible
mutation, elite count ceil(0.05 N)) translate to tournament selection (rank-based, so the
sign of the fitness does not matter), simulated binary crossover (SBX) and polynomial
mutation (both stay inside the bounds, like MATLAB's feasible mutation) and an elite of
ceil(0.05 N) (:func:`elitism`).

Randomness and caching
----------------------
pygad's ``random_seed`` (initial population, selection) and a numpy Generator seeded with the
same seed (crossover, mutation) make every GA draw; the cost is a deterministic function of
the genes (the tuners' common random numbers), so the same seed gives the same genes and
history bit for bit. pygad reuses a stored fitness for a candidate equal to one of the previous
generation's elite (``keep_elitism``) or parents (``keep_parents``, left at pygad's default);
``save_solutions`` and ``save_best_solutions`` are off, so nothing older than one generation is
ever looked up.

Operators
---------
Simulated binary crossover (Deb and Agrawal 1995) and polynomial mutation (Deb and Goyal
1996) with pygad's formulas (``sbx_crossover``, ``polynomial_mutation``), written over whole
arrays: pygad's own versions loop over genes in Python, about 25 ms per generation, as long
as simulating a nominal PID generation. Both keep every gene inside its bounds; every draw
comes from the ``numpy.random.Generator`` passed in.

Powers go through :func:`_power` (the C library's ``pow``, element by element), not numpy's
``**``: on AVX-512 CPUs numpy evaluates float64 powers with its own vectorised routine,
whose last bits differ from ``pow``'s, and the GA's genes then differed between CPUs.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

#: pygad's logger: pygad logs every exception of a fitness call with its traceback, then
#: raises it again; the caller reports it (a Ray head that died mid-run printed two tracebacks
#: ahead of tune-pid's one line), so this one writes nowhere (its warnings are suppressed too)
_PYGAD_LOGGER = logging.getLogger("arm3dof.tuning.pygad")
_PYGAD_LOGGER.addHandler(logging.NullHandler())
_PYGAD_LOGGER.propagate = False

__all__ = [
    "GA_SETTINGS",
    "GARun",
    "GAShape",
    "check_workers",
    "elitism",
    "finish_timing",
    "ga_record",
    "numba_threads",
    "parents_mating",
    "polynomial_mutation",
    "run_ga",
    "run_timing",
    "sbx_crossover",
]

#: GA settings shared by every tuner. In trials on the thesis problem this combination reached the
#: optimum's neighbourhood for every seed tried; rank selection with scattered crossover (closer to
#: MATLAB's operators) stalled at IAE 0.61-0.62 for some seeds within 50 generations.
#: ``mutation_probability`` is PID's 1/9, one gene in nine gains; a tuner may give its own (1 / genes).
GA_SETTINGS: dict[str, Any] = {
    "parent_selection_type": "tournament",
    "K_tournament": 3,
    "crossover": "sbx",
    "sbx_eta": 30.0,
    "mutation": "polynomial",
    "polynomial_eta": 20.0,
    "mutation_probability": 1.0 / 9.0,
}


class GAShape(Protocol):
    """What :func:`run_ga` reads of a tuner's configuration.

    Every member is read-only (a property), so that a frozen dataclass, whose fields cannot be
    assigned, satisfies the protocol.
    """

    @property
    def population(self) -> int: ...

    @property
    def generations(self) -> int: ...

    @property
    def seed(self) -> int: ...

    @property
    def lower(self) -> np.ndarray: ...

    @property
    def upper(self) -> np.ndarray: ...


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
    # (ignore: numba sets its config attributes at run time, where mypy cannot see them)
    limit: int = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or not 1 <= workers <= limit:
        raise ValueError(f"workers must be an integer in [1, {limit}] (cores numba may use), got {workers!r}")
    return int(workers)


@contextmanager
def numba_threads(workers: int | None) -> Iterator[int]:
    """Run the block on ``workers`` numba threads (None: as many as now); yields the number, restores the old."""
    import numba

    previous = numba.get_num_threads()
    if workers is not None:
        numba.set_num_threads(workers)
    try:
        yield numba.get_num_threads()
    finally:
        numba.set_num_threads(previous)


def elitism(population: int) -> int:
    """MATLAB ``ga``'s default elite count, ceil(0.05 N), at least 1 and below N."""
    return max(1, min(math.ceil(0.05 * population), population - 1))


def parents_mating(population: int) -> int:
    """Parents mating per generation: half the population, at least 2."""
    return max(2, population // 2)


def ga_record(population: int, mutation_probability: float = GA_SETTINGS["mutation_probability"]) -> dict[str, Any]:
    """Return the ``config.ga`` entry of a tuner's ``result.json``: the operators and pygad's settings."""
    return {
        **GA_SETTINGS,
        "mutation_probability": mutation_probability,
        "keep_elitism": elitism(population),
        "num_parents_mating": parents_mating(population),
        "fitness_batch_size": population,
        "save_solutions": False,
        "save_best_solutions": False,
        "keep_parents": "pygad default (-1)",
        "fitness": "-cost (pygad maximises)",
    }


def run_timing(warmup: float, ga_seconds: float, simulations: int, workers: int, backend: Any) -> dict[str, Any]:
    """Return the ``timing`` of a tuner's ``result.json`` before its report.

    It holds the kernel load, the GA, the simulations and their rate, the threads (and the
    executor's description, where one was given).
    """
    timing: dict[str, Any] = {
        "kernel_load_seconds": warmup,
        "ga_seconds": ga_seconds,
        "simulations": simulations,
        "simulations_per_second": simulations / ga_seconds if ga_seconds > 0 else float("nan"),
        "workers": workers,
    }
    if backend is not None:
        timing["backend"] = backend
    return timing


def finish_timing(timing: dict[str, Any], t_report: float, started: float | None) -> None:
    """Add ``report_seconds`` and ``total_seconds`` to ``timing``.

    ``report_seconds`` counts from ``t_report``; ``total_seconds`` from ``started`` (a
    ``time.perf_counter()``; None: the kernel load, the GA and the report added up).
    """
    timing["report_seconds"] = time.perf_counter() - t_report
    if started is None:
        timing["total_seconds"] = timing["kernel_load_seconds"] + timing["ga_seconds"] + timing["report_seconds"]
    else:
        timing["total_seconds"] = time.perf_counter() - started


@dataclass
class GARun:
    """What :func:`run_ga` found (costs: lower is better)."""

    genes: np.ndarray  #: the best candidate of the last generation
    fitness: float  #: its cost
    history_best: list[float]  #: best cost of generation 0 (initial population) .. G
    history_mean: list[float]  #: mean cost of each generation
    seconds: float  #: wall time of pygad and the cost calls


#: ``progress(generation, best, mean, elapsed)`` after each generation (costs; seconds since the GA started)
ProgressCallback = Callable[[int, float, float, float], None]


def run_ga(
    shape: GAShape,
    cost: Callable[[np.ndarray], np.ndarray],
    *,
    progress: ProgressCallback | None = None,
    mutation_probability: float = GA_SETTINGS["mutation_probability"],
) -> GARun:
    """Minimise ``cost`` over the bounded genes of ``shape`` with pygad (see the module documentation).

    Parameters
    ----------
    shape
        Population, generations, seed and the genes' ``lower`` and ``upper`` bounds.
    cost
        ``genes (C, n) -> cost (C,)``, finite; called once per generation with the candidates
        pygad has no fitness for.
    progress
        Called after each generation; it may raise ``KeyboardInterrupt`` to abort.
    mutation_probability
        Chance of each gene to mutate (default :data:`GA_SETTINGS`'s 1/9).

    Returns
    -------
    GARun
    """
    import pygad

    best_hist: list[float] = []
    mean_hist: list[float] = []
    t_start = [0.0]

    def fitness_func(ga, solutions, solution_indices):
        return -cost(np.asarray(solutions, dtype=np.float64))

    def record(ga) -> None:
        c = -np.asarray(ga.last_generation_fitness, dtype=np.float64)
        best_hist.append(float(c.min()))
        mean_hist.append(float(c.mean()))
        if progress is not None:
            progress(len(best_hist) - 1, best_hist[-1], mean_hist[-1], time.perf_counter() - t_start[0])

    def on_fitness(ga, fitness):
        if ga.generations_completed == 0 and not best_hist:
            record(ga)

    rng = np.random.default_rng(shape.seed)  # the operators' stream; pygad's own is seeded too
    lower, upper = np.asarray(shape.lower, dtype=np.float64), np.asarray(shape.upper, dtype=np.float64)
    settings = GA_SETTINGS

    def crossover(parents, offspring_size, ga):
        return sbx_crossover(
            np.asarray(parents, dtype=np.float64), offspring_size[0], rng, lower, upper, settings["sbx_eta"]
        )

    def mutation(offspring, ga):
        return polynomial_mutation(offspring, rng, lower, upper, settings["polynomial_eta"], mutation_probability)

    ga = pygad.GA(
        num_generations=shape.generations,
        num_parents_mating=parents_mating(shape.population),
        sol_per_pop=shape.population,
        num_genes=lower.size,
        fitness_func=fitness_func,
        fitness_batch_size=shape.population,
        gene_type=float,
        gene_space=[{"low": float(lo), "high": float(hi)} for lo, hi in zip(lower, upper)],
        keep_elitism=elitism(shape.population),
        save_solutions=False,
        save_best_solutions=False,
        random_seed=shape.seed,
        suppress_warnings=True,
        on_fitness=on_fitness,
        on_generation=record,
        parent_selection_type=settings["parent_selection_type"],
        K_tournament=settings["K_tournament"],
        crossover_type=crossover,
        mutation_type=mutation,
        logger=_PYGAD_LOGGER,
    )
    t_start[0] = time.perf_counter()
    ga.run()
    seconds = time.perf_counter() - t_start[0]
    fitness = -np.asarray(ga.last_generation_fitness, dtype=np.float64)
    k = int(np.argmin(fitness))
    return GARun(
        genes=np.asarray(ga.population[k], dtype=np.float64),
        fitness=float(fitness[k]),
        history_best=best_hist,
        history_mean=mean_hist,
        seconds=seconds,
    )


def _power(base: np.ndarray, exponent: float) -> np.ndarray:
    """Compute ``base ** exponent`` element by element with ``math.pow`` (the same bits on every CPU)."""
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
