"""``arm3dof tune-mpc``: search the MPC law's natural frequency omega0 under a torque bound.

Examples::

    arm3dof tune-mpc                                  # the largest omega0 under the 40 N m limit
    arm3dof tune-mpc --budget pidga                   # ... within the thesis's PIDGA torques
    arm3dof tune-mpc --budget runs/pid/result.json    # ... within a tune-pid result's torques
    arm3dof tune-mpc --grid 1 4 7 7.5 10 --json       # the thesis's Table 4.1 grid, JSON on stdout

The method is :mod:`arm3dof.tuning.mpc`'s (a sweep, the bound, a bracketing search of the
edge). This command checks the options (``--xi`` >= 1/sqrt(2), the grid, the budget file)
before any work, runs :func:`arm3dof.tuning.mpc.tune` and :func:`arm3dof.tuning.mpc.report` and writes the files into
``--out`` (default ``arm3dof-out/tune-mpc`` under the current folder): ``peak_torque.png``, ``report.md`` and
``result.json`` (last), each atomically. Bad input exits with code 2 and one line on stderr;
a search that finds no edge still writes its report and exits with code 1.
"""

from __future__ import annotations

import argparse
import math
import sys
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
    non_negative_int,
    positive_float,
    run_command,
)
from arm3dof.control import XI_MIN, PIDController, mpc_parameters
from arm3dof.control.base import load_pid_gains
from arm3dof.model.disturbance import DISTURBANCE_NAMES
from arm3dof.model.dynamics import MODEL_NAMES
from arm3dof.tuning.mpc import DEFAULT_GRID, OUTPUT_FILES, TuneConfig, report, tune

__all__ = ["DEFAULT_OUT", "main"]

PROG = "arm3dof tune-mpc"
DEFAULT_OUT = "arm3dof-out/tune-mpc"  # never reports/: only `arm3dof report` writes there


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
    p.add_argument("--xi", type=float, default=0.74, help="damping ratio, >= 1/sqrt(2) (default 0.74)")
    p.add_argument("--torque-limit", type=positive_float, default=40.0, help="plant torque limit [N m] (default 40)")
    p.add_argument("--budget", default="limit", help="limit | pidga | FILE (a tune-pid result.json); default limit")
    p.add_argument(
        "--grid",
        nargs="+",
        default=None,
        help=f"omega0 values of the sweep [rad/s] (space or comma separated; default {' '.join(f'{g:g}' for g in DEFAULT_GRID)})",
    )
    p.add_argument(
        "--model", choices=sorted(MODEL_NAMES), default="thesis", help="plant and nominal model (default thesis)"
    )
    p.add_argument(
        "--reference",
        choices=("step", "ramp", "sine"),
        default="step",
        help="test signal of the sweep (default step, the thesis's; ramp, sine: thesis Figs. 5.21, 5.20)",
    )
    p.add_argument(
        "--disturbance", choices=list(DISTURBANCE_NAMES), default="none", help="thesis section 5.3 (default none)"
    )
    p.add_argument(
        "--horizon", type=positive_float, default=None, help="simulated time [s] (default: the experiment's)"
    )
    p.add_argument("--dt", type=positive_float, default=1e-3, help="integration step [s] (default 1e-3)")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seed of the noise disturbance (default 0)")
    p.add_argument(
        "--out",
        default=DefaultPath(DEFAULT_OUT),
        help=f"output directory (default {DEFAULT_OUT}, under the current folder)",
    )
    p.add_argument("--json", action="store_true", help="print result.json on stdout instead of the table")
    return p


def _run(argv: list[str] | None) -> int:
    args = _parser().parse_args(argv)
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
    return run_command(PROG, lambda: _run(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
