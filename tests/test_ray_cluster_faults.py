"""Issue 33 class 8: stdout carries only our output during Ray runs, and a head killed mid-run is one line.

The first tests need no cluster (the head probe against a closed port, Ray's driver-message
printer). The last two start their own cluster on 127.0.0.1 as ``tests/test_robust_ray.py``
does (``ray start --head --node-ip-address 127.0.0.1``, a token of their own, in its own
process group) and end it by that group's id, never by ``ray stop``, which would stop every
Ray instance of the user on the machine.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from arm3dof import distributed

# Read by Ray when it is imported: with 0, "127.0.0.1" stays the loopback address.
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# --------------------------------------------------------------------------- no cluster


class _NeverReady:
    """A stand-in for the ``ray`` module whose tasks never finish."""

    def __init__(self) -> None:
        self.waits = 0

    def wait(self, pending, num_returns, timeout, fetch_local):
        self.waits += 1
        time.sleep(timeout)
        return [], list(pending)


def _waiting_executor(address: str, head_timeout: float) -> distributed.RayExecutor:
    ex = object.__new__(distributed.RayExecutor)  # no ray.init: only the wait loop is exercised
    ex._ray, ex._gcs, ex._lost = _NeverReady(), address, None
    ex.head_timeout, ex.poll = head_timeout, 0.05
    return ex


def test_a_head_that_stops_answering_ends_the_wait_with_one_line():
    address = f"127.0.0.1:{_free_port()}"  # nothing listens there: refused at once, like a killed GCS
    ex = _waiting_executor(address, head_timeout=0.3)
    with pytest.raises(ConnectionError, match=r"head at '127\.0\.0\.1:\d+' stopped answering for 0\.3 s") as info:
        ex._wait(["a", "b"])
    assert "2 of 2 tasks unfinished" in str(info.value) and "\n" not in str(info.value)
    assert ex._ray.waits >= 0.3 / 0.05 - 1  # it waited out the timeout, probing each poll
    with pytest.raises(ConnectionError, match="2 of 2 tasks unfinished"):  # a later batch: the same line, at once
        ex.map(print, None, [1])


def test_a_batch_is_not_submitted_to_a_head_that_is_gone():
    # The first task's submission exports the function to the head: with the head gone it
    # blocked for 60 s, then Ray's C++ code ended the process (exit 1, no line of ours).
    ex = _waiting_executor(f"127.0.0.1:{_free_port()}", head_timeout=0.2)
    ex._remote = None  # nothing may be submitted
    with pytest.raises(ConnectionError, match=r"stopped answering for 0\.2 s before a batch of 3 tasks was submitted"):
        ex.map(print, None, [1, 2, 3])
    for ask in (ex.describe, ex.node_addresses):
        with pytest.raises(ConnectionError, match="before a batch of 3 tasks"):
            ask()


def test_a_head_that_answers_keeps_the_wait_going():
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen(64)
        ex = _waiting_executor(f"127.0.0.1:{server.getsockname()[1]}", head_timeout=0.2)

        class Finishes(_NeverReady):
            def wait(self, pending, num_returns, timeout, fetch_local):
                super().wait(pending, num_returns, timeout, fetch_local)
                return (list(pending), []) if self.waits >= 12 else ([], list(pending))

        ex._ray = Finishes()
        ex._wait(["a"])  # 12 polls (0.6 s), three times head_timeout: the head answered each probe
        assert ex._ray.waits == 12 and ex._lost is None


@pytest.mark.parametrize("value", [0, -1.0, float("nan"), float("inf"), True, "5"])
def test_head_timeout_and_poll_are_checked(value):
    for name in ("head_timeout", "poll"):
        with pytest.raises(ValueError, match=f"{name} must be a positive number of seconds"):
            distributed.RayExecutor(**{name: value})


def test_rays_driver_messages_go_to_stderr(capsys):
    pytest.importorskip("ray")
    from ray._private import worker as ray_worker

    def message(n: str) -> dict:  # distinct words: Ray drops lines that differ only in numbers, for a while
        return {
            "lines": [f"A worker died or was killed while executing the {n} task"],
            "pid": "raylet",
            "is_err": False,
        }

    original = ray_worker.print_to_stdstream
    ray_worker.print_to_stdstream(message("first"), ignore_prefix=False)  # Ray's own: to stdout
    assert "first task" in capsys.readouterr().out
    with distributed._driver_messages_to_stderr():
        with distributed._driver_messages_to_stderr():  # nested: the outer one's stays
            ray_worker.print_to_stdstream(message("second"), ignore_prefix=False)
        ray_worker.print_to_stdstream(message("third"), ignore_prefix=False)
    captured = capsys.readouterr()
    assert captured.out == "" and "second task" in captured.err and "third task" in captured.err
    assert ray_worker.print_to_stdstream is original


def test_a_lost_head_during_tune_pid_is_not_logged_by_pygad(capsys):
    # pygad logs an exception of the fitness function with its traceback before raising it
    # again: a head killed during tune-pid --backend ray printed two tracebacks before the line.
    pytest.importorskip("pygad")
    from arm3dof.tuning.pid import TunePIDConfig, tune

    class LostHead(distributed.LocalExecutor):
        def map(self, fn, shared, chunks):
            raise ConnectionError("the Ray cluster's head at '127.0.0.1:1' stopped answering for 5 s")

    cfg = TunePIDConfig(population=4, generations=2, plants=3, friction_bounds=(0.0, 1.0), seed=2)
    with pytest.raises(ConnectionError, match="stopped answering"):
        tune(cfg, executor=LostHead())
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""


# --------------------------------------------------------------------------- a cluster each


def _session_pids(sid: int, address: str | None = None) -> list[int]:
    """Processes of session ``sid``, and (with ``address``) those whose command line names that GCS."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if os.getsid(int(entry.name)) == sid:
                    pids.append(int(entry.name))
                elif address and f"--gcs-address={address}".encode() in (entry / "cmdline").read_bytes():
                    pids.append(int(entry.name))
            except OSError:
                continue
    return pids


@contextmanager
def _cluster():
    """A head on 127.0.0.1 with 2 CPUs in a session of its own; yields (address, its ray start process)."""
    pytest.importorskip("ray")
    exe = shutil.which("ray") or str(Path(sys.executable).with_name("ray"))
    port = _free_port()
    auth = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    env = {**os.environ, **auth, "PYTHONPATH": str(ROOT)}
    cmd = [exe, "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port)]
    cmd += ["--num-cpus", "2", "--include-dashboard", "false", "--disable-usage-stats", "--block"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                distributed.check_ray_address(address, timeout=1.0)
                break
            except ValueError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"ray start did not come up at {address}") from None
                time.sleep(0.5)
        yield address, proc, env
    finally:
        # this cluster's processes only: its session (the workers the raylet started included)
        for sig, wait in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
            for pid in _session_pids(proc.pid, address):
                try:
                    os.kill(pid, sig)
                except OSError:
                    pass
            deadline = time.monotonic() + wait
            while _session_pids(proc.pid, address) and time.monotonic() < deadline:
                time.sleep(0.2)
                proc.poll()
        proc.wait(timeout=5)
        current = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
        if current.exists() and current.read_text().strip() == address:
            current.unlink()


#: a driver that runs ``robustness`` with a task that prints, and whose worker dies the first time
_NOISY_DRIVER = textwrap.dedent(
    """
    import functools, io, json, os, sys, threading
    from pathlib import Path

    import arm3dof.distributed as d

    MARKS = Path(sys.argv[1])
    seen = threading.Event()  # Ray's "(raylet) A worker died" message, on whichever stream

    class Watch(io.TextIOBase):
        def __init__(self, stream):
            self.stream = stream
        def write(self, text):
            if "A worker died" in text:
                seen.set()
            return self.stream.write(text)
        def flush(self):
            self.stream.flush()

    sys.stdout, sys.stderr = Watch(sys.stdout), Watch(sys.stderr)

    def noisy(fn, shared, chunk):
        print("a worker's line on stdout", flush=True)
        print("a worker's line on stderr", file=sys.stderr, flush=True)
        if not any(MARKS.iterdir()):  # the first task to run: its worker dies, Ray retries it
            (MARKS / str(os.getpid())).write_text("died")
            os._exit(1)
        return fn(shared, chunk)

    run, close = d.RayExecutor.map, d.RayExecutor.close
    d.RayExecutor.map = lambda self, fn, shared, chunks: run(self, functools.partial(noisy, fn), shared, chunks)

    def close_after_the_message(self):  # Ray prints it from a thread: wait for it before disconnecting
        seen.wait(60)
        (MARKS.parent / "nodes.json").write_text(json.dumps(self.node_addresses()))
        close(self)

    d.RayExecutor.close = close_after_the_message
    from arm3dof.commands import robustness

    sys.exit(robustness.main(sys.argv[2:]))
    """
)


def _run(cmd, env, cwd, timeout=240) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def test_json_on_stdout_stays_alone_while_a_worker_prints_and_dies(tmp_path):
    # Before: Ray's "(raylet) A worker died ..." and "... will be retried" lines, in colour,
    # came ahead of the document on stdout, and json.loads(stdout) failed.
    driver = tmp_path / "driver.py"
    driver.write_text(_NOISY_DRIVER)
    marks = tmp_path / "marks"
    marks.mkdir()
    with _cluster() as (address, _, env):
        cmd = [sys.executable, str(driver), str(marks), "--plants", "4", "--backend", "ray", "--ray-address", address]
        done = _run([*cmd, "--json"], env, tmp_path)
    assert done.returncode == 0, done.stderr
    doc = json.loads(done.stdout)  # the whole of stdout is the document
    assert doc["n_plants"] == 4 and done.stdout.startswith("{")
    assert json.loads((tmp_path / "nodes.json").read_text()) == ["127.0.0.1"]  # the loopback cluster only
    assert len(list(marks.iterdir())) == 1  # a worker did die, and its task was retried
    assert "A worker died" in done.stderr  # Ray's message: on stderr
    assert "a worker's line" not in done.stdout + done.stderr  # the workers' own output: not forwarded


def _titled(pid: int, title: bytes) -> bool:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().startswith(title)
    except OSError:
        return False


def _gcs_pid(sid: int, port: int) -> int:
    for pid in _session_pids(sid):
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if argv[0].endswith(b"gcs_server") and f"--gcs_server_port={port}".encode() in argv:
            return pid
    raise AssertionError(f"no GCS process of the test's cluster on port {port}")


def test_a_head_killed_mid_run_exits_2_with_one_line(tmp_path):
    # Before: Ray waited 60 s for the GCS, then printed its C++ log lines and exited 1.
    out = tmp_path / "out"
    with _cluster() as (address, head, env):
        cmd = [sys.executable, "-m", "arm3dof.cli", "robustness", "--plants", "1000", "--backend", "ray"]
        cmd += ["--ray-address", address, "--out", str(out)]
        proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        watchdog = threading.Timer(240, proc.kill)
        watchdog.start()
        try:
            first = proc.stderr.readline()  # printed once connected, before the plants are drawn
            assert "running" in first, first
            # The head is killed while the batch runs (a worker's title is the task's name): the
            # plants are drawn here first, and a head killed then ends the process from Ray's C++
            # code after its own 40-60 s (exit 1), which this process cannot catch.
            while not any(_titled(pid, b"ray::_run_task") for pid in _session_pids(head.pid, address)):
                assert proc.poll() is None, proc.stderr.read()
                time.sleep(0.2)
            os.kill(_gcs_pid(head.pid, int(address.rpartition(":")[2])), signal.SIGKILL)
            killed = time.monotonic()
            stdout, rest = proc.communicate(timeout=200)
            after = time.monotonic() - killed
        finally:
            watchdog.cancel()
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert proc.returncode == 2, first + rest
    assert rest.count("\n") == 1, rest  # one line of ours, no C++ log of Ray's
    assert rest.startswith(f"arm3dof robustness: error: the Ray cluster's head at '{address}' stopped answering")
    assert stdout == "" and not out.exists()
    print(f"exited {after:.1f} s after the GCS was killed")
