"""Genetic-algorithm PID tuning (the thesis's PIDGA, section 4.4 and Appendix B) with pygad.

The thesis ran MATLAB ``ga`` over Simulink: nine genes ``x = (Kp1, Kp2, Kp3, Ki1, Ki2, Ki3,
Kd1, Kd2, Kd3)``, population 40, 50 generations, bounds Kp in [0, 60], Ki in [0, 3],
Kd in [0, 15], fitness the IAE of the step response (eq. 4.31). Here each generation's
population is one call of :func:`arm3dof.simulate_batch` (pygad's ``fitness_batch_size``),
so the default run (1910 closed-loop simulations of 5 s: at most 40 + 50 x 38, as pygad
simulates neither the two elites again nor an offspring it already has a fitness for)
spends its time in the compiled simulations, not in pygad's own work.

The pieces: the settings in :mod:`arm3dof.tuning.pid._config`, the cost (objective,
penalties, divergence, nominal or over plants) in :mod:`arm3dof.tuning.pid._objective`;
this module runs :func:`arm3dof.tuning._ga.run_ga` on them.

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

The GA itself (pygad, the operators, the seeds) is :mod:`arm3dof.tuning._ga`, which the robust
``tune-mpc`` tuners run too.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from arm3dof.control import PIDController
from arm3dof.simulation import BatchResult, simulate_batch
from arm3dof.tuning._ga import (
    ProgressCallback,
    check_workers,
    numba_threads,
    polynomial_mutation,
    run_ga,
    sbx_crossover,
)
from arm3dof.tuning.pid._config import TunePIDConfig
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
    config = TunePIDConfig() if config is None else config
    n_threads = check_workers(workers)
    if objective is None and config.robust:
        objective = RobustPIDObjective(config, executor=executor)
    elif objective is None:
        objective = PIDObjective(config)
    elif objective.config != config:
        raise ValueError("objective was built for another configuration")
    with numba_threads(n_threads) as threads:
        # Load the compiled kernel (on-disk cache, or compile) outside the GA's timing.
        t_warm = time.perf_counter()
        simulate_batch([PIDController()], plant=objective.model, seconds=config.dt, dt=config.dt)
        warmup_seconds = time.perf_counter() - t_warm
        run = run_ga(config, objective, progress=progress)
    genes = run.genes
    sims = objective.simulations
    best = objective.simulate(genes[None])
    robust = objective.summary(genes) if config.robust else None  # type: ignore[union-attr]
    objective.simulations = sims
    return TunePIDResult(
        config=config,
        gains=genes_to_gains(genes),
        fitness=run.fitness,
        history_best=run.history_best,
        history_mean=run.history_mean,
        simulations=sims,
        ga_seconds=run.seconds,
        warmup_seconds=warmup_seconds,
        best=best,
        violation=float(objective.violation(best)[0]),
        design=genes_to_design(config, genes),
        robust=robust,
        threads=threads,
        backend=executor.describe() if executor is not None and hasattr(executor, "describe") else None,
    )
