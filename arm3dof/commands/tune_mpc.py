"""``arm3dof tune-mpc``: search the MPC law's natural frequency omega0 under a torque bound.

Examples::

    arm3dof tune-mpc                                  # the largest omega0 under the 40 N m limit
    arm3dof tune-mpc --budget pidga                   # ... within the thesis's PIDGA torques
    arm3dof tune-mpc --budget runs/pid/result.json    # ... within a tune-pid result's torques
    arm3dof tune-mpc --grid 1 4 7 7.5 10 --json       # the thesis's Table 4.1 grid, JSON on stdout
    arm3dof tune-mpc --plants 100                     # omega0 per joint, xi, friction fraction over 100 plants
    arm3dof tune-mpc --controller cmpc --plants 100   # the constrained MPC's weights, observer, friction

The method is :mod:`arm3dof.tuning.mpc`'s (a sweep, the bound, a bracketing search of the
edge). This command checks the options (``--xi`` >= 1/sqrt(2), the grid, the budget file)
before any work, runs :func:`arm3dof.tuning.mpc.tune` and :func:`arm3dof.tuning.mpc.report` and writes the files into
``--out`` (default ``arm3dof-out/tune-mpc`` under the current folder): ``peak_torque.png``, ``report.md`` and
``result.json`` (last), each atomically. Bad input exits with code 2 and one line on stderr;
a search that finds no edge still writes its report and exits with code 1.

With ``--plants N`` it tunes robustly instead (:func:`arm3dof.tuning.mpc.tune_robust`): the GA of
``tune-pid`` over the genes of ``--controller`` (``mpc``: omega0 per joint, xi and the friction
fraction; ``cmpc``: the log weights, observer gain and friction fraction, at ``--horizon-steps``
and ``--control-period``, one of each per run because the compiled law's memory depends on the
horizon and a batch runs one control period), every candidate scored on the same N plants as
``tune-pid --plants`` with the same ``--plant-seed``, objectives and penalties. It writes
``fitness.png``, ``report.md`` and ``result.json`` into ``--out`` (default
``arm3dof-out/tune-mpc-robust``, numbered when taken). The edge search's options (``--xi``,
``--budget``, ``--grid``, the experiment's) do not apply to it, and the robust ones need ``--plants``.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof._io import write_result_set
from arm3dof.commands._cli import (
    ArgumentParser,
    CommandError,
    DefaultPath,
    check_steps,
    check_writable_dir,
    finite_float,
    population_size,
    positive_float,
    positive_int,
    run_command,
    seed32,
    spread,
)
from arm3dof.control import XI_MIN, PIDController, mpc_parameters
from arm3dof.control.base import load_pid_gains
from arm3dof.model.disturbance import DISTURBANCE_NAMES
from arm3dof.model.dynamics import MODEL_NAMES
from arm3dof.tuning.mpc import (
    CONTROLLERS,
    DEFAULT_BOUNDS,
    DEFAULT_GRID,
    OUTPUT_FILES,
    ROBUST_OUTPUT_FILES,
    RobustMPCConfig,
    TuneConfig,
    report,
    robust_files,
    tune,
    tune_robust,
)

__all__ = ["DEFAULT_OUT", "main"]

PROG = "arm3dof tune-mpc"
DEFAULT_OUT = "arm3dof-out/tune-mpc"  # never reports/: only `arm3dof report` writes there
ROBUST_OUT = "arm3dof-out/tune-mpc-robust"
#: the edge search's options (dest -> the default the parser leaves): refused with --plants
_EDGE_ONLY = {"xi": None, "torque_limit": None, "budget": None, "grid": None, "model": None, "reference": None,
              "disturbance": None, "horizon": None, "dt": None, "json": False}  # fmt: skip
#: the robust tuner's options (dest -> the parser's default): they need --plants
_ROBUST_ONLY = {"plant_seed": 1, "mass_spread": 0.3, "friction_spread": 0.5, "robust_objective": "mean",
                "population": 40, "generations": 50, "workers": None, "backend": "local", "ray_address": None,
                "quiet": False, "horizon_steps": None, "control_period": None, "omega_bounds": None,
                "xi_bounds": None, "friction_bounds": None, "position_weight_bounds": None,
                "velocity_weight_bounds": None, "move_weight_bounds": None, "observer_bounds": None}  # fmt: skip
#: bounds option (dest) -> design variable
_BOUNDS = {"omega_bounds": "omega0", "xi_bounds": "xi", "friction_bounds": "friction_fraction",
           "position_weight_bounds": "position_weight", "velocity_weight_bounds": "velocity_weight",
           "move_weight_bounds": "move_weight", "observer_bounds": "observer_gain"}  # fmt: skip


def _print_human(doc: dict[str, Any]) -> None:
    print(
        f"{'omega0':>7} {'alpha':>8} {'beta':>7} {'p':>8} {'w':>10}   tau1 min/max      tau2 min/max      tau3 min/max"
    )
    for r in doc["sweep"]:
        taus = "  ".join(f"{r['tau_min'][j]:8.4f} {r['tau_max'][j]:8.4f}" for j in range(3))
        print(f"{r['omega0']:7g} {r['alpha']:8.4g} {r['beta']:7.4g} {r['p']:8.5f} {r['w']:10.4e}   {taus}")
    search = doc["metrics"]["search"]
    print(f"budget {np.round(doc['budget'], 4).tolist()} N m; search {search['status']}: {search['message']}")
    for w in search["warnings"]:
        print(f"note: {w}")
    if doc["omega0"] is not None:
        print(
            f"omega0 = {doc['omega0']:.3f} rad/s  p = {doc['p']:.6g} s  w = {doc['w']:.6g}  "
            f"alpha = {doc['alpha']:.6g}  beta = {doc['beta']:.6g}"
        )


def _grid(text: str) -> list[float]:
    out = []
    for part in text.replace(",", " ").split():
        try:
            out.append(positive_float(part))
        except argparse.ArgumentTypeError as exc:
            raise CommandError(f"{PROG}: argument --grid: {exc}") from None
    if not out:
        raise CommandError(f"{PROG}: argument --grid: empty value {text!r}")
    return out


def _parser() -> ArgumentParser:
    p = ArgumentParser(
        prog=PROG,
        description="Search the MPC law's natural frequency omega0 under a torque bound: the Table 4.1 sweep and "
        "the largest omega0 whose torques stay within the bound (--budget).",
    )
    p.add_argument("--xi", type=float, default=None, help="damping ratio, >= 1/sqrt(2) (default 0.74)")
    p.add_argument("--torque-limit", type=positive_float, default=None, help="plant torque limit [N m] (default 40)")
    p.add_argument("--budget", default=None, help="limit | pidga | FILE (a tune-pid result.json); default limit")
    p.add_argument(
        "--grid",
        nargs="+",
        default=None,
        help=f"omega0 values of the sweep [rad/s] (space or comma separated; default {' '.join(f'{g:g}' for g in DEFAULT_GRID)})",
    )
    p.add_argument(
        "--model", choices=sorted(MODEL_NAMES), default=None, help="plant and nominal model (default thesis)"
    )
    p.add_argument(
        "--reference",
        choices=("step", "ramp", "sine"),
        default=None,
        help="test signal of the sweep (default step, the thesis's; ramp, sine: thesis Figs. 5.21, 5.20)",
    )
    p.add_argument(
        "--disturbance", choices=list(DISTURBANCE_NAMES), default=None, help="thesis section 5.3 (default none)"
    )
    p.add_argument(
        "--horizon", type=positive_float, default=None, help="simulated time [s] (default: the experiment's)"
    )
    p.add_argument("--dt", type=positive_float, default=None, help="integration step [s] (default 1e-3)")
    p.add_argument(
        "--seed", type=seed32, default=0, help="seed of the noise disturbance; with --plants, of the GA (default 0)"
    )
    p.add_argument(
        "--out",
        default=DefaultPath(DEFAULT_OUT),
        help=f"output directory (default {DEFAULT_OUT}, under the current folder)",
    )
    p.add_argument("--json", action="store_true", help="print result.json on stdout instead of the table")
    _robust_arguments(p)
    return p


def _robust_arguments(p: ArgumentParser) -> None:
    """Add the options of robust tuning (``--plants N``), as ``tune-pid --plants``'s, and the genes' bounds."""
    rb = p.add_argument_group(
        "robust tuning (--plants N: a GA over sampled plants, spec v1's disturbed 10 s step, as tune-pid --plants)"
    )
    rb.add_argument(
        "--controller",
        default="mpc",
        metavar="NAME",
        help="the law tuned over plants: mpc (omega0 per joint, xi, friction fraction; default) or cmpc (the "
        "constrained MPC: log position/velocity/move weights per joint, observer gain, friction fraction)",
    )
    rb.add_argument("--plants", type=positive_int, metavar="N", help="score every candidate over N sampled plants")
    rb.add_argument("--plant-seed", type=seed32, default=1, help="seed of the tuning plants and their noise (1)")
    rb.add_argument("--mass-spread", type=spread, default=0.3, help="s_m: masses, pulse x U(1-s, 1+s) (0.3)")
    rb.add_argument("--friction-spread", type=spread, default=0.5, help="s_f: friction x U(1-s, 1+s) (0.5)")
    rb.add_argument(
        "--robust-objective", choices=("mean", "cvar", "pass"), default="mean", help="score over the plants (mean)"
    )
    rb.add_argument("--population", type=population_size, default=40, help="candidates per generation, >= 2 (40)")
    rb.add_argument("--generations", type=positive_int, default=50, help="generations, >= 1 (50)")
    mpc, cmpc = DEFAULT_BOUNDS["mpc"], DEFAULT_BOUNDS["cmpc"]
    for flag, name, table, what in (
        ("--omega-bounds", "omega0", mpc, "mpc: omega0 of every joint [rad/s]"),
        ("--xi-bounds", "xi", mpc, "mpc: xi, >= 1/sqrt(2)"),
        ("--friction-bounds", "friction_fraction", mpc, "fraction of the nominal viscous friction cancelled, in [0, 1]"),
        ("--position-weight-bounds", "position_weight", cmpc, "cmpc: w_q of every joint (gene: its log10)"),
        ("--velocity-weight-bounds", "velocity_weight", cmpc, "cmpc: w_v of every joint (gene: its log10)"),
        ("--move-weight-bounds", "move_weight", cmpc, "cmpc: w_dchi of every joint (gene: its log10)"),
        ("--observer-bounds", "observer_gain", cmpc, "cmpc: observer gain L, in [0, 1]"),
    ):  # fmt: skip
        lo, hi = table[name]
        rb.add_argument(
            flag, type=finite_float, nargs=2, metavar=("LO", "HI"), help=f"bounds of {what} (default {lo:g} {hi:g})"
        )
    rb.add_argument(
        "--horizon-steps",
        type=positive_int,
        help="cmpc: prediction horizon in control periods (default 25, ConstrainedMPC's); one per run, since the "
        "compiled law's memory and parameter sizes depend on it",
    )
    rb.add_argument(
        "--control-period",
        type=positive_float,
        metavar="S",
        help="cmpc: control period [s], a whole number of 1 ms steps (default 0.01, ConstrainedMPC's); one per "
        "run, since a batch of the sampled law runs one period",
    )
    rb.add_argument("--backend", choices=("local", "ray"), default="local", help="where the runs go (local)")
    rb.add_argument("--ray-address", metavar="HOST:PORT", help="join this Ray cluster (default: start one here)")
    rb.add_argument("--workers", type=positive_int, help="threads of the batch simulator (default: all cores)")
    rb.add_argument("--quiet", action="store_true", help="print nothing but the final summary")


def _given(args: argparse.Namespace, defaults: dict[str, Any]) -> list[str]:
    return [f"--{k.replace('_', '-')}" for k, v in defaults.items() if getattr(args, k) != v]


def _verb(flags: list[str], one: str, many: str) -> str:
    return f"{', '.join(flags)} {one if len(flags) == 1 else many}"


def _flag_message(text: str) -> str:
    """Rename a configuration's setting in ``text`` to the option that gives it."""
    for dest, name in _BOUNDS.items():
        text = text.replace(f"{name.replace('_', ' ')} bounds", f"--{dest.replace('_', '-')}")
    for name in ("horizon_steps", "control_period", "plants", "population", "generations"):
        if text.startswith(name):
            text = f"--{name.replace('_', '-')}" + text[len(name) :]
    return text


def _robust_config(args: argparse.Namespace) -> RobustMPCConfig:
    """Build a validated :class:`RobustMPCConfig` from parsed options (raises CommandError)."""
    edge = _given(args, _EDGE_ONLY)
    if edge:
        raise CommandError(_verb(edge, "applies", "apply") + " to the edge search, not to --plants (robust tuning)")
    bounds = {name: tuple(getattr(args, dest)) for dest, name in _BOUNDS.items() if getattr(args, dest) is not None}
    try:
        return RobustMPCConfig(
            controller=args.controller,
            plants=args.plants,
            population=args.population,
            generations=args.generations,
            seed=args.seed,
            plant_seed=args.plant_seed,
            mass_spread=args.mass_spread,
            friction_spread=args.friction_spread,
            robust_objective=args.robust_objective,
            bounds=bounds,
            horizon_steps=args.horizon_steps,
            control_period=args.control_period,
        )
    except ValueError as exc:
        raise CommandError(_flag_message(str(exc))) from None


def _progress(total: int, quiet: bool):
    def show(generation: int, best: float, mean: float, elapsed: float) -> None:
        if not quiet:
            print(
                f"generation {generation:>3}/{total}  best {best:.6g}  mean {mean:.6g}  elapsed {elapsed:.2f} s",
                file=sys.stderr,
                flush=True,
            )

    return show


def _run_robust(args: argparse.Namespace, argv: list[str] | None, t0: float) -> int:
    # lazy: the robust tuner's modules load when it runs: --help and argument errors stay light
    from arm3dof.distributed import make_executor
    from arm3dof.tuning.pid import check_workers

    config = _robust_config(args)
    try:
        workers = check_workers(args.workers)
    except ValueError as exc:
        raise CommandError(f"--workers: {exc}") from None
    if args.ray_address is not None and args.backend != "ray":
        raise CommandError("--ray-address needs --backend ray")
    out_arg = DefaultPath(ROBUST_OUT) if isinstance(args.out, DefaultPath) else args.out
    out = check_writable_dir(out_arg, own=ROBUST_OUTPUT_FILES, command="tune-mpc")
    executor = make_executor(args.backend, address=args.ray_address)  # an unreachable address fails here
    command = shlex.join(["tune-mpc", *(sys.argv[1:] if argv is None else argv)])
    try:
        result = tune_robust(
            config, progress=_progress(config.generations, args.quiet), workers=workers, executor=executor
        )
    finally:
        executor.close()
    files = robust_files(result, command=command, started=t0)
    try:
        write_result_set(out, files, ROBUST_OUTPUT_FILES, command="tune-mpc")
    except OSError as exc:
        raise CommandError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}") from None
    r = result.robust
    print(
        f"tune-mpc --controller {config.controller}: {config.robust_objective} cost {result.fitness:.6g} after "
        f"{config.generations} generations of {config.population} ({result.simulations} simulations; GA "
        f"{result.ga_seconds:.2f} s, total {time.perf_counter() - t0:.2f} s); over {r['plants']} tuning plants spec "
        f"v1 met on {100 * r['tuning_pass_rate']:.1f} %, mean IAE {r['tuning_mean_iae']:.5g}"
    )
    print(f"wrote {out}/{{{', '.join(ROBUST_OUTPUT_FILES)}}}")
    return 0


def _run(argv: list[str] | None, t0: float) -> int:
    args = _parser().parse_args(argv)
    if args.controller not in CONTROLLERS:
        raise CommandError(
            f"{PROG}: argument --controller: unknown controller {args.controller!r}; expected one of "
            f"{', '.join(CONTROLLERS)}"
        )
    if args.plants is not None:
        return _run_robust(args, argv, t0)
    robust = _given(args, _ROBUST_ONLY)
    if args.controller != "mpc":
        robust.insert(0, f"--controller {args.controller}")
    if robust:
        raise CommandError(_verb(robust, "needs", "need") + " --plants N (robust tuning)")
    for dest, default in (("xi", 0.74), ("torque_limit", 40.0), ("budget", "limit"), ("model", "thesis"),
                          ("reference", "step"), ("disturbance", "none"), ("dt", 1e-3)):  # fmt: skip
        if getattr(args, dest) is None:
            setattr(args, dest, default)
    if not math.isfinite(args.xi) or args.xi < XI_MIN:
        raise CommandError(f"--xi must be >= 1/sqrt(2) = {XI_MIN:.6f} (eq. 4.29), got {args.xi!r}")
    grid = DEFAULT_GRID if args.grid is None else tuple(g for text in args.grid for g in _grid(text))
    gains = None
    if args.budget not in ("limit", "pidga"):
        if not Path(args.budget).is_file():
            raise CommandError(f"--budget must be limit, pidga or a tune-pid result file; {args.budget!r} is none")
        gains = load_pid_gains(args.budget)
        PIDController(**gains)  # validates the gains before any work
    config = TuneConfig(
        xi=args.xi,
        torque_limit=args.torque_limit,
        budget=args.budget,
        model=args.model,
        reference=args.reference,
        disturbance=args.disturbance,
        horizon=args.horizon,
        dt=args.dt,
        seed=args.seed,
        grid=grid,
    )
    check_steps(config.experiment()["seconds"], args.dt, "--horizon")  # validates the horizon, too
    for omega0 in grid:  # every grid point gives finite MPC parameters
        try:
            mpc_parameters(omega0, args.xi)
        except ValueError as exc:
            raise CommandError(f"--grid {omega0:g} with --xi {args.xi:g}: {exc}") from None
    out = check_writable_dir(args.out, own=OUTPUT_FILES, command="tune-mpc")

    result = tune(config, gains)
    files = report(result)
    doc = result.to_dict()
    try:  # one result set, swapped in whole (arm3dof._io)
        write_result_set(out, {name: files[name] for name in OUTPUT_FILES}, OUTPUT_FILES, command="tune-mpc")
    except OSError as exc:
        raise CommandError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}") from None
    if args.json:
        sys.stdout.write(files["result.json"].decode("utf-8"))
    else:
        _print_human(doc)
    wrote = f"wrote {out / 'result.json'}, {out / 'report.md'}, {out / 'peak_torque.png'}"
    print(wrote, file=sys.stderr if args.json else sys.stdout)  # stdout stays one JSON document
    if doc["omega0"] is None:
        msg = doc["metrics"]["search"]["message"]
        print(f"{PROG}: no edge: {msg}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``arm3dof tune-mpc`` (see the module docstring)."""
    t0 = time.perf_counter()
    return run_command(PROG, lambda: _run(argv, t0))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
