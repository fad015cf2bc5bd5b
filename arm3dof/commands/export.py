"""``arm3dof export``: write the arm as URDF or MJCF for other tools.

Examples::

    arm3dof export --format urdf --out arm3dof.urdf    # Pinocchio, PyBullet, robotics-toolbox
    arm3dof export --format mjcf --out arm3dof.xml     # MuJoCo
    arm3dof export --format mjcf --dt 0.0005 --out arm3dof.xml

The files describe the rigid-body model with the thesis's parameters (see
:mod:`arm3dof.export` for what each format cannot represent exactly; the files say it in
comments too). The file is written atomically; bad values exit with code 2 and one line on
stderr before anything is written.
"""

from __future__ import annotations

import sys
from pathlib import Path

from arm3dof._io import write_result_file
from arm3dof.commands._cli import ArgumentParser, CommandError, check_path, positive_float, run_command

PROG = "arm3dof export"

__all__ = ["build_parser", "main"]


def build_parser() -> ArgumentParser:
    """Build the parser of ``arm3dof export``."""
    # lazy: not at export's start-up: --help and argument errors stay light
    from arm3dof.export import FORMATS

    p = ArgumentParser(prog=PROG, description="Write the arm (rigid-body model, thesis parameters) as URDF or MJCF.")
    p.add_argument("--format", choices=FORMATS, required=True, help="urdf (Pinocchio, PyBullet) or mjcf (MuJoCo)")
    p.add_argument("--out", metavar="FILE", required=True, help="file to write")
    p.add_argument("--dt", type=positive_float, help="MJCF only: <option timestep> [s] (default 0.001)")
    return p


def _run(argv: list[str] | None) -> int:
    # lazy: not at export's start-up: --help and argument errors stay light
    from arm3dof.export import mjcf, urdf

    args = build_parser().parse_args(argv)
    if args.dt is not None and args.format != "mjcf":
        raise CommandError("--dt applies to --format mjcf only")
    out = Path(args.out)
    check_path(args.out, "--out", file=True)
    text = urdf() if args.format == "urdf" else mjcf(dt=1e-3 if args.dt is None else args.dt)
    try:
        write_result_file(out, text.encode("utf-8"))
    except OSError as exc:
        raise CommandError(f"cannot write --out {str(out)!r}: {exc.strerror or exc}") from None
    print(f"wrote {out} ({args.format})")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``arm3dof export``; returns the exit code (2 for bad input)."""
    return run_command(PROG, lambda: _run(argv))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
