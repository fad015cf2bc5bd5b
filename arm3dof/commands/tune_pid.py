"""``tune-pid`` (also ``arm3dof tune-pid``): genetic-algorithm PID tuning, the thesis's PIDGA.

The thesis tuned the nine gains of feedback linearization + PID (eq. 4.32) with MATLAB
``ga`` over Simulink runs: population 40, 50 generations, bounds Kp in [0, 60],
Ki in [0, 3], Kd in [0, 15], fitness the IAE of the step response (section 4.4,
Appendix B). This command parses and checks the options into a
:class:`arm3dof.tuning.pid.TunePIDConfig`, runs :func:`arm3dof.tuning.pid.tune` (the GA with
pygad, each generation one batch of the compiled kernel), makes the files with
:func:`arm3dof.tuning.pid.report`, and writes and prints them.

Examples::

    tune-pid                                        # the thesis's PIDGA, seed 0
    tune-pid --seed 3 --out runs/pid3
    tune-pid --objective itae --kp-bounds 0 100 --torque-limit 30 --constraint reject
    tune-pid --max-overshoot 2 --max-settling 0.8   # stepinfo-like requirements, penalised
    tune-pid --disturbance noise --horizon 5        # one noise realisation for every run
    arm3dof simulate --controller pid --gains arm3dof-out/tune-pid/result.json

Outputs, in ``--out`` (default ``arm3dof-out/tune-pid`` under the current folder: every
command writes into ``arm3dof-out/<command>`` unless told otherwise, and only
``arm3dof report`` writes ``reports/``), written when the GA has finished and
all at once (each file atomically, ``result.json`` last; Ctrl-C before that leaves the
directory as it was):

* ``result.json``: ``gains`` {kp, ki, kd}, ``fitness`` (best cost, the IAE by default),
  ``history`` {best, mean} (cost per generation, 0 = initial population), ``config``,
  ``seed``, ``versions`` and ``timing``; everything but ``timing`` is the same, bit for
  bit, for two runs with the same options on the same machine;
* ``report.md`` with ``fitness.png``, ``joints.png``, ``torques.png`` and ``chi.png``.

Progress goes to stderr: a bar on a terminal, one line per generation otherwise, nothing
with ``--quiet``; the final summary goes to stdout. Bad input exits with code 2 and one
line on stderr before anything is simulated or written.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from arm3dof._io import write_result_set
from arm3dof.commands._cli import (
    ArgumentParser,
    CommandError,
    DefaultPath,
    check_writable_dir,
    non_negative_float,
    population_size,
    positive_float,
    positive_int,
    run_command,
    seed32,
    spread,
)
from arm3dof.distributed import make_executor
from arm3dof.tuning.pid import (
    CONSTRAINT_MODES,
    OBJECTIVES,
    OUTPUT_FILES,
    ROBUST_OBJECTIVES,
    THESIS_BOUNDS,
    TunePIDConfig,
    TunePIDResult,
    check_workers,
    report,
    tune,
)

__all__ = ["DEFAULT_OUT", "OUTPUT_FILES", "build_parser", "config_from_args", "main", "write_outputs"]

PROG = "tune-pid"
DEFAULT_OUT = "arm3dof-out/tune-pid"  # never reports/: only `arm3dof report` writes there
MODELS = ("thesis", "rigid_body")
REFERENCES = ("step", "ramp", "sine")
DISTURBANCES = ("none", "payload", "noise", "both")


def build_parser() -> ArgumentParser:
    """Build the parser of ``tune-pid`` (also ``arm3dof tune-pid``)."""
    p = ArgumentParser(
        prog=PROG,
        description="Tune the nine PID gains of feedback linearization + PID with a genetic algorithm "
        "(thesis section 4.4, Appendix B).",
    )
    ga = p.add_argument_group("genetic algorithm")
    ga.add_argument(
        "--population", type=population_size, default=40, help="candidates per generation, >= 2 (default 40)"
    )
    ga.add_argument("--generations", type=positive_int, default=50, help="generations, >= 1 (default 50)")
    ga.add_argument("--seed", type=seed32, default=0, help="seed of the GA and of the noise realisation (default 0)")
    ga.add_argument(
        "--bounds",
        type=non_negative_float,
        nargs=6,
        metavar=("KP_LO", "KP_HI", "KI_LO", "KI_HI", "KD_LO", "KD_HI"),
        help="bounds of the gains, the same on every joint (default 0 60 0 3 0 15, the thesis's)",
    )
    for gain in ("kp", "ki", "kd"):
        lo, hi = THESIS_BOUNDS[gain]
        ga.add_argument(
            f"--{gain}-bounds",
            type=non_negative_float,
            nargs=2,
            metavar=("LO", "HI"),
            help=f"bounds of {gain.capitalize()} alone (default {lo:g} {hi:g})",
        )
    ex = p.add_argument_group("experiment")
    ex.add_argument("--model", choices=MODELS, default="thesis", help="plant and linearizing model (default thesis)")
    ex.add_argument("--reference", choices=REFERENCES, default="step", help="test signal (default step)")
    ex.add_argument("--disturbance", choices=DISTURBANCES, default="none", help="thesis section 5.3 (default none)")
    ex.add_argument(
        "--horizon", type=positive_float, help="simulated time [s] (default 5; 10 for ramp, sine, disturbed)"
    )
    ex.add_argument("--dt", type=positive_float, default=1e-3, help="RK4 step [s] (default 0.001)")
    ex.add_argument("--objective", choices=OBJECTIVES, default="iae", help="cost to minimise (default iae, eq. 4.31)")
    co = p.add_argument_group("constraints (none by default, as the thesis)")
    co.add_argument("--torque-limit", type=positive_float, metavar="NM", help="bound on |applied torque| [N m], <= 40")
    co.add_argument("--max-overshoot", type=non_negative_float, metavar="PCT", help="overshoot bound [%% of the step]")
    co.add_argument("--max-settling", type=positive_float, metavar="S", help="2 %% settling-time bound [s]")
    co.add_argument("--constraint", choices=CONSTRAINT_MODES, help="how a violation is handled (default penalize)")
    co.add_argument("--penalty-weight", type=positive_float, help="penalty per unit of violation, in C0 (default 10)")
    rb = p.add_argument_group("robust tuning (over sampled plants, spec v1's disturbed 10 s step)")
    rb.add_argument("--plants", type=positive_int, metavar="N", help="score every candidate over N sampled plants")
    rb.add_argument("--plant-seed", type=seed32, default=1, help="seed of the tuning plants and their noise (1)")
    rb.add_argument("--mass-spread", type=spread, default=0.3, help="s_m: masses, pulse x U(1-s, 1+s) (0.3)")
    rb.add_argument("--friction-spread", type=spread, default=0.5, help="s_f: friction x U(1-s, 1+s) (0.5)")
    rb.add_argument(
        "--robust-objective", choices=ROBUST_OBJECTIVES, default="mean", help="score over the plants (default mean)"
    )
    rb.add_argument(
        "--friction-bounds",
        type=non_negative_float,
        nargs=2,
        metavar=("LO", "HI"),
        help="gene: fraction of the nominal viscous friction the linearization cancels, in [0, 1]",
    )
    rb.add_argument(
        "--clamp-bounds", type=positive_float, nargs=2, metavar=("LO", "HI"), help="gene: integrator clamp [rad s]"
    )
    rb.add_argument("--backend", choices=("local", "ray"), default="local", help="where the runs go (local)")
    rb.add_argument("--ray-address", metavar="HOST:PORT", help="join this Ray cluster (default: start one here)")
    run = p.add_argument_group("run")
    run.add_argument("--workers", type=positive_int, help="threads of the batch simulator (default: all cores)")
    run.add_argument(
        "--out",
        default=DefaultPath(DEFAULT_OUT),
        metavar="DIR",
        help=f"output directory (default {DEFAULT_OUT}, under the current folder)",
    )
    run.add_argument("--quiet", action="store_true", help="print nothing but the final summary")
    return p


def config_from_args(args: argparse.Namespace) -> TunePIDConfig:
    """Build a validated :class:`TunePIDConfig` from parsed options (raises CommandError / ValueError)."""
    bounds = dict(THESIS_BOUNDS)
    per_gain = [g for g in ("kp", "ki", "kd") if getattr(args, f"{g}_bounds") is not None]
    if args.bounds is not None:
        if per_gain:
            raise CommandError(f"--bounds cannot be combined with --{per_gain[0]}-bounds")
        b = args.bounds
        bounds = {"kp": (b[0], b[1]), "ki": (b[2], b[3]), "kd": (b[4], b[5])}
    for g in per_gain:
        bounds[g] = tuple(getattr(args, f"{g}_bounds"))
    has_constraints = any(v is not None for v in (args.torque_limit, args.max_overshoot, args.max_settling))
    if args.constraint is not None and not has_constraints:
        raise CommandError("--constraint needs a constraint: --torque-limit, --max-overshoot or --max-settling")
    if args.penalty_weight is not None and (not has_constraints or args.constraint == "reject"):
        raise CommandError("--penalty-weight applies to penalised constraints (--constraint penalize)")
    kw: dict[str, Any] = {}
    if args.penalty_weight is not None:
        kw["penalty_weight"] = args.penalty_weight
    robust_only = ("plant_seed", "mass_spread", "friction_spread", "robust_objective")
    if args.plants is None:
        defaults = {"plant_seed": 1, "mass_spread": 0.3, "friction_spread": 0.5, "robust_objective": "mean"}
        wrong = [f"--{n.replace('_', '-')}" for n in robust_only if getattr(args, n) != defaults[n]]
        if wrong:
            raise CommandError(f"{', '.join(wrong)} need --plants N")
    kw.update({n: getattr(args, n) for n in robust_only})
    if args.friction_bounds is not None:
        kw["friction_bounds"] = tuple(args.friction_bounds)
    if args.clamp_bounds is not None:
        kw["clamp_bounds"] = tuple(args.clamp_bounds)
    try:
        return TunePIDConfig(
            population=args.population,
            generations=args.generations,
            seed=args.seed,
            kp_bounds=bounds["kp"],
            ki_bounds=bounds["ki"],
            kd_bounds=bounds["kd"],
            horizon=args.horizon,
            dt=args.dt,
            model=args.model,
            reference=args.reference,
            disturbance=args.disturbance,
            objective=args.objective,
            torque_limit=args.torque_limit,
            max_overshoot=args.max_overshoot,
            max_settling=args.max_settling,
            constraint=args.constraint or "penalize",
            plants=args.plants,
            **kw,
        )
    except ValueError as exc:
        raise CommandError(str(exc).replace("_bounds", " bounds")) from None


class _Progress:
    """Per-generation progress on stderr: tqdm bar on a terminal, plain lines otherwise."""

    def __init__(self, total: int, quiet: bool) -> None:
        self.total = total
        self.bar = None
        self.enabled = not quiet
        if self.enabled and _terminal():
            try:  # tqdm comes with the "rl" extra; without it, plain lines
                from tqdm import tqdm
            except ImportError:  # pragma: no cover - tqdm is installed in the dev environment
                return
            self.bar = tqdm(total=total, desc=PROG, unit="gen", file=sys.stderr, leave=False, dynamic_ncols=True)

    def __call__(self, generation: int, best: float, mean: float, elapsed: float) -> None:
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(f"best {best:.5g}  mean {mean:.4g}", refresh=False)
            self.bar.update(1 if generation > 0 else 0)
        else:
            print(
                f"generation {generation:>3}/{self.total}  best {best:.6g}  mean {mean:.6g}  elapsed {elapsed:.2f} s",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _terminal() -> bool:
    """Tell whether stderr is a terminal with a known size (a 0 x 0 pseudo-terminal hides tqdm's bar)."""
    try:
        size = os.get_terminal_size(sys.stderr.fileno())
    except (OSError, ValueError, AttributeError):
        return False
    return sys.stderr.isatty() and size.columns > 0 and size.lines > 0


def write_outputs(out: str | os.PathLike, files: dict[str, bytes]) -> list[Path]:
    """Write ``files`` as ``out``'s result set in one swap (:func:`arm3dof._io.write_result_set`).

    An error, Ctrl-C or kill at any point leaves ``out`` with the old set or the new one;
    other files in ``out`` are kept.
    """
    return write_result_set(out, files, OUTPUT_FILES, command="tune-pid")


def _summary(result: TunePIDResult, total_seconds: float, written: list[Path] | None) -> str:
    cfg = result.config
    lines = [
        f"{PROG}: {f'{cfg.robust_objective} cost' if cfg.robust else cfg.objective.upper()} {result.fitness:.6g} after {cfg.generations} generations of "
        f"{cfg.population} ({result.simulations} simulations; GA {result.ga_seconds:.2f} s, "
        f"total {total_seconds:.2f} s)"
    ]
    for gain in ("kp", "ki", "kd"):
        lines.append(f"  {gain} = " + "  ".join(f"{v:.6g}" for v in result.gains[gain]))
    if result.robust is not None:
        r, d = result.robust, result.design
        lines.append(
            f"  over {r['plants']} tuning plants: spec v1 met on {100 * r['tuning_pass_rate']:.1f} %, mean IAE "
            f"{r['tuning_mean_iae']:.5g}; friction fraction {d['friction_fraction']:.4g}, "
            f"integrator clamp {d['integrator_limit']:.4g}"
        )
    if cfg.has_constraints:
        lines.append("  constraints: " + ("met" if result.violation == 0 else f"violated ({result.violation:.4g})"))
    if written:
        lines.append(f"wrote {written[0].parent}/{{{', '.join(p.name for p in written)}}}")
    return "\n".join(lines)


def _run(argv: list[str] | None, t0: float) -> int:
    args = build_parser().parse_args(argv)
    # Validate everything before simulating or writing anything.
    config = config_from_args(args)
    workers = check_workers(args.workers)
    out = check_writable_dir(args.out, own=OUTPUT_FILES, command="tune-pid")
    if args.ray_address is not None and args.backend != "ray":
        raise CommandError("--ray-address needs --backend ray")
    if args.backend == "ray" and not config.robust:
        raise CommandError("--backend ray distributes the runs over plants: it needs --plants N")

    executor = make_executor(args.backend, address=args.ray_address)  # an unreachable address fails here
    command = shlex.join([PROG, *(sys.argv[1:] if argv is None else argv)])
    progress = _Progress(config.generations, args.quiet)
    try:
        result = tune(config, progress=progress, workers=workers, executor=executor if config.robust else None)
    finally:
        progress.close()
        executor.close()
    files = report(result, started=t0, command=command if config.robust or config.design_genes else None)
    total = time.perf_counter() - t0
    try:
        written = write_outputs(out, files)
    except OSError as exc:
        raise CommandError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}") from None
    print(_summary(result, total, written))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``tune-pid``; returns the exit code (2 for bad input, 130 on Ctrl-C)."""
    t0 = time.perf_counter()
    return run_command(PROG, lambda: _run(argv, t0))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
