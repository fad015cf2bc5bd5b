"""Shared command-line plumbing of ``arm3dof/commands/``: one-line errors with exit code 2.

Every command parses with :class:`ArgumentParser` (which raises :class:`CommandError`
instead of printing usage and exiting) and runs its body through :func:`run_command`,
which turns bad input into one line on stderr and exit code 2, and Ctrl-C into 130. The
argument types (``positive_float`` and the rest) reject bad values while parsing, before
any work. Only ``arm3dof/commands/`` imports argparse (``tests/test_architecture.py``).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = [
    "ArgumentParser",
    "CommandError",
    "check_steps",
    "check_writable_dir",
    "finite_float",
    "integer",
    "non_negative_float",
    "non_negative_int",
    "positive_float",
    "positive_int",
    "run_command",
    "spread",
    "three_floats",
]


class CommandError(ValueError):
    """Bad input detected by a command: printed as one line, exit code 2."""


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that cleanup (``finally``) runs."""


def _terminate(signum, frame):
    raise Terminated


class ArgumentParser(argparse.ArgumentParser):
    """argparse that raises :class:`CommandError` instead of printing usage and exiting."""

    def error(self, message: str):  # type: ignore[override]
        raise CommandError(f"{self.prog}: {message}")


def run_command(prog: str, fn: Callable[[], int | None]) -> int:
    """Run ``fn``; turn bad input into one line on stderr and exit code 2.

    Ctrl-C exits 130 and SIGTERM 143, each with one line, after the staging folders of an
    unfinished result are removed (:mod:`arm3dof._io`); the destination keeps the old set.
    """
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        rc = fn()
    except CommandError as exc:
        msg = str(exc)
        print(msg if msg.startswith(prog) else f"{prog}: error: {msg}", file=sys.stderr)
        return 2
    except (ValueError, TypeError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # argparse's --help / --version
        return exc.code if isinstance(exc.code, int) else 0
    except KeyboardInterrupt:
        print(f"{prog}: interrupted; no result written", file=sys.stderr)
        return 130
    except Terminated:
        print(f"{prog}: terminated; no result written", file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0 if rc is None else int(rc)


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be non-negative, got {text!r}")
    return value


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text!r}")
    return value


def integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None


def non_negative_int(text: str) -> int:
    value = integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return value


def spread(text: str) -> float:
    """A relative plant spread s in [0, 1) (parameters drawn as x U(1 - s, 1 + s)), for ``--*-spread``."""
    value = finite_float(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1), got {text!r}")
    return value


def three_floats(values: Sequence[float], name: str) -> tuple[float, float, float]:
    if len(values) != 3:
        raise CommandError(f"{name} takes three values (one per joint), got {len(values)}")
    return tuple(values)  # type: ignore[return-value]


def check_steps(seconds: float, dt: float, seconds_option: str = "--seconds", dt_option: str = "--dt") -> int:
    """Refuse, before any work, a run longer than :data:`arm3dof.simulation.MAX_STEPS` steps."""
    from arm3dof.simulation import MAX_STEPS

    steps = seconds / dt
    if steps > MAX_STEPS:
        raise CommandError(
            f"{seconds_option} {seconds:g} at {dt_option} {dt:g} is {steps:.4g} steps; at most {MAX_STEPS} "
            f"(about {MAX_STEPS * 176 / 1e9:.2g} GB of trajectory) are simulated"
        )
    return round(steps)


def check_writable_dir(path: str | os.PathLike, option: str = "--out", own=None, command: str = "") -> Path:
    """The one check of every command's output folder, before any work; creates nothing.

    :func:`arm3dof._io.check_path` (empty, too long, under ``/proc``, ``/sys`` or ``/dev``,
    a dangling link, not a folder, not writable) and, given ``own`` (the command's output
    names, or a predicate on a name), :func:`arm3dof._io.check_destination` (other folders
    or too many other files in an existing ``--out``). Raises :class:`CommandError`.
    """
    from arm3dof._io import check_destination, check_path

    try:
        if own is None:
            return check_path(path, option)
        check_destination(path, own, command=command or "this command's", option=option)
        return Path(path)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
