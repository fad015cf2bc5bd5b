"""Atomic file writes: a result or report is either complete or absent.

One file is written under a temporary name beside its destination, fsynced, then renamed
over it (:func:`atomic_write_bytes`); a set of files that belongs together (a result and
its report) is first staged in full and only then renamed into place, last name last, with
Ctrl-C held over the renames (:func:`write_file_set`).
"""

from __future__ import annotations

import json
import os
import signal
import tempfile
import threading
from collections.abc import Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def dumps_json(obj: Any) -> str:
    """Deterministic JSON (sorted keys, NaN written as null)."""
    return json.dumps(_clean(obj), indent=2, sort_keys=True, allow_nan=False) + "\n"


def _clean(obj: Any) -> Any:
    import math

    import numpy as np

    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_json(path: str | Path, obj: Any) -> None:
    atomic_write_text(path, dumps_json(obj))


MAX_JSON_BYTES = 64 * 2**20


def read_json(path: str | Path, *, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """Parse a JSON file from outside as data; ValueError naming the file on anything malformed.

    Oversized files, invalid UTF-8 or JSON, and nesting deep enough to exhaust the parser's
    recursion are all reported as ``ValueError`` rather than escaping as tracebacks.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise ValueError(f"{str(path)!r} is {size} bytes; at most {max_bytes} are read")
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {str(path)!r}: {exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{str(path)!r} is not valid JSON: {exc.msg} (line {exc.lineno})") from None
    except RecursionError:
        raise ValueError(f"{str(path)!r} is nested too deeply to be a result file") from None


def write_file_set(out: str | os.PathLike, files: Mapping[str, bytes], order: Sequence[str] = ()) -> list[Path]:
    """Write ``files`` into ``out`` as one set: all staged first, then renamed into place.

    Every file is first written in full (and fsynced) under a temporary name in ``out``;
    only then are they renamed over their final names, those named in ``order`` in that
    order, then the rest sorted, with Ctrl-C held. An error or interrupt before
    the renames removes the temporary files (and ``out`` if this call created it), leaving
    the directory as it was.
    """
    out = Path(out)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    names = [n for n in order if n in files] + sorted(n for n in files if n not in order)
    staged: dict[str, str] = {}
    try:
        for name in names:
            fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=out)
            staged[name] = tmp
            with os.fdopen(fd, "wb") as fh:
                fh.write(files[name])
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o666 & ~_umask())
        with _sigint_deferred():
            for name in names:
                os.replace(staged[name], out / name)
                del staged[name]
    except BaseException:
        for tmp in staged.values():
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
        if created:
            try:
                out.rmdir()
            except OSError:
                pass
        raise
    return [out / n for n in names]


@contextmanager
def _sigint_deferred():
    """Hold Ctrl-C while the output files are moved into place (a few renames)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
