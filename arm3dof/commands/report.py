"""``arm3dof report``: regenerate ``reports/`` from one command, or check it.

Examples::

    arm3dof report                          # every section into the repository's reports/
    arm3dof report --only thesis --check    # regenerate the thesis tables elsewhere and compare
    arm3dof report --out /tmp/r --only tune-mpc

The sections and the comparison rules are :mod:`arm3dof.reports.build`'s. This command
checks the options before any work, optionally retrains the shipped RL policies
(``--retrain``, through ``arm3dof train-rl``), then either compares a fresh build with
``--out`` (:func:`arm3dof.reports.build.check_reports`; exit 1 on a difference, each printed
on a line) or writes the sections into ``--out``
(:func:`arm3dof.reports.build.write_reports`). Bad input exits with code 2 and one line on
stderr.
"""

from __future__ import annotations

import sys
from pathlib import Path

from arm3dof._io import read_json, swapped
from arm3dof.commands._cli import ArgumentParser, CommandError, Terminated, check_writable_dir, run_command
from arm3dof.limits import MAX_PLANTS
from arm3dof.reports.build import SECTIONS, check_inputs, check_reports, write_reports
from arm3dof.reports.check import SECTION_DIRS
from arm3dof.reports.controllers import RL_POLICIES
from arm3dof.reports.inputs import DEFAULT_OUT

__all__ = ["main"]

PROG = "arm3dof report"


def _parser() -> ArgumentParser:
    p = ArgumentParser(
        prog=PROG,
        description="Regenerate the reports/ folder from one command, or check (--check) that its numbers still "
        "come out.",
    )
    p.add_argument("--only", action="append", choices=SECTIONS, help="regenerate only this section (repeatable)")
    p.add_argument("--out", help="reports folder (default: the source checkout's reports/; needed outside a checkout)")
    p.add_argument("--check", action="store_true", help="regenerate into a temporary folder and compare with --out")
    p.add_argument(
        "--spot",
        type=int,
        metavar="K",
        help="with --check: the tournament re-runs K seeded plants per reference (instead of all 2200, about 15 CPU "
        "minutes) and compares them bit for bit with its committed outcomes.npz, from which its tables are rebuilt "
        "and compared in full",
    )
    p.add_argument("--retrain", action="store_true", help="retrain the shipped RL policy first (minutes)")
    p.add_argument("--n-plants", type=int, default=1000, help="Monte Carlo plants per controller (default 1000)")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="print no per-section progress nor the final line (--check still prints its differences and their count)",
    )
    return p


def _out(given: str | None) -> Path:
    """``--out``, or the checkout's ``reports/``: an installed package has no reports to regenerate or check."""
    if given is not None:
        return Path(given)
    if not (DEFAULT_OUT.parent / "pyproject.toml").is_file():
        raise CommandError(
            f"arm3dof is not run from a source checkout (no reports/ beside {str(DEFAULT_OUT.parent)!r}): "
            "give --out DIR"
        )
    return DEFAULT_OUT


def _retrain_argvs(out: Path) -> list[list[str]]:
    """Return the validated ``train-rl`` arguments that retrain every shipped policy into ``out/rl/<dir>``.

    The stored ``command`` string is never run: :func:`~arm3dof.commands.train_rl.argv_from_config`
    rebuilds the arguments from checked fields, with ``--out`` inside ``out``.
    """
    # lazy: not at report's start-up: --help and argument errors stay light
    from arm3dof.commands import train_rl

    argvs = []
    for sub in RL_POLICIES:  # validate every config before training anything
        folder = out / "rl" / sub
        if folder.is_symlink():  # the retrained policy would land in the link's target, outside --out
            raise CommandError(f"--retrain: {str(folder)!r} is a symbolic link; replace it with a folder")
        path = folder / "config.json"
        try:
            config = read_json(path)
        except ValueError as exc:
            raise CommandError(f"--retrain: {exc}") from None
        argvs.append(train_rl.argv_from_config(config, out / "rl" / sub))
    return argvs


def _retrain(argvs: list[list[str]]) -> int:
    # lazy: not at report's start-up: --help and argument errors stay light
    from arm3dof.commands import train_rl

    for argv in argvs:
        rc = train_rl.main(argv)
        if rc:
            return rc
    return 0


def _run(argv: list[str] | None) -> int:
    args = _parser().parse_args(argv)
    if not 1 <= args.n_plants <= MAX_PLANTS:
        raise CommandError(f"--n-plants must be between 1 and {MAX_PLANTS}, got {args.n_plants}")
    if args.spot is not None:
        if not args.check:
            raise CommandError("--spot is a mode of --check: add --check")
        if not 1 <= args.spot <= 200:
            raise CommandError(f"--spot must be between 1 and 200 (the plants every reference runs), got {args.spot}")
        if args.n_plants != 1000:
            raise CommandError(
                f"--spot checks the committed 1000-plant outcomes: leave --n-plants at 1000, got {args.n_plants}"
            )
    only = list(dict.fromkeys(args.only or SECTIONS))
    out = _out(args.out)
    if args.check and not out.exists():
        raise CommandError(f"--out {str(out)!r} does not exist: nothing to check against")
    if not args.check:
        check_writable_dir(out)
    argvs = _retrain_argvs(out) if args.retrain else []
    try:
        check_inputs(out, only)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    if args.retrain:
        rc = _retrain(argvs)
        if rc:
            return rc
    if args.check:
        diffs = check_reports(out, only, n_plants=args.n_plants, quiet=args.quiet, spot=args.spot)
        for d in diffs:
            print(d)
        print(f"report --check: {len(diffs)} difference(s) in {', '.join(only)}")
        return 1 if diffs else 0
    written: list[str] = []
    swaps = len(swapped())
    try:
        timing = write_reports(out, only, n_plants=args.n_plants, quiet=args.quiet, written=written)
    except (KeyboardInterrupt, Terminated) as exc:
        # a signal held over a section's swap is raised once that section is in place
        done = {p.name for p in swapped()[swaps:]}
        written += [n for n in only if n not in written and SECTION_DIRS.get(n, n) in done]
        kept = [name for name in only if name not in written]
        what = "interrupted" if isinstance(exc, KeyboardInterrupt) else "terminated"
        print(
            f"{PROG}: {what}; "
            + (f"written: {', '.join(written)}; " if written else "")
            + f"left as they were: {', '.join(kept)}",
            file=sys.stderr,
        )
        return 130 if isinstance(exc, KeyboardInterrupt) else 143
    if not args.quiet:
        print(f"report: wrote {', '.join(only)} into {out} in {sum(timing.values()):.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``arm3dof report`` (see the module docstring)."""
    return run_command(PROG, lambda: _run(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
