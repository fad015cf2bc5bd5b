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
"""

from __future__ import annotations

import math
import os
import signal
import socket
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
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

    def put(self, shared: Any) -> Any: ...

    def map(self, fn: TaskFunction, shared: Any, chunks: Sequence[Any]) -> list[Any]: ...

    def close(self) -> None: ...


class LocalExecutor:
    """The chunks run one after another in this process."""

    backend = "local"

    def put(self, shared: Any) -> Any:
        return shared

    def map(self, fn: TaskFunction, shared: Any, chunks: Sequence[Any]) -> list[Any]:
        return [fn(shared, chunk) for chunk in chunks]

    def close(self) -> None:
        return None

    def describe(self) -> dict[str, Any]:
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


def _connect(ray: Any, address: str | None, **kw: Any) -> None:
    """``ray.init``, its failures as one ValueError line (a missing auth token was a 42-line traceback)."""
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


def _run_task(fn: TaskFunction, shared: Any, chunk: Any, threads: int) -> Any:
    """What a Ray worker runs: the task function with numba limited to the task's CPUs."""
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
    """

    backend = "ray"

    def __init__(
        self,
        address: str | None = None,
        *,
        num_cpus: int | None = None,
        max_retries: int = 3,
        connect_timeout: float = 3.0,
    ) -> None:
        if isinstance(max_retries, bool) or not isinstance(max_retries, int) or max_retries < 0:
            raise ValueError(f"max_retries must be a non-negative integer, got {max_retries!r}")
        if address is not None:
            check_ray_address(address, connect_timeout)
        ray = _import_ray()
        self._ray = ray
        self.address = address
        self.max_retries = max_retries
        self._owns = not ray.is_initialized()
        if self._owns:
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "logging_level": "warning"}
            # Workers must import this very package (a source checkout on PYTHONPATH included).
            env = {k: os.environ[k] for k in ("PYTHONPATH",) if k in os.environ}
            if env:
                kw["runtime_env"] = {"env_vars": env}
            if address is None:
                kw["num_cpus"] = num_cpus
            with _keeping_sigterm_handler():
                _connect(ray, address, **kw)
        self._remote = ray.remote(num_cpus=1, max_retries=max_retries, retry_exceptions=False)(_run_task)

    def put(self, shared: Any) -> Any:
        return self._ray.put(shared)

    def map(self, fn: TaskFunction, shared: Any, chunks: Sequence[Any]) -> list[Any]:
        # Ctrl-C is held while the tasks are submitted (Ray's Python submission code, which a
        # KeyboardInterrupt could leave half done) and acted on after; while waiting, it stops
        # the wait, and the tasks still queued or running are cancelled so that the cluster's
        # CPUs are not kept busy on a batch nobody will read while the command cleans up.
        futures: list[Any] = []
        try:
            with _sigint_held():
                for chunk in chunks:
                    futures.append(self._remote.remote(fn, shared, chunk, 1))
            return self._ray.get(futures)
        except KeyboardInterrupt:
            for future in futures:
                try:
                    self._ray.cancel(future, force=True)
                except Exception:  # finished already, or the cluster is gone: nothing to cancel
                    pass
            raise

    def node_addresses(self) -> list[str]:
        """IP addresses of the cluster's live nodes."""
        return sorted({n["NodeManagerAddress"] for n in self._ray.nodes() if n.get("Alive")})

    def describe(self) -> dict[str, Any]:
        resources = self._ray.cluster_resources()
        return {
            "backend": "ray",
            "address": self.address,
            "cpus": float(resources.get("CPU", math.nan)),
            "nodes": self.node_addresses(),
            "max_retries": self.max_retries,
        }

    def close(self) -> None:
        if self._owns and self._ray.is_initialized():
            self._ray.shutdown()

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
