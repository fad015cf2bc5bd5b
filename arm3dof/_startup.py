"""Ctrl-C and SIGTERM while a command starts or ends: one line and exit 130 or 143, no traceback.

A command's own signal handling (``arm3dof.commands._cli.run_command``) begins only once its
module is imported, which takes a few tenths of a second (gymnasium, numpy); a Ctrl-C in
that window, or after the command has returned while the interpreter shuts down, would print
a ``KeyboardInterrupt`` traceback from an import. When the process is one of arm3dof's own
programs (the ``arm3dof`` and ``tune-pid`` scripts, ``python -m arm3dof.cli``), the package's
first import installs handlers that end it at once with one line; ``run_command`` puts the
usual ones back for the command itself (:func:`release`) and these again after it
(:func:`hold`). Imported as a library, the package changes no signal handler.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

__all__ = ["hold", "is_program", "release"]

#: the programs whose start-up is covered (console scripts, ``-m`` module names)
PROGRAMS = ("arm3dof", "tune-pid")
MODULES = ("arm3dof.cli", "arm3dof.commands.tune_pid")

_installed = False


def is_program() -> bool:
    """Whether this process runs one of arm3dof's programs (not a Python session importing the package)."""
    argv = getattr(sys, "orig_argv", [])
    if "-m" in argv[:-1] and argv[argv.index("-m") + 1] in MODULES:
        return True
    return bool(sys.argv) and os.path.basename(sys.argv[0]) in PROGRAMS


def _exit(signum: int, frame: object) -> None:
    name = os.path.basename(sys.argv[0]) if sys.argv and sys.argv[0] not in ("-m", "-c") else "arm3dof"
    word, code = ("interrupted", 130) if signum == signal.SIGINT else ("terminated", 143)
    try:
        sys.stderr.write(f"{name}: {word}; no result written\n")
        sys.stderr.flush()
    finally:
        os._exit(code)  # nothing has been written yet (or everything has): no cleanup to run


def hold() -> None:
    """Install the one-line exit for SIGINT and SIGTERM, if this process is an arm3dof program.

    A signal the parent set to be ignored (a background job's SIGINT) stays ignored.
    """
    global _installed
    if threading.current_thread() is not threading.main_thread() or not (_installed or is_program()):
        return
    for sig, usual in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL)):
        if signal.getsignal(sig) in (usual, _exit):
            signal.signal(sig, _exit)
    _installed = True


def release() -> bool:
    """Give the command Python's own handling back (KeyboardInterrupt); whether :func:`hold` had taken it."""
    if not _installed:
        return False
    taken = False
    for sig, usual in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL)):
        if signal.getsignal(sig) is _exit:
            signal.signal(sig, usual)
            taken = True
    return taken


hold()
