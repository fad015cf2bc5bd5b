"""PID tuning end to end, the thesis's PIDGA: the GA, the gap to the thesis, the result and report files.

The thesis tuned the nine gains of feedback linearization + PID (eq. 4.32) with MATLAB
``ga`` over Simulink runs: population 40, 50 generations, bounds Kp in [0, 60],
Ki in [0, 3], Kd in [0, 15], fitness the IAE of the step response (section 4.4,
Appendix B). :func:`tune_pid_outputs` does the same in three steps:

1. :func:`tune_pid` runs the GA with pygad, each generation simulated as one batch of the
   compiled kernel (:mod:`arm3dof.tuning._pid_ga` for the GA, the cost, the penalties and
   the common random numbers of the noise disturbance);
2. on the thesis's own experiment, :func:`arm3dof.tuning._pid_gap.thesis_gap` explains the
   difference between the tuned IAE and the printed 0.5607;
3. :func:`arm3dof.tuning._pid_report.build_report` writes ``report.md`` with its figures
   (:mod:`arm3dof.tuning._pid_figures`) and step metrics (:mod:`arm3dof.metrics`), and
   :func:`result_document` is ``result.json``.

Every file comes back as bytes, so the caller (``tune-pid``, ``arm3dof report``) writes the
whole set at once (:func:`arm3dof._io.write_result_set`, in the order :data:`OUTPUT_FILES`).
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

from arm3dof.tuning._pid_ga import (
    PIDObjective,
    ProgressCallback,
    TunePIDConfig,
    TunePIDResult,
    genes_to_gains,
    tune_pid,
)

#: the files of a run, in the order they are moved into place (result.json last)
OUTPUT_FILES = ("fitness.png", "joints.png", "torques.png", "chi.png", "report.md", "result.json")

__all__ = [
    "OUTPUT_FILES",
    "PIDObjective",
    "TunePIDConfig",
    "TunePIDOutputs",
    "TunePIDResult",
    "genes_to_gains",
    "result_document",
    "tune_pid",
    "tune_pid_outputs",
    "versions",
]


class TunePIDOutputs(NamedTuple):
    """What :func:`tune_pid_outputs` returns."""

    result: TunePIDResult  #: the GA's outcome
    files: dict[str, bytes]  #: file name -> content, every name of :data:`OUTPUT_FILES`
    timing: dict[str, Any]  #: the ``timing`` of ``result.json`` (seconds, simulations, workers)


def versions() -> dict[str, str]:
    """Versions of Python and of the packages that decide a tuning run's numbers."""
    import importlib.metadata as md
    import platform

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
    """The ``result.json`` document (exactly the keys the issue specifies).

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


def tune_pid_outputs(
    config: TunePIDConfig | None = None,
    *,
    progress: ProgressCallback | None = None,
    workers: int | None = None,
    started: float | None = None,
    executor: Any = None,
    command: str | None = None,
) -> TunePIDOutputs:
    """Tune (see :func:`tune_pid`), then build ``result.json``, ``report.md`` and the figures.

    Parameters
    ----------
    config, progress, workers
        As for :func:`tune_pid` (default config: the thesis's PIDGA).
    started
        ``time.perf_counter()`` at which the caller started, for ``timing.total_seconds``
        (default: when this call started).
    executor
        Where a robust run's chunks go (:mod:`arm3dof.distributed`; default local).
    command
        The command line, recorded as ``command`` in ``result.json``.

    Returns
    -------
    TunePIDOutputs
        ``(result, files, timing)``.
    """
    t0 = time.perf_counter() if started is None else started
    config = TunePIDConfig() if config is None else config
    result = tune_pid(config, progress=progress, workers=workers, executor=executor)
    return _outputs(config, result, t0, time.perf_counter(), workers, executor, command)


def _outputs(
    config: TunePIDConfig,
    result: TunePIDResult,
    t0: float,
    t_report: float,
    workers: int | None,
    executor: Any,
    command: str | None,
) -> TunePIDOutputs:
    """The files of a tuned ``result``."""
    import numba

    from arm3dof._io import dumps_json
    from arm3dof.tuning._pid_gap import thesis_gap
    from arm3dof.tuning._pid_report import build_report, response_runs

    threads = workers if workers is not None else numba.get_num_threads()
    runs = response_runs(config, result.gains, result.design)
    found = versions()
    default_experiment = config.model == "thesis" and config.reference == "step" and config.disturbance == "none"
    plain = default_experiment and config.objective == "iae" and not config.robust and not config.design_genes
    timing: dict[str, Any] = {
        "kernel_load_seconds": result.warmup_seconds,
        "ga_seconds": result.ga_seconds,
        "simulations": result.simulations,
        "simulations_per_second": result.simulations / result.ga_seconds if result.ga_seconds > 0 else float("nan"),
        "workers": threads,
    }
    if executor is not None and hasattr(executor, "describe"):
        timing["backend"] = executor.describe()

    gap = thesis_gap(result.gains if plain else None)
    files = build_report(result, versions=found, timing=timing, gap=gap, runs=runs)
    timing["report_seconds"] = time.perf_counter() - t_report
    timing["total_seconds"] = time.perf_counter() - t0
    files["result.json"] = dumps_json(result_document(result, timing, found, command)).encode("utf-8")
    return TunePIDOutputs(result, files, timing)
