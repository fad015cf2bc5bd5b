"""A report's figures and metrics, made in a child process while the caller goes on.

After its GA, ``tune-pid`` has three pieces of work left: the thesis-gap analysis, the step
metrics (python-control, whose import alone takes about a second of one core) and four
figures (matplotlib), on two cores. :class:`FigureJob` spawns ``python -I`` on a *renderer*:
a module of this package that imports only the standard library, numpy and matplotlib
(such as :mod:`arm3dof.tuning._pid_figures`), and, with ``metrics=True``, on
:mod:`arm3dof.metrics` too (the standard library, numpy and python-control). The child
loads them by path, without importing ``arm3dof`` (whose kernels need numba), calls their
``_preload()`` (pyplot; python-control) and then waits for its request. ``tune-pid``
starts it before it loads the simulator, so that these imports run on the core the
command's own imports and kernel load leave idle; the command sends the request when its
GA is done (:meth:`FigureJob.send`), computes the thesis gap meanwhile and picks up the PNG
bytes and the metrics documents at the end (:meth:`FigureJob.result`,
:attr:`FigureJob.metrics`).

The exchange is data only, no pickle: the request is a JSON spec and an ``.npz`` of the
arrays (loaded with ``allow_pickle=False``), the reply a JSON header (image names and sizes,
the metrics) and the bytes. The child's ``sys.path`` is the parent's (``-I`` keeps the
current folder and ``PYTHON*`` variables out; the list passed in puts back what the parent
resolved), it ignores Ctrl-C (the parent, which gets it too, kills the child; a child whose
parent has gone reads the end of its input and exits), and it writes nothing to disk.
:func:`start` returns None where a child cannot help (one usable core, no interpreter, a
renderer that is not a file on disk); :meth:`FigureJob.result` returns None when the child
failed, and says why in :attr:`FigureJob.error`: the caller then draws and computes in
process, the same images and the same numbers.
"""

from __future__ import annotations

import io
import json
import os
import struct
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "FigureJob",
    "decode_reply",
    "decode_request",
    "encode_reply",
    "encode_request",
    "start",
    "usable_cores",
]

#: [s] a child that has not answered this long after the caller asks for the result is killed
#: (it takes about a second)
TIMEOUT = 120.0

#: the metrics module the child loads with ``metrics=True`` (:mod:`arm3dof.metrics`, by path)
_METRICS = Path(__file__).resolve().with_name("metrics.py")

# Runs in the child (python -I -c): Ctrl-C ignored from the start; no current folder on sys.path
# until it is set from the parent's list. It leaves by os._exit once the reply is written, as
# multiprocessing's children do: tearing down matplotlib, scipy and python-control would keep the
# parent waiting for the end of the pipes for another quarter of a second.
_BOOTSTRAP = (
    "import signal\n"
    "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
    "import os, sys, json, importlib.util as u\n"
    "sys.path[:] = json.loads(sys.argv[1])\n"
    "s = u.spec_from_file_location('_arm3dof_figure_process', sys.argv[2])\n"
    "m = u.module_from_spec(s)\n"
    "s.loader.exec_module(m)\n"
    "rc = m._serve(sys.argv[3], sys.argv[4])\n"
    "sys.stdout.flush()\n"
    "sys.stderr.flush()\n"
    "os._exit(rc)\n"
)

_LENGTH = struct.Struct("<Q")
_RUN_PREFIX = "run."  # the arrays of run NAME are "run.NAME.ATTR" in the request's .npz


def usable_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _framed(head: Any, body: bytes) -> bytes:
    data = json.dumps(head).encode("utf-8")
    return _LENGTH.pack(len(data)) + data + body


def _unframe(data: bytes) -> tuple[Any, bytes]:
    if len(data) < _LENGTH.size:
        raise ValueError(f"truncated message: {len(data)} bytes")
    (n,) = _LENGTH.unpack_from(data)
    if len(data) < _LENGTH.size + n:
        raise ValueError(f"truncated header: {len(data) - _LENGTH.size} of {n} bytes")
    return json.loads(data[_LENGTH.size : _LENGTH.size + n]), data[_LENGTH.size + n :]


def encode_request(spec: dict[str, Any], arrays: dict[str, np.ndarray]) -> bytes:
    """``spec`` (JSON) and ``arrays`` (``.npz``) as one message."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return _framed(spec, buf.getvalue())


def decode_request(data: bytes) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    spec, body = _unframe(data)
    with np.load(io.BytesIO(body), allow_pickle=False) as npz:
        return spec, {name: npz[name] for name in npz.files}


def encode_reply(images: dict[str, bytes], metrics: dict[str, Any] | None = None) -> bytes:
    """The images (name -> PNG bytes) and the metrics documents (JSON) as one message."""
    head = {"images": [[name, len(data)] for name, data in images.items()], "metrics": metrics}
    return _framed(head, b"".join(images.values()))


def decode_reply(data: bytes) -> tuple[dict[str, bytes], dict[str, Any] | None]:
    head, body = _unframe(data)
    if not isinstance(head, dict) or not isinstance(head.get("images"), list):
        raise ValueError("the header lists no images")
    sizes = head["images"]
    if sum(size for _, size in sizes) != len(body):
        raise ValueError(f"the images take {len(body)} bytes, the header says {sum(size for _, size in sizes)}")
    images, at = {}, 0
    for name, size in sizes:
        images[str(name)] = body[at : at + size]
        at += size
    return images, head.get("metrics")


class FigureJob:
    """One child process drawing ``renderer.render(spec, arrays)`` and, with ``metrics``, the
    ``compute_metrics`` documents of the runs it is sent.

    Started with no request, the child loads its modules and waits; :meth:`send` gives it the
    data, once.
    """

    def __init__(self, renderer: Path, metrics: bool, timeout: float) -> None:
        self.error: str | None = None
        #: run name -> :func:`arm3dof.metrics.compute_metrics` document, once the child has answered
        self.metrics: dict[str, Any] | None = None
        self._images: dict[str, bytes] | None = None
        self._timeout = timeout
        self._thread: threading.Thread | None = None
        self._killed = False  # by result(), for want of an answer in time
        self._proc = subprocess.Popen(
            [
                sys.executable,
                "-I",
                "-c",
                _BOOTSTRAP,
                json.dumps(sys.path),
                str(Path(__file__).resolve()),
                str(renderer),
                str(_METRICS) if metrics else "",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )

    @property
    def sent(self) -> bool:
        return self._thread is not None

    def send(
        self,
        spec: dict[str, Any],
        arrays: dict[str, np.ndarray],
        runs: dict[str, tuple[dict[str, Any], dict[str, np.ndarray]]] | None = None,
    ) -> None:
        """The request: ``render``'s ``spec`` and ``arrays``, and ``runs``: name -> (scalars, arrays) of
        :func:`arm3dof.metrics.run_record`, whose metrics the child computes (with ``metrics=True``)."""
        if self._thread is not None:
            raise RuntimeError("this job has its request already")
        runs = runs or {}
        request_arrays = dict(arrays)
        for name, (_, run_arrays) in runs.items():
            request_arrays.update({f"{_RUN_PREFIX}{name}.{key}": value for key, value in run_arrays.items()})
        payload = encode_request(
            {"render": spec, "runs": {name: scalars for name, (scalars, _) in runs.items()}}, request_arrays
        )
        # The exchange waits in system calls on its own thread, leaving the interpreter to the caller.
        thread = threading.Thread(target=self._talk, args=(payload,), daemon=True)
        thread.start()
        self._thread = thread

    def _talk(self, payload: bytes) -> None:
        proc = self._proc
        errors: list[bytes] = []
        # stderr is drained beside the exchange, so that a child printing a lot cannot block it
        drain = threading.Thread(target=lambda: errors.append(proc.stderr.read()), daemon=True)
        drain.start()
        try:
            try:
                # One os.write for as much as the pipe takes, the GIL released while it waits (the
                # 4 KiB writes of Popen.communicate each wait for the GIL, which the caller holds
                # while it computes: a request of a few MB then took a fifth of a second).
                view = memoryview(payload)
                while view:
                    view = view[os.write(proc.stdin.fileno(), view) :]
            except OSError:  # a broken pipe: the child has gone (or was killed); its exit code says why
                pass
            proc.stdin.close()
            out = proc.stdout.read()
        finally:
            drain.join()
            proc.wait()
            for pipe in (proc.stdin, proc.stdout, proc.stderr):
                pipe.close()
        err = errors[0] if errors else b""
        if self._killed:
            self.error = f"no answer in {self._timeout:g} s"
            return
        if proc.returncode != 0:
            lines = err.decode("utf-8", "replace").strip().splitlines()
            self.error = f"exit code {proc.returncode}" + (f": {lines[-1]}" if lines else "")
            return
        try:
            self._images, self.metrics = decode_reply(out)
        except (ValueError, TypeError) as exc:
            self.error = f"malformed answer: {exc}"
            return
        if err:  # what the same drawing would have printed in process (matplotlib's warnings)
            sys.stderr.write(err.decode("utf-8", "replace"))

    def result(self) -> dict[str, bytes] | None:
        """The images by name, once the child has sent them; None if it failed (see :attr:`error`)."""
        if self._thread is None:
            self.error = "no request was sent"
            return None
        self._thread.join(self._timeout)
        if self._thread.is_alive():  # no answer in time: killed, which ends the exchange
            self._killed = True
            self._proc.kill()
            self._thread.join()
        return self._images

    def close(self) -> None:
        """Kill the child if it is still running (after Ctrl-C, an error in the caller, or no request)."""
        if self._proc.poll() is None:
            self._proc.kill()
        if self._thread is not None:
            self._thread.join()
        else:
            self._proc.communicate()  # reaps the child and closes the pipes


def start(
    renderer: str | os.PathLike,
    spec: dict[str, Any] | None = None,
    arrays: dict[str, np.ndarray] | None = None,
    *,
    metrics: bool = False,
    timeout: float = TIMEOUT,
) -> FigureJob | None:
    """A :class:`FigureJob` drawing ``renderer``'s figures, or None where a child cannot help.

    ``renderer``: the path of a module with ``render(spec, arrays) -> dict[str, bytes]`` (and,
    optionally, ``_preload()``) that imports only the standard library, numpy and matplotlib.
    With ``spec`` and ``arrays`` the request is sent at once; without, the child loads its
    modules and waits for :meth:`FigureJob.send`. ``metrics``: the child also loads
    :mod:`arm3dof.metrics` and python-control, for the runs :meth:`FigureJob.send` passes.
    """
    renderer = Path(renderer)
    if usable_cores() < 2 or not sys.executable or not renderer.is_file() or not Path(__file__).is_file():
        return None
    if metrics and not _METRICS.is_file():
        return None
    try:
        job = FigureJob(renderer, metrics, timeout)
    except OSError:  # no interpreter at sys.executable, or no process to spare
        return None
    if spec is not None:
        try:
            job.send(spec, {} if arrays is None else arrays)
        except BaseException:  # Ctrl-C here: no job to close later
            job.close()
            raise
    return job


def _load(path: str, name: str):
    import importlib.util

    spec_ = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec_)  # type: ignore[arg-type]
    spec_.loader.exec_module(module)  # type: ignore[union-attr]
    preload = getattr(module, "_preload", None)
    if preload is not None:
        preload()
    return module


def _serve(renderer: str, metrics: str) -> int:
    """The child: load the modules, read the request on stdin, draw and compute, write the reply on
    stdout; 0 if it did."""
    import traceback
    from types import SimpleNamespace

    # The reply goes to a copy of stdout; stdout itself becomes stderr, so that whatever the
    # drawing prints (Python or C) cannot reach the reply.
    out = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    try:
        draw = _load(renderer, "_arm3dof_renderer")  # numpy and matplotlib load here
        measure = _load(metrics, "_arm3dof_metrics") if metrics else None  # and python-control here
        request = sys.stdin.buffer.read()  # waits for the parent's request; b"" if the parent has gone
        spec, arrays = decode_request(request)
        runs = spec.get("runs") or {}
        if runs and measure is None:
            raise ValueError("metrics were asked of a child started without metrics=True")
        figure_arrays = {k: v for k, v in arrays.items() if not k.startswith(_RUN_PREFIX)}
        images = draw.render(spec["render"], figure_arrays)
        documents = {}
        for name, scalars in runs.items():
            prefix = f"{_RUN_PREFIX}{name}."
            fields = {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}
            documents[name] = measure.compute_metrics(SimpleNamespace(**scalars, **fields))
        reply = encode_reply(images, documents if measure is not None else None)
    except Exception:
        traceback.print_exc()
        return 1
    try:
        out.write(reply)
        out.flush()
    except OSError:  # the parent has gone
        return 1
    return 0
