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
import tempfile
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

from arm3dof import _startup
from arm3dof._io import check_destination, swapped
from arm3dof.limits import check_steps as check

__all__ = [
    "ArgumentParser",
    "CommandError",
    "DefaultPath",
    "check_path",
    "check_steps",
    "check_writable_dir",
    "finite_float",
    "integer",
    "non_negative_float",
    "non_negative_int",
    "population_size",
    "positive_float",
    "positive_int",
    "run_command",
    "seed32",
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

    def error(self, message: str):
        raise CommandError(f"{self.prog}: {message}")


def run_command(prog: str, fn: Callable[[], int | None]) -> int:
    """Run ``fn``; turn bad input and failed file-system calls into one line on stderr and exit code 2.

    An ``OSError`` (a full disk, a file-size limit, a read-only or foreign folder) reaches
    here only after the result set's staging folder was removed, so the destination keeps
    its old set. Ctrl-C exits 130 and SIGTERM 143, each with one line saying which result
    sets, if any, were swapped in before it (:func:`arm3dof._io.swapped`); unfinished ones
    are removed and their destinations keep the old set.
    """
    held = _startup.release()  # the start-up's one-line exit, if this is an arm3dof program
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _terminate)
    mark = len(swapped())
    try:
        try:
            rc = fn()
        except (SystemError, RuntimeError) as exc:
            # A signal whose exception was raised inside C code (Ray's ray.get deserialising a
            # result) comes back wrapped: "returned a result with an exception set".
            signalled = _signal_cause(exc)
            if signalled is None:
                raise
            raise signalled from None
    except CommandError as exc:
        msg = str(exc)
        print(msg if msg.startswith(prog) else f"{prog}: error: {msg}", file=sys.stderr)
        return 2
    except (ValueError, TypeError) as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"{prog}: error: {_os_error(exc)}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # argparse's --help / --version
        return exc.code if isinstance(exc.code, int) else 0
    except (KeyboardInterrupt, Terminated) as exc:
        what = "interrupted" if isinstance(exc, KeyboardInterrupt) else "terminated"
        done = swapped()[mark:]
        if done:
            print(f"{prog}: {what} after writing {', '.join(map(str, done))}", file=sys.stderr)
        else:
            print(f"{prog}: {what}; no result written", file=sys.stderr)
        return 130 if isinstance(exc, KeyboardInterrupt) else 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if held:
            _startup.hold()  # and again while the interpreter shuts down
    return 0 if rc is None else int(rc)


def _signal_cause(exc: BaseException) -> BaseException | None:
    """Return the KeyboardInterrupt or Terminated that ``exc`` was raised from, if any."""
    seen = 0
    cause = exc.__cause__ or exc.__context__
    while cause is not None and seen < 20:
        if isinstance(cause, (KeyboardInterrupt, Terminated)):
            return cause
        cause, seen = cause.__cause__ or cause.__context__, seen + 1
    return None


def _os_error(exc: OSError) -> str:
    """One line for a failed file-system call: what failed, on which file, and the system's reason."""
    reason = exc.strerror or str(exc) or type(exc).__name__
    name = exc.filename if exc.filename is not None else None
    return f"cannot write or read {str(name)!r}: {reason}" if name is not None else reason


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


def seed32(text: str) -> int:
    """Parse a seed in [0, 2**32 - 1] (numpy's RandomState, which pygad seeds, takes 32-bit seeds)."""
    value = integer(text)
    if not 0 <= value <= 2**32 - 1:
        raise argparse.ArgumentTypeError(f"must be in [0, 2**32 - 1], got {text!r}")
    return value


def population_size(text: str) -> int:
    """Parse a GA's population: an integer >= 2."""
    value = positive_int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f"must be at least 2, got {text!r}")
    return value


def spread(text: str) -> float:
    """Parse a relative plant spread s in [0, 1) (parameters drawn as x U(1 - s, 1 + s)), for ``--*-spread``."""
    value = finite_float(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1), got {text!r}")
    return value


def three_floats(values: Sequence[float], name: str) -> tuple[float, float, float]:
    if len(values) != 3:
        raise CommandError(f"{name} takes three values (one per joint), got {len(values)}")
    return (values[0], values[1], values[2])


def check_steps(seconds: float, dt: float, seconds_option: str = "--seconds", dt_option: str = "--dt") -> int:
    """Refuse, before any work, a run longer than :data:`arm3dof.limits.MAX_STEPS` steps."""
    try:
        return check(seconds, dt, seconds_name=seconds_option, dt_name=dt_option)
    except ValueError as exc:
        raise CommandError(str(exc)) from None


#: Paths a result may not be written under (kernel interfaces, not storage).
FORBIDDEN_ROOTS = ("/proc", "/sys", "/dev")


def check_path(path: str | os.PathLike, option: str = "--out", *, file: bool = False) -> Path:
    """Reject a destination that cannot be a result's path; CommandError naming ``option`` and the value.

    Refused: the empty string, a name or path longer than the file system allows, a path
    under ``/proc``, ``/sys`` or ``/dev``, a dangling symbolic link, an existing non-folder
    (with ``file=True``: an existing folder), a mount point (it cannot be renamed), and a
    path whose parent (where the staging folder is made and the swap happens) or nearest
    existing ancestor is not a writable folder (tried: a folder made there and removed at once).
    """
    text = os.fspath(path)
    what = "file" if file else "folder"
    if not isinstance(text, str) or text.strip() == "":
        raise CommandError(f"{option} must name a {what}, got {text!r}")
    if "\0" in text:
        raise CommandError(f"{option} {text!r} contains a NUL character")
    p = Path(text)
    _check_lengths(p, option, text if len(text) <= 80 else text[:60] + f"...({len(text)} characters)")
    resolved = Path(os.path.realpath(p))
    for root in FORBIDDEN_ROOTS:
        if resolved == Path(root) or Path(root) in resolved.parents:
            raise CommandError(f"{option} {text!r} is under {root}, which holds no files to write results in")
    if p.is_symlink() and not p.exists():
        raise CommandError(f"{option} {text!r} is a symbolic link to {os.readlink(p)!r}, which does not exist")
    if file and (p.is_dir() or text.endswith(os.sep)):
        raise CommandError(f"{option} {text!r} is a directory; give a file name")
    if not file and p.exists() and not p.is_dir():
        raise CommandError(f"{option} {text!r} exists and is not a directory")
    if resolved.exists() and os.path.ismount(resolved):
        raise CommandError(f"{option} {text!r} is a mount point, which cannot be swapped; give a folder inside it")
    _check_writable(resolved.parent, option, text)
    return p


def _check_lengths(p: Path, option: str, shown: str) -> None:
    """Check the path and each of its names are within the file system's limits (read where the path would be)."""
    probe = Path(p.absolute().anchor)  # the deepest existing folder, walked down from the root
    for part in p.absolute().parts[1:]:
        if len(os.fsencode(part)) > 255 or not (probe / part).is_dir():
            break
        probe = probe / part
    try:
        name_max = os.pathconf(probe, "PC_NAME_MAX")
        path_max = os.pathconf(probe, "PC_PATH_MAX")
    except (OSError, ValueError):  # pragma: no cover
        name_max, path_max = 255, 4096
    if len(os.fsencode(str(p.absolute()))) >= path_max:
        raise CommandError(f"{option} {shown!r} is longer than the {path_max} bytes a path may have")
    for part in p.parts:
        if len(os.fsencode(part)) > name_max:
            raise CommandError(f"{option} {shown!r}: a name is longer than the {name_max} bytes the file system allows")


def _check_writable(parent: Path, option: str, text: str) -> None:
    """Check that the nearest existing folder at or above ``parent`` takes a new folder (made and removed at once)."""
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise CommandError(f"{option} {text!r} is not writable ({str(probe)!r} is not a writable folder)")
    try:  # access() cannot see an immutable folder, a read-only bind mount for root, or a full inode table
        os.rmdir(tempfile.mkdtemp(prefix=".arm3dof-probe-", dir=probe))
    except OSError as exc:
        raise CommandError(f"{option} {text!r} is not writable ({str(probe)!r}: {exc.strerror or exc})") from None


#: The result files of each command that writes a folder (``tests/test_result_folders.py`` keeps this
#: equal to each command's ``OUTPUT_FILES``): a folder holding another command's result is refused.
RESULT_FILES: dict[str, tuple[str, ...]] = {
    "simulate": ("trajectory.csv", "joints.png", "errors.png", "torques.png", "torque.png", "metrics.json"),
    "tune-pid": ("fitness.png", "joints.png", "torques.png", "chi.png", "report.md", "result.json"),
    "tune-mpc": ("peak_torque.png", "report.md", "result.json"),
    "robustness": ("robustness.json", "plants.csv", "cdf.png"),
    "train-rl": (
        "model.zip",
        "policy.npz",
        "vecnormalize.pkl",
        "training_curve.csv",
        "evaluations.csv",
        "training_curve.png",
        "training.json",
        "config.json",
    ),
    "evaluate": ("metrics.json",),  # and EXPERIMENT_{joints,errors,torques}.png
}
#: results written beside another command's on purpose: evaluate's plots in a policy folder
_BESIDE = {"evaluate": ("train-rl",), "train-rl": ("evaluate",)}


def _other_result(folder: Path, own: Callable[[str], bool], command: str) -> tuple[str, str] | None:
    """(file, command) of the first file in ``folder`` that is another command's result and not ``command``'s."""
    try:
        names = sorted(os.listdir(folder))
    except OSError:
        return None
    allowed = (command, *_BESIDE.get(command, ()))
    for name in names:
        writers = [other for other, files in RESULT_FILES.items() if name in files]
        if not own(name) and writers and not any(w in allowed for w in writers):
            return name, writers[0]
    return None


class DefaultPath(str):
    """An output folder the user did not give (an option's default): :func:`check_writable_dir` numbers it."""


def numbered_default(path: str | os.PathLike) -> Path:
    """Pick a default output folder no other run fills: ``PATH`` if new or empty, else ``PATH-2``, ``PATH-3``, ...

    A run without ``--out`` never replaces the result of another run (as rl-zoo3 numbers its
    log folders); a given ``--out`` is replaced as a set.
    """
    base = Path(path)
    for n in range(1, 10_000):
        candidate = base if n == 1 else base.with_name(f"{base.name}-{n}")
        if not candidate.exists() and not candidate.is_symlink():
            return candidate
        if candidate.is_dir() and not candidate.is_symlink() and not any(candidate.iterdir()):
            return candidate
    raise CommandError(f"{str(base)!r} and 9,999 numbered folders beside it are taken; give --out")


def check_writable_dir(path: str | os.PathLike, option: str = "--out", own=None, command: str = "") -> Path:
    """Check a command's output folder before any work and return the folder to write; create nothing.

    This is the one check of every command's output folder.

    :func:`check_path` (empty, too long, under ``/proc``, ``/sys`` or ``/dev``, a dangling
    link, not a folder, a mount point, parent not writable) and, given ``own`` (the
    command's output names, or a predicate on a name), :func:`arm3dof._io.check_destination`
    (other folders or too many other files in an existing ``--out``) and a folder holding
    another command's result (:data:`RESULT_FILES`: sets of two commands would merge).
    A :class:`DefaultPath` (the option was not given) picks :func:`numbered_default`. Raises
    :class:`CommandError`.
    """
    if isinstance(path, DefaultPath):
        path = numbered_default(path)
    p = check_path(path, option)
    if own is None:
        return p
    owns = own if callable(own) else (lambda name: name in own)
    real = Path(os.path.realpath(p))
    if command and real.is_dir():
        found = _other_result(real, owns, command)
        if found is not None:
            raise CommandError(
                f"{option} {os.fspath(path)!r} holds {found[0]!r}, a {found[1]} result; "
                f"give a new folder (results of two commands would merge)"
            )
    try:
        check_destination(path, own, command=command or "this command's", option=option)
    except ValueError as exc:
        raise CommandError(str(exc)) from None
    return Path(path)


def add_controller_argument(group, default: str | None, what: str = "control law") -> None:
    """Add ``--controller NAME``, whose choices are the controller registry's names.

    Each name is listed with its description in ``--help`` (:mod:`arm3dof.control.registry`).
    """
    # lazy: a command's --help and argument errors load no numba kernels
    from arm3dof.control import controller_names, controller_spec

    names = controller_names()
    listing = "; ".join(f"{n}: {controller_spec(n).description}" for n in names)
    group.add_argument(
        "--controller",
        choices=names,
        default=default,
        metavar="NAME",
        help=f"{what} (default {default or 'mpc, or the one whose options are given'}): {listing}",
    )


def controller_from_args(args: argparse.Namespace, default: str = "mpc") -> object:
    """Build the controller of ``--controller`` by its registered factory from the flags named by its options.

    Without ``--controller`` (None), the one controller whose own options are given is meant, else ``default``.
    A flag of another controller's options is an error naming it; ``--model`` (the nominal model) is general.
    """
    # lazy: a command's --help and argument errors load no numba kernels
    from arm3dof.control import controller_names, controller_spec, make_controller

    def given(names) -> list[str]:  # a flag left at None (or a switch left off) is not given
        return [n for n in names if n != "model" and getattr(args, n, None) not in (None, False)]

    specs = [controller_spec(n) for n in controller_names()]
    if args.controller is None:
        implied = [s.name for s in specs if given(s.options)]
        args.controller = implied[0] if len(implied) == 1 else default
    spec = controller_spec(args.controller)
    for other in specs:
        wrong = [f"--{o.replace('_', '-')}" for o in given(other.options) if o not in spec.options]
        if other.name != spec.name and wrong:
            verb = "applies" if len(wrong) == 1 else "apply"
            raise CommandError(f"{', '.join(wrong)} {verb} to --controller {other.name} only, not {spec.name}")
    options = {o: getattr(args, o) for o in spec.options if hasattr(args, o)}
    try:
        return make_controller(spec.name, **options)
    except (TypeError, ValueError) as exc:
        raise CommandError(str(exc)) from None
