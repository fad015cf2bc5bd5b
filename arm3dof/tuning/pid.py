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
3. :func:`arm3dof.tuning._pid_report.build_report` writes ``report.md``,
   :mod:`arm3dof.tuning._pid_figures` draws its figures and :mod:`arm3dof.metrics` gives its
   step metrics (``tune-pid``: both in its report worker, a child process started before
   the GA, while step 2 runs), and :func:`result_document` is ``result.json``.

Every file comes back as bytes, so the caller (``tune-pid``, ``arm3dof report``) writes the
whole set at once (:func:`arm3dof._io.write_file_set`, in the order :data:`OUTPUT_FILES`).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, NamedTuple

from arm3dof.tuning._pid_ga import (
    PIDObjective,
    ProgressCallback,
    TunePIDConfig,
    TunePIDResult,
    genes_to_gains,
    tune_pid,
)
from arm3dof.tuning._pid_options import OUTPUT_FILES

if TYPE_CHECKING:
    from arm3dof._figure_process import FigureJob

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
    figure_process: bool | FigureJob = False,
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
    figure_process
        Draw the figures and compute the step metrics in a child process
        (:mod:`arm3dof._figure_process`) while this one computes the thesis gap, as
        ``tune-pid`` does: True starts the child here, before the GA, so that its imports
        (pyplot, python-control) overlap the GA (after it for a robust run, whose GA is
        long); ``tune-pid`` passes the
        :class:`~arm3dof._figure_process.FigureJob` it started before loading the simulator
        (this call sends its request and closes it). The images and the numbers are the same
        either way; where no child can run, or it fails, they are made here.
        ``timing["figures"]`` says where they were made.

    Returns
    -------
    TunePIDOutputs
        ``(result, files, timing)``.
    """
    t0 = time.perf_counter() if started is None else started
    config = TunePIDConfig() if config is None else config
    # the child process making the figures and metrics, if any; a robust run's GA is long, its child starts after it
    job = None if isinstance(figure_process, bool) else figure_process
    if figure_process is True and not config.robust:
        job = _start_worker()
    try:
        result = tune_pid(config, progress=progress, workers=workers, executor=executor)
        t_report = time.perf_counter()
        if figure_process is True and config.robust:
            job = _start_worker()
        return _outputs(config, result, job, t0, t_report, workers, executor, command)
    finally:
        if job is not None:
            job.close()


def _start_worker() -> FigureJob | None:
    """The report worker (figures and step metrics in a child process), or None where none can run."""
    from arm3dof import _figure_process
    from arm3dof.tuning import _pid_figures

    return _figure_process.start(_pid_figures.__file__, metrics=True)


def _outputs(
    config: TunePIDConfig,
    result: TunePIDResult,
    job: FigureJob | None,
    t0: float,
    t_report: float,
    workers: int | None,
    executor: Any,
    command: str | None,
) -> TunePIDOutputs:
    """The files of a tuned ``result``; ``job`` (if not None) makes the figures and metrics."""
    import numba

    from arm3dof._io import dumps_json
    from arm3dof.metrics import run_record
    from arm3dof.tuning._pid_gap import thesis_gap
    from arm3dof.tuning._pid_report import build_report, figure_inputs, metric_runs, render_figures, response_runs

    threads = workers if workers is not None else numba.get_num_threads()
    runs = response_runs(config, result.gains, result.design)
    if job is not None:  # first, so that the child draws while this process computes the gap
        job.send(*figure_inputs(result, runs), runs={name: run_record(r) for name, r in metric_runs(runs).items()})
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

    def figures() -> tuple[dict[str, bytes], dict[str, Any] | None]:
        images = job.result() if job is not None else None
        if images is not None:
            timing["figures"] = "child process"
            return images, job.metrics
        timing["figures"] = "in process" + (f" (the child process failed: {job.error})" if job is not None else "")
        return render_figures(result, runs), None

    gap = thesis_gap(result.gains if plain else None)
    files = build_report(result, versions=found, timing=timing, gap=gap, runs=runs, figures=figures)
    timing["report_seconds"] = time.perf_counter() - t_report
    timing["total_seconds"] = time.perf_counter() - t0
    files["result.json"] = dumps_json(result_document(result, timing, found, command)).encode("utf-8")
    return TunePIDOutputs(result, files, timing)
