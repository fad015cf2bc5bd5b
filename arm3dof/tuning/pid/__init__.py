"""PID tuning, the thesis's PIDGA: the GA, its result, and the report files made from it.

The thesis tuned the nine gains of feedback linearization + PID (eq. 4.32) with MATLAB
``ga`` over Simulink runs: population 40, 50 generations, bounds Kp in [0, 60],
Ki in [0, 3], Kd in [0, 15], fitness the IAE of the step response (section 4.4,
Appendix B). Here, in two steps:

1. :func:`tune` runs the GA with pygad on a :class:`TunePIDConfig`, each generation
   simulated as one batch of the compiled kernel, and returns a :class:`TunePIDResult`
   (the GA and its operators in ``_ga``; the cost, nominal or over sampled plants, with its
   penalties and common random numbers, in ``_objective``);
2. :func:`report` turns that result into the run's files: ``report.md`` with its four
   figures (``_report``), the explanation of the gap between the tuned IAE and the printed
   0.5607 on the thesis's own experiment (:func:`thesis_gap`, in ``_gap``), and
   ``result.json`` (:func:`result_document`).

Every file comes back as bytes, so the caller (``tune-pid``, ``arm3dof report``) writes the
whole set at once (:func:`arm3dof._io.write_result_set`, in the order :data:`OUTPUT_FILES`).

Examples
--------
>>> from arm3dof.tuning import pid
>>> result = pid.tune(pid.TunePIDConfig(population=4, generations=1, horizon=0.2))  # doctest: +SKIP
>>> sorted(pid.report(result)) == sorted(pid.OUTPUT_FILES)  # doctest: +SKIP
True
"""

from __future__ import annotations

import importlib.metadata as md
import platform
import time
from typing import Any

from arm3dof._io import dumps_json
from arm3dof.tuning._ga import finish_timing, run_timing
from arm3dof.tuning.pid._config import (
    CONSTRAINT_MODES,
    DIVERGED_FACTOR,
    OBJECTIVES,
    REJECTED_FACTOR,
    ROBUST_OBJECTIVES,
    THESIS_BOUNDS,
    TunePIDConfig,
)
from arm3dof.tuning.pid._ga import (
    ProgressCallback,
    TunePIDResult,
    check_workers,
    polynomial_mutation,
    sbx_crossover,
    tune,
)
from arm3dof.tuning.pid._gap import (
    PRINTED_FITNESS,
    derivative_lag_peaks,
    mpc_printed_check,
    pid_settling_without_integral,
    second_order_step,
    thesis_gap,
)
from arm3dof.tuning.pid._objective import PIDObjective, RobustPIDObjective, candidate_controller, genes_to_gains
from arm3dof.tuning.pid._report import build_report, fitness_figure, png_bytes, response_runs

__all__ = [
    "CONSTRAINT_MODES",
    "DIVERGED_FACTOR",
    "OBJECTIVES",
    "OUTPUT_FILES",
    "PRINTED_FITNESS",
    "REJECTED_FACTOR",
    "ROBUST_OBJECTIVES",
    "THESIS_BOUNDS",
    "PIDObjective",
    "ProgressCallback",
    "RobustPIDObjective",
    "TunePIDConfig",
    "TunePIDResult",
    "candidate_controller",
    "check_workers",
    "derivative_lag_peaks",
    "fitness_figure",
    "genes_to_gains",
    "mpc_printed_check",
    "pid_settling_without_integral",
    "png_bytes",
    "polynomial_mutation",
    "report",
    "result_document",
    "sbx_crossover",
    "second_order_step",
    "thesis_gap",
    "tune",
    "versions",
]

#: the files of a run, in the order they are moved into place (result.json last)
OUTPUT_FILES = ("fitness.png", "joints.png", "torques.png", "chi.png", "report.md", "result.json")


def versions() -> dict[str, str]:
    """Versions of Python and of the packages that decide a tuning run's numbers."""
    out = {"python": platform.python_version()}
    for pkg in ("arm3dof", "numpy", "numba", "pygad", "scipy"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:  # pragma: no cover - editable installs have metadata
            out[pkg] = "unknown"
    return out


def result_document(
    result: TunePIDResult, timing: dict[str, Any], versions: dict[str, str], command: str | None = None
) -> dict[str, Any]:
    """Build the ``result.json`` document (exactly the keys the issue specifies).

    A run with design genes or over plants adds ``design`` (``friction_fraction``,
    ``integrator_limit``, null for no clamp: what :func:`arm3dof.control.load_pid_design`
    reads back) and, over plants, ``robust`` (the distribution, the objective and the best
    design's outcome on the tuning plants); ``command`` records the command line when given.
    """
    doc: dict[str, Any] = {
        "gains": {k: list(v) for k, v in result.gains.items()},
        "fitness": result.fitness,
        "history": {"best": list(result.history_best), "mean": list(result.history_mean)},
        "config": result.config.to_dict(),
        "seed": result.config.seed,
        "versions": versions,
        "timing": timing,
    }
    if result.config.robust or result.config.design_genes:
        lim = result.design.get("integrator_limit", float("inf"))
        doc["design"] = {
            "friction_fraction": result.design.get("friction_fraction", 1.0),
            "integrator_limit": None if lim == float("inf") else lim,
            "friction_applies_to": "viscous (the nominal model's Fv x friction_fraction; Coulomb stays nominal)",
        }
    if result.robust is not None:
        doc["robust"] = result.robust
    if command is not None:
        doc["command"] = command
    return doc


def report(result: TunePIDResult, *, started: float | None = None, command: str | None = None) -> dict[str, bytes]:
    """Render the files of a tuned ``result``: every name of :data:`OUTPUT_FILES`, as bytes.

    Parameters
    ----------
    result
        What :func:`tune` returned.
    started
        ``time.perf_counter()`` at which the caller started, for ``timing.total_seconds``
        of ``result.json`` (default: the kernel load, the GA and this report, added up).
    command
        The command line, recorded as ``command`` in ``result.json``.

    Returns
    -------
    dict[str, bytes]
        File name -> content; ``result.json`` holds the ``timing`` of the run.
    """
    t_report = time.perf_counter()
    config = result.config
    runs = response_runs(config, result.gains, result.design)
    found = versions()
    default_experiment = config.model == "thesis" and config.reference == "step" and config.disturbance == "none"
    plain = default_experiment and config.objective == "iae" and not config.robust and not config.design_genes
    timing = run_timing(result.warmup_seconds, result.ga_seconds, result.simulations, result.threads, result.backend)
    gap = thesis_gap(result.gains if plain else None)
    files = build_report(result, versions=found, timing=timing, gap=gap, runs=runs)
    finish_timing(timing, t_report, started)
    files["result.json"] = dumps_json(result_document(result, timing, found, command)).encode("utf-8")
    return files
