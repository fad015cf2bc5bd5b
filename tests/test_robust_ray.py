"""``local`` and ``ray`` give the same bits, on a real Ray cluster started on 127.0.0.1 by the test.

The fixture runs ``ray start --head --node-ip-address 127.0.0.1 --port <free> --num-cpus 2
--include-dashboard false --block`` in its own process group, connects by address, and at
teardown ends that process group (the processes this test started, by their ids) rather
than ``ray stop``, which would stop every Ray instance of the user on the machine.
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

# Read by Ray when it is imported: with 0, "127.0.0.1" stays the loopback address instead of
# being replaced by this machine's network address (the client side of the setting).
os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
ray = pytest.importorskip("ray")

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _end_leftovers(gcs: str, wait: float = 10.0) -> None:
    """Workers of this test's cluster (their command line names its GCS) still alive: end them by pid."""
    deadline = time.monotonic() + wait
    while True:
        pids = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ")
                except OSError:
                    continue
                if f"--gcs-address={gcs}".encode() in cmdline:
                    pids.append(int(entry.name))
        if not pids or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass


@pytest.fixture(scope="module")
def cluster():
    exe = shutil.which("ray") or str(Path(sys.executable).with_name("ray"))
    port = _free_port()
    # Ray >= 2.61 authenticates every cluster with a token: one for this test only, in the
    # environment of the head and of the client (never the user's default token file).
    auth = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
    env = {**os.environ, **auth, "PYTHONPATH": str(ROOT)}
    saved = {k: os.environ.get(k) for k in auth}
    os.environ.update(auth)  # the client's side too
    cmd = [exe, "start", "--head", "--node-ip-address", "127.0.0.1", "--port", str(port)]
    cmd += ["--num-cpus", "2", "--include-dashboard", "false", "--disable-usage-stats", "--block"]
    log = subprocess.DEVNULL
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    address = f"127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=1):
                    break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"ray start did not come up at {address}") from None
                time.sleep(0.5)
        yield address
    finally:
        if ray.is_initialized():
            ray.shutdown()
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
        except OSError:  # the group is gone already
            pass
        _end_leftovers(f"127.0.0.1:{port}")
        # what `ray stop` would clean: Ray's pointer to the latest cluster, if it is ours
        current = Path(tempfile.gettempdir()) / "ray" / "ray_current_cluster"
        if current.exists() and current.read_text().strip() == f"127.0.0.1:{port}":
            current.unlink()
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _callers_sigterm(signum, frame):  # pragma: no cover - installed, never delivered
    raise AssertionError("SIGTERM was not expected")


#: SIGTERM's handler just after RayExecutor ran ray.init (see the executor fixture)
_SIGTERM_AFTER_INIT: dict[str, object] = {}


@pytest.fixture(scope="module")
def executor(cluster):
    from arm3dof.distributed import RayExecutor

    # ray.init replaces SIGTERM's handler with its own sys.exit(15); RayExecutor keeps the
    # caller's (a command's: clean up, exit 143). This process's own handler is put back after.
    before = signal.signal(signal.SIGTERM, _callers_sigterm)
    try:
        ex = RayExecutor(cluster, max_retries=2)
        _SIGTERM_AFTER_INIT["handler"] = signal.getsignal(signal.SIGTERM)
    finally:
        signal.signal(signal.SIGTERM, before)
    yield ex
    ex.close()
    if ray.is_initialized():
        ray.shutdown()


def test_connects_by_address_to_the_local_cluster(executor, cluster):
    assert executor.node_addresses() == ["127.0.0.1"]
    assert ray.get_runtime_context().gcs_address == cluster
    assert executor.describe()["cpus"] == 2.0


def test_ray_init_keeps_the_callers_sigterm_handler(executor):
    assert ray.is_initialized() and executor._owns  # the executor ran ray.init itself
    assert _SIGTERM_AFTER_INIT["handler"] is _callers_sigterm


def test_sigterm_handler_kept_only_where_the_caller_installed_one():
    from arm3dof.distributed import _keeping_sigterm_handler

    def rays(signum, frame):  # pragma: no cover - never delivered
        raise SystemExit(signum)

    before = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        with _keeping_sigterm_handler():  # no handler of the caller's: Ray's stays
            signal.signal(signal.SIGTERM, rays)
        assert signal.getsignal(signal.SIGTERM) is rays
        signal.signal(signal.SIGTERM, _callers_sigterm)
        with _keeping_sigterm_handler():
            signal.signal(signal.SIGTERM, rays)
        assert signal.getsignal(signal.SIGTERM) is _callers_sigterm
    finally:
        signal.signal(signal.SIGTERM, before)


def test_evaluation_local_equals_ray_bit_for_bit(executor):
    from arm3dof.control import PIDController
    from arm3dof.robust import evaluate_over_plants

    c = PIDController(kp=(80, 70, 60), ki=(1, 1, 1), kd=(12, 11, 10), integrator_limit=0.3)
    a = evaluate_over_plants(c, 9, 5, chunk_size=9)
    b = evaluate_over_plants(c, 9, 5, executor=executor, chunk_size=2)  # five tasks on two workers
    for key in ("iae", "overshoot", "settling_time", "peak_torque", "final_error", "meets_spec", "diverged"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert a.summary() == b.summary()
    assert b.backend["backend"] == "ray" and a.backend["backend"] == "local"


def test_robust_tuning_local_equals_ray_bit_for_bit(executor):
    from arm3dof.tuning.pid import TunePIDConfig, tune

    cfg = TunePIDConfig(population=4, generations=2, plants=3, friction_bounds=(0.0, 1.0), seed=2)
    a = tune(cfg)
    b = tune(cfg, executor=executor)
    assert a.gains == b.gains and a.design == b.design
    assert a.history_best == b.history_best and a.history_mean == b.history_mean
    assert a.robust == b.robust


def _dies_once(shared, chunk):
    """A task whose worker process dies the first time it runs a chunk (a marker file remembers)."""
    marker = Path(shared) / f"chunk{chunk}"
    if not marker.exists():
        marker.write_text("died")
        os._exit(1)
    return chunk * 10


def test_a_dead_worker_is_retried(executor, tmp_path):
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    assert executor.map(_dies_once, str(tmp_path), [1, 2, 3]) == [10, 20, 30]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chunk1", "chunk2", "chunk3"]


@pytest.mark.parametrize(
    ("signum", "code", "word"), [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")]
)
def test_a_signal_during_a_ray_run_cleans_up_with_its_exit_code(cluster, tmp_path, signum, code, word):
    # Before RayExecutor kept the command's handler, ray.init's sys.exit(15) took SIGTERM:
    # exit code 15, no line of ours, and Ray's stack dump on stderr. ray.init leaves SIGINT's
    # handler alone today; the second case holds it to that.
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "arm3dof.cli", "tune-pid", "--backend", "ray", "--ray-address", cluster]
    cmd += ["--plants", "4", "--generations", "1000", "--out", str(out)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    watchdog = threading.Timer(180, proc.kill)
    watchdog.start()
    try:
        seen = []
        for line in proc.stderr:  # one line per generation without a terminal
            seen.append(line)
            if line.startswith("generation"):
                break
        assert seen and seen[-1].startswith("generation"), "".join(seen)  # the loop stops at the first
        proc.send_signal(signum)
        stdout, rest = proc.communicate(timeout=120)
    finally:
        watchdog.cancel()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = "".join(seen) + rest
    assert proc.returncode == code, err
    assert err.endswith(f"tune-pid: {word}; no result written\n"), err
    assert stdout == ""
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no staging folder left either
