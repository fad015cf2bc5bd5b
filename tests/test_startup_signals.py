"""Issue 33 class 9: Ctrl-C or SIGTERM while a program imports ends it with one line (130, 143), no traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _child(code: str, argv0: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": ROOT + os.pathsep + os.environ.get("PYTHONPATH", "")}
    script = f"import sys; sys.argv[0] = {argv0!r}\n" + textwrap.dedent(code)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=120)


@pytest.mark.parametrize("sig, rc, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_a_signal_while_a_command_imports_is_one_line(sig, rc, word):
    """The signal arrives after the package's first import, while the command's module is still being imported."""
    proc = _child(
        f"""
        import os, signal
        import arm3dof
        os.kill(os.getpid(), {int(sig)})
        import arm3dof.commands.tune_pid
        print("not reached")
        """,
        "tune-pid",
    )
    assert proc.returncode == rc, proc.stderr
    assert proc.stderr == f"tune-pid: {word}; no result written\n"
    assert "not reached" not in proc.stdout


def test_the_command_itself_still_gets_keyboard_interrupt():
    """Once run_command runs, Ctrl-C is Python's KeyboardInterrupt again (cleanup runs), then held again."""
    proc = _child(
        """
        import os, signal
        from arm3dof.commands._cli import run_command
        def body():
            os.kill(os.getpid(), signal.SIGINT)
        print(run_command("arm3dof x", body))
        print(signal.getsignal(signal.SIGINT).__module__)
        """,
        "arm3dof",
    )
    assert proc.stdout.split() == ["130", "arm3dof._startup"], proc.stderr
    assert proc.stderr == "arm3dof x: interrupted; no result written\n"


def test_a_library_import_changes_no_handler():
    proc = _child(
        """
        import signal
        import arm3dof
        print(signal.getsignal(signal.SIGINT) is signal.default_int_handler, signal.getsignal(signal.SIGTERM) == 0)
        """,
        "myscript.py",
    )
    assert proc.stdout.split() == ["True", "True"], proc.stderr
