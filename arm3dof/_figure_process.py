"""Figures drawn in a child process while the caller computes the rest of its report.

After its GA, ``tune-pid`` has one core's work left (the thesis-gap analysis, the step
metrics, which import python-control, and four figures) and two cores. :class:`FigureJob`
spawns ``python -I`` on a *renderer*: a module of this package that imports only the
standard library, numpy and matplotlib (such as :mod:`arm3dof.tuning._pid_figures`). The
child loads this file and the renderer by path, without importing ``arm3dof`` (whose
package import loads numba), so it draws after about half a second of imports; it sends
the PNG bytes back while the parent has gone on.

The exchange is data only, no pickle: the request is a JSON spec and an ``.npz`` of the
arrays (loaded with ``allow_pickle=False``), the reply a JSON list of (name, size) and the
bytes. The child's ``sys.path`` is the parent's (``-I`` keeps the current folder and
``PYTHON*`` variables out; the list passed in puts back what the parent resolved), it
ignores Ctrl-C (the parent, which gets it too, kills the child; a child whose parent has
gone reads the end of its input and exits), and it writes nothing to disk. :func:`start` returns None where a child cannot help (one usable core, no
interpreter, a renderer that is not a file on disk); :meth:`FigureJob.result` returns None
when the child failed, and says why in :attr:`FigureJob.error`: the caller then draws in
process, the same images.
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

__all__ = ["FigureJob", "decode_images", "decode_request", "encode_images", "encode_request", "start", "usable_cores"]

#: [s] a child that has not answered by then is killed (the figures take about a second)
TIMEOUT = 120.0

# Runs in the child (python -I -c): no current folder on sys.path until it is set from the parent's list.
_BOOTSTRAP = (
    "import sys, json, importlib.util as u\n"
    "sys.path[:] = json.loads(sys.argv[1])\n"
    "s = u.spec_from_file_location('_arm3dof_figure_process', sys.argv[2])\n"
    "m = u.module_from_spec(s)\n"
    "s.loader.exec_module(m)\n"
    "sys.exit(m._serve(sys.argv[3]))\n"
)

_LENGTH = struct.Struct("<Q")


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


def encode_images(images: dict[str, bytes]) -> bytes:
    return _framed([[name, len(data)] for name, data in images.items()], b"".join(images.values()))


def decode_images(data: bytes) -> dict[str, bytes]:
    head, body = _unframe(data)
    if sum(size for _, size in head) != len(body):
        raise ValueError(f"the images take {len(body)} bytes, the header says {sum(size for _, size in head)}")
    images, at = {}, 0
    for name, size in head:
        images[str(name)] = body[at : at + size]
        at += size
    return images


class FigureJob:
    """One child process drawing the figures of ``renderer.render(spec, arrays)``."""

    def __init__(self, renderer: Path, spec: dict[str, Any], arrays: dict[str, np.ndarray], timeout: float) -> None:
        self.error: str | None = None
        self._images: dict[str, bytes] | None = None
        payload = encode_request(spec, arrays)
        self._proc = subprocess.Popen(
            [
                sys.executable,
                "-I",
                "-c",
                _BOOTSTRAP,
                json.dumps(sys.path),
                str(Path(__file__).resolve()),
                str(renderer),
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        try:
            # communicate() feeds the request and drains both pipes without deadlock; it waits in
            # system calls, so this thread leaves the interpreter to the caller.
            self._thread = threading.Thread(target=self._talk, args=(payload, timeout), daemon=True)
            self._thread.start()
        except BaseException:  # Ctrl-C here: no job to close later
            self._proc.kill()
            self._proc.wait()
            raise

    def _talk(self, payload: bytes, timeout: float) -> None:
        try:
            out, err = self._proc.communicate(payload, timeout=timeout)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.communicate()
            self.error = f"no answer in {timeout:g} s"
            return
        except OSError as exc:  # a broken pipe: the child died before it read the request
            self._proc.kill()
            self._proc.wait()
            self.error = f"{type(exc).__name__}: {exc}"
            return
        if self._proc.returncode != 0:
            lines = err.decode("utf-8", "replace").strip().splitlines()
            self.error = f"exit code {self._proc.returncode}" + (f": {lines[-1]}" if lines else "")
            return
        try:
            self._images = decode_images(out)
        except (ValueError, TypeError) as exc:
            self.error = f"malformed answer: {exc}"
            return
        if err:  # what the same drawing would have printed in process (matplotlib's warnings)
            sys.stderr.write(err.decode("utf-8", "replace"))

    def result(self) -> dict[str, bytes] | None:
        """The images by name, once the child has sent them; None if it failed (see :attr:`error`)."""
        self._thread.join()
        return self._images

    def close(self) -> None:
        """Kill the child if it is still running (after Ctrl-C, or an error in the caller)."""
        if self._proc.poll() is None:
            self._proc.kill()
        self._thread.join()


def start(
    renderer: str | os.PathLike, spec: dict[str, Any], arrays: dict[str, np.ndarray], *, timeout: float = TIMEOUT
) -> FigureJob | None:
    """A :class:`FigureJob` drawing ``renderer``'s figures, or None where a child cannot help.

    ``renderer``: the path of a module with ``render(spec, arrays) -> dict[str, bytes]`` that
    imports only the standard library, numpy and matplotlib.
    """
    renderer = Path(renderer)
    if usable_cores() < 2 or not sys.executable or not renderer.is_file() or not Path(__file__).is_file():
        return None
    try:
        return FigureJob(renderer, spec, arrays, timeout)
    except OSError:  # no interpreter at sys.executable, or no process to spare
        return None


def _serve(renderer: str) -> int:
    """The child: read the request on stdin, draw, write the images on stdout; 0 if it did."""
    import importlib.util
    import signal
    import traceback

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent gets Ctrl-C too and kills this process
    # The reply goes to a copy of stdout; stdout itself becomes stderr, so that whatever the
    # drawing prints (Python or C) cannot reach the reply.
    out = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    sys.stdout.flush()
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    try:
        spec_ = importlib.util.spec_from_file_location("_arm3dof_renderer", renderer)
        module = importlib.util.module_from_spec(spec_)  # type: ignore[arg-type]
        spec_.loader.exec_module(module)  # type: ignore[union-attr]  (numpy and matplotlib load here)
        spec, arrays = decode_request(sys.stdin.buffer.read())
        reply = encode_images(module.render(spec, arrays))
    except Exception:
        traceback.print_exc()
        return 1
    try:
        out.write(reply)
        out.flush()
    except OSError:  # the parent has gone
        return 1
    return 0
