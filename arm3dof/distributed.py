"""Chunked batch work, run in this process (``local``) or as Ray tasks (``ray``), with the same bits.

Method
------
1. The caller splits its work into **chunks** and writes one **task function**
   ``fn(shared, chunk) -> result``: a pure function of its arguments (controller vectors,
   plant parameters, disturbance tables; plain arrays in, plain arrays out), so the
   machine or process it runs on cannot change its result.
2. Data that every chunk reads (the plant set) is handed over once with
   :meth:`~LocalExecutor.put` (Ray: one ``ray.put`` into the object store, read zero-copy
   by every worker on a node); :meth:`~LocalExecutor.map` then runs
   ``fn(shared, chunk)`` for every chunk.
3. Results come back **in submission order** (``ray.get`` of the list of futures), so the
   caller concatenates the same arrays whichever backend ran them.

``local`` runs the chunks one after another in this process. ``ray`` submits each chunk as
a Ray task (one CPU each) to a running cluster (``address="HOST:PORT"``) or to a Ray
instance it starts on this machine. A worker process imports the package once and keeps
it, so the numba kernels load (from the on-disk cache, or compile) once per worker, not
once per task; a task whose worker dies is retried by Ray up to ``max_retries`` times
(tasks are pure, so a retry gives the same result). Exceptions raised by the task function
itself are not retried: they are bugs or bad input and come back to the caller.

While a batch runs, the executor probes the cluster's head (its GCS port) every
``poll`` seconds; a head that stops answering for ``head_timeout`` seconds (killed, its
machine gone) ends the batch with one :class:`ConnectionError` line instead of Ray's own
wait of 60 s and its C++ log. The messages Ray's driver prints about the cluster (a
worker died) go to stderr, and the workers' own output is not
forwarded (``log_to_driver=False``): stdout carries only the caller's output.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from typing import Any, Protocol

__all__ = [
    "BACKENDS",
    "Executor",
    "LocalExecutor",
    "RayExecutor",
    "check_ray_address",
    "make_executor",
    "parse_address",
]

BACKENDS = ("local", "ray")

TaskFunction = Callable[[Any, Any], Any]


class Executor(Protocol):
    """What :func:`make_executor` returns."""

    backend: str

    def put(self, shared: Any) -> Any:
        """Make ``shared`` available to every task once; return the handle to pass to :meth:`map`."""
        ...

    def map(self, fn: TaskFunction, shared: Any, chunks: Sequence[Any]) -> list[Any]:
        """Run ``fn(shared, chunk)`` for every chunk; return the results in submission order."""
        ...

    def close(self) -> None:
        """Release what the executor holds (a Ray connection it started)."""
        ...


class LocalExecutor:
    """The chunks run one after another in this process."""

    backend = "local"

    def put(self, shared: Any) -> Any:
        """Return ``shared`` itself: the tasks run in this process."""
        return shared

    def map(self, fn: TaskFunction, shared: Any, chunks: Sequence[Any]) -> list[Any]:
        """Run ``fn(shared, chunk)`` for each chunk in order, in this process."""
        return [fn(shared, chunk) for chunk in chunks]

    def close(self) -> None:
        """Do nothing: a local executor holds nothing."""
        return None

    def describe(self) -> dict[str, Any]:
        """Describe the executor for a result document (``{"backend": "local"}``)."""
        return {"backend": "local"}

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def parse_address(address: str) -> tuple[str, int]:
    """``"HOST:PORT"`` -> (host, port); ValueError naming the address otherwise."""
    if not isinstance(address, str) or ":" not in address:
        raise ValueError(f"Ray address must be HOST:PORT, got {address!r}")
    host, _, port_text = address.rpartition(":")
    host = host.strip("[]")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"Ray address must be HOST:PORT with a numeric port, got {address!r}") from None
    if not host or not 0 < port < 65536:
        raise ValueError(f"Ray address must be HOST:PORT with a port in 1..65535, got {address!r}")
    return host, port


#: HTTP/2's client connection preface and an empty SETTINGS frame (RFC 9113, section 3.4)
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
_H2_SETTINGS = 0x4


def check_ray_address(address: str, timeout: float = 3.0) -> tuple[str, int]:
    """Fail fast: the cluster's head (GCS) port must answer as a gRPC server within ``timeout`` seconds.

    A TCP connection alone is not enough: a port that accepts it but is not Ray made
    ``ray.init`` retry for 850 s. The GCS is a gRPC (HTTP/2) server, which answers a
    client's connection preface with a SETTINGS frame (RFC 9113, section 3.4); anything
    else, or silence, is reported. Raises ValueError naming the address, before any work.
    """
    host, port = parse_address(address)
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.settimeout(timeout)
            sock.sendall(_H2_PREFACE)
            header = b""
            while len(header) < 9:
                chunk = sock.recv(9 - len(header))
                if not chunk:
                    break
                header += chunk
    except TimeoutError:
        raise ValueError(f"the service at {address!r} does not answer as a Ray head within {timeout:g} s") from None
    except OSError as exc:
        raise ValueError(
            f"no Ray cluster answers at {address!r} within {timeout:g} s ({exc.strerror or exc})"
        ) from None
    if len(header) < 9 or header[3] != _H2_SETTINGS:
        raise ValueError(f"the service at {address!r} is not a Ray head (it does not speak gRPC)")
    return host, port


def _accepts(address: str, timeout: float) -> bool:
    """Whether ``HOST:PORT`` accepts a TCP connection within ``timeout`` seconds.

    The probe of a running batch: a killed head refuses at once, a machine that is gone
    times out; a live head under load still accepts (the kernel completes the handshake),
    so a slow cluster is not taken for a dead one.
    """
    host, port = parse_address(address)
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


#: Ray's settings for this driver, read by ``ray.init`` from the environment (a value the user
#: set is kept): ``ray.shutdown`` waited 5 s (Ray's default) to flush the driver's task events to
#: a head that was gone; and the notice that a task will be retried is published through the
#: head, so with the head gone its failure printed a C++ error line per task. Ray still retries
#: the task, and a worker's death is still reported (on stderr, :func:`_driver_messages_to_stderr`).
_DRIVER_SETTINGS = {
    "RAY_task_events_shutdown_flush_timeout_ms": "500",
    "RAY_enable_output_error_log_if_still_retry": "0",
}


@contextmanager
def _environment_defaults(values: dict[str, str]) -> Iterator[None]:
    """``os.environ.update(values)`` over a block, except the names the user set; put back after."""
    added = {k: v for k, v in values.items() if k not in os.environ}
    os.environ.update(added)
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


def _connect(ray: Any, address: str | None, **kw: Any) -> None:
    """Call ``ray.init``, its failures turned into one ValueError line instead of Ray's long tracebacks."""
    try:
        if address is not None:
            ray.init(address=address, **kw)
        else:  # "local": a new instance, never one found in Ray's temp files
            ray.init(address="local", **kw)
    except Exception as exc:  # Ray raises ConnectionError, RuntimeError, AuthenticationError, ...
        try:
            ray.shutdown()
        except Exception:  # pragma: no cover - nothing more to release
            pass
        where = f"the Ray cluster at {address!r}" if address is not None else "a local Ray instance"
        first = (str(exc).strip().splitlines() or [""])[0][:300]
        if type(exc).__name__ == "AuthenticationError":
            raise ValueError(
                f"{where} refused this client's authentication ({first}); set the cluster's token "
                "(RAY_AUTH_TOKEN or RAY_AUTH_TOKEN_PATH) where this command runs"
            ) from None
        raise ValueError(f"cannot connect to {where}: {type(exc).__name__}: {first}") from None


def _import_ray():
    try:
        import ray
    except ImportError:
        raise ValueError('the ray backend needs Ray: pip install "arm3dof[ray]"') from None
    return ray


@contextmanager
def _keeping_sigterm_handler() -> Iterator[None]:
    """Keep a SIGTERM handler the caller installed across ``ray.init``.

    ``ray.init`` (run in the main thread) replaces SIGTERM's handler with its own, which calls
    ``sys.exit(15)`` (``ray/_private/worker.py``). A command's handler
    (:func:`arm3dof.commands._cli.run_command`: clean up, one line, exit 143) would be lost for
    the rest of the run. A handler written in Python is put back; where there was none
    (``SIG_DFL``, ``SIG_IGN``, or one set outside Python), Ray's stays, as Ray means it to.
    """
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGTERM) if main else None
    try:
        yield
    finally:
        if callable(previous):
            signal.signal(signal.SIGTERM, previous)


@contextmanager
def _sigint_held() -> Iterator[None]:
    """Hold Ctrl-C over a block (main thread only) and deliver it to the previous handler after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[Any] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if received and callable(previous):
            previous(signal.SIGINT, received[0])  # Python's default raises KeyboardInterrupt here


@contextmanager
def _driver_messages_to_stderr() -> Iterator[None]:
    """Ray's driver messages (``(raylet) A worker died or was killed ...``) on stderr, not stdout.

    Ray prints the cluster's error messages from a thread of the driver with
    ``ray._private.worker.print_to_stdstream``, to ``sys.stdout`` (``is_err`` False), whatever
    ``log_to_driver`` says: they landed ahead of ``robustness --json``'s document. The function
    is looked up by name at every call, so it is replaced while the block runs by one that
    prints the same lines to stderr. Where a Ray version has no such function, nothing
    changes (``tests/test_ray_cluster_faults.py`` then fails on the stray lines).
    """
    try:
        from ray._private import worker as ray_worker
    except ImportError:  # pragma: no cover - Ray is imported before this runs
        yield
        return
    original = getattr(ray_worker, "print_to_stdstream", None)
    if original is None or getattr(original, "_arm3dof_to_stderr", False):
        yield  # not this Ray's layout, or an outer executor redirects already
        return

    def to_stderr(data: dict[str, Any], *args: Any, **kw: Any) -> Any:
        return original({**data, "is_err": True}, *args, **kw)

    to_stderr._arm3dof_to_stderr = True  # type: ignore[attr-defined]
    ray_worker.print_to_stdstream = to_stderr
    try:
        yield
    finally:
        if ray_worker.print_to_stdstream is to_stderr:
            ray_worker.print_to_stdstream = original


def _run_task(fn: TaskFunction, shared: Any, chunk: Any, threads: int) -> Any:
    """Run the task function on a Ray worker with numba limited to the task's CPUs."""
    try:
        import numba

        if numba.get_num_threads() != threads:  # (ignore: numba's config attributes are set at run time)
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    except ImportError:  # pragma: no cover - numba is a dependency
        pass
    return fn(shared, chunk)


class RayExecutor:
    """The chunks run as Ray tasks, one CPU each, results in submission order.

    Parameters
    ----------
    address
        ``"HOST:PORT"`` of a running cluster's head (``ray start --head --port PORT``);
        None starts a Ray instance on this machine (stopped by :meth:`close`).
    num_cpus
        CPUs of the instance started here (None: all); ignored with ``address``.
    max_retries
        How often Ray resubmits a task whose worker process died.
    connect_timeout
        [s] how long the head may take to answer before the address is reported unreachable.
    head_timeout
        [s] how long the head may stop answering during a batch before :meth:`map` gives up
        with a :class:`ConnectionError` (Ray itself waits 60 s, then ends the process). A
        head restarted by GCS fault tolerance within this time is not noticed.
    poll
        [s] how often :meth:`map` checks the batch and probes the head.
    """

    backend = "ray"

    def __init__(
        self,
        address: str | None = None,
        *,
        num_cpus: int | None = None,
        max_retries: int = 3,
        connect_timeout: float = 3.0,
        head_timeout: float = 5.0,
        poll: float = 0.5,
    ) -> None:
        if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
            raise ValueError(f"max_retries must be a non-negative integer, got {max_retries!r}")
        for name, value in (("head_timeout", head_timeout), ("poll", poll)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < math.inf:
                raise ValueError(f"{name} must be a positive number of seconds, got {value!r}")
        if address is not None:
            check_ray_address(address, connect_timeout)
        ray = _import_ray()
        self._ray = ray
        self.address = address
        self.max_retries = max_retries
        self.head_timeout = float(head_timeout)
        self.poll = float(poll)
        self._lost: str | None = None  # why the head is taken for gone, once it is
        self._stack = ExitStack()
        self._stack.enter_context(_driver_messages_to_stderr())
        self._owns = not ray.is_initialized()
        if self._owns:
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "logging_level": "warning"}
            # Workers must import this very package (a source checkout on PYTHONPATH included).
            env = {k: os.environ[k] for k in ("PYTHONPATH",) if k in os.environ}
            if env:
                kw["runtime_env"] = {"env_vars": env}
            if address is None:
                kw["num_cpus"] = num_cpus
            with _keeping_sigterm_handler(), _environment_defaults(_DRIVER_SETTINGS):
                try:
                    _connect(ray, address, **kw)
                except BaseException:
                    self._stack.close()
                    raise
        self._gcs = address or ray.get_runtime_context().gcs_address
        self._remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_run_task)

    def put(self, shared: Any) -> Any:
        """Store ``shared`` in Ray's object store once; return its reference."""
        return self._ray.put(shared)

    def map(self, fn: TaskFunction, shared: Any, chunks: Sequence[Any]) -> list[Any]:
        """Run ``fn(shared, chunk)`` as one Ray task per chunk; return the results in submission order."""
        # Ctrl-C is held while the tasks are submitted (Ray's Python submission code, which a
        # KeyboardInterrupt could leave half done) and acted on after; while waiting, it stops
        # the wait, and the tasks still queued or running are cancelled so that the cluster's
        # CPUs are not kept busy on a batch nobody will read while the command cleans up.
        # Submitting the first task exports the task function to the head: with the head gone
        # that blocked for 60 s and ended the process from Ray's C++ code, so check it first.
        self._require_head(f"before a batch of {len(chunks)} tasks was submitted")
        futures: list[Any] = []
        try:
            with _sigint_held():
                for chunk in chunks:
                    futures.append(self._remote.remote(fn, shared, chunk, 1))
            self._wait(futures)
            return self._ray.get(futures)
        except KeyboardInterrupt:
            for future in futures:
                try:
                    self._ray.cancel(future, force=True)
                except Exception:  # finished already, or the cluster is gone: nothing to cancel
                    pass
            raise

    def _wait(self, futures: list[Any]) -> None:
        """Until every future is ready, probing the head each :attr:`poll` s; ConnectionError once it is gone."""
        pending = list(futures)
        silent: float | None = None
        while True:
            _, pending = self._ray.wait(pending, num_returns=len(pending), timeout=self.poll, fetch_local=False)
            if not pending:
                return
            silent = self._probe(silent, f"with {len(pending)} of {len(futures)} tasks unfinished")

    def _probe(self, silent: float | None, when: str) -> float | None:
        """One probe of the head: None if it answers, else since when it has not; past :attr:`head_timeout`, ConnectionError."""
        if _accepts(self._gcs, timeout=min(1.0, self.head_timeout)):
            return None
        now = time.monotonic()
        silent = now if silent is None else silent
        if now - silent >= self.head_timeout:
            self._lost = (
                f"the Ray cluster's head at {self._gcs!r} stopped answering for {self.head_timeout:g} s {when} "
                "(it was stopped, or its machine is gone)"
            )
            raise ConnectionError(self._lost)
        return silent

    def _require_head(self, when: str) -> None:
        """Return once the head accepts a connection; ConnectionError if it does not for :attr:`head_timeout` s."""
        if self._lost is not None:
            raise ConnectionError(self._lost)
        silent = self._probe(None, when)
        while silent is not None:
            time.sleep(self.poll)
            silent = self._probe(silent, when)

    def node_addresses(self) -> list[str]:
        """IP addresses of the cluster's live nodes."""
        self._require_head("when its nodes were asked for")  # the head answers; blocked for 60 s if gone
        return sorted({n["NodeManagerAddress"] for n in self._ray.nodes() if n.get("Alive")})

    def describe(self) -> dict[str, Any]:
        """Describe the cluster for a result document: address, CPUs, live nodes, task retries."""
        self._require_head("when its resources were asked for")
        resources = self._ray.cluster_resources()
        return {
            "backend": "ray",
            "address": self.address,
            "cpus": float(resources.get("CPU", math.nan)),
            "nodes": self.node_addresses(),
            "max_retries": self.max_retries,
        }

    def close(self) -> None:
        """Shut Ray down if this executor started it (a cluster it joined is left running)."""
        try:
            if self._owns and self._ray.is_initialized():
                self._ray.shutdown()
        finally:
            self._stack.close()

    def __enter__(self) -> RayExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_executor(backend: str = "local", *, address: str | None = None, **kw: Any) -> LocalExecutor | RayExecutor:
    """``"local"`` or ``"ray"`` (``address``, ``num_cpus``, ``max_retries`` as :class:`RayExecutor`)."""
    if backend == "local":
        if address is not None:
            raise ValueError("a Ray address needs backend 'ray'")
        return LocalExecutor()
    if backend == "ray":
        return RayExecutor(address, **kw)
    raise ValueError(f"unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
