"""Atomic result sets: a command's output lands whole or not at all, and nothing else is lost.

A command's ``--out DIR`` is its *result set*. The new set is written in full into a fresh
staging folder beside ``DIR`` (``.DIR.stage-PID-XXXX``), fsynced, and then swapped in with
one rename (:func:`write_result_set`, :func:`staged_result`):

1. Files in ``DIR`` that the command does not write (a policy folder's ``model.zip`` when
   ``evaluate`` writes its plots there, a user's notes) are carried into the staging folder
   as hard links (copies where the file system has none), so they survive the swap; a
   ``DIR`` holding folders that are not the command's, or many files, is refused up front
   (:func:`check_destination`): point ``--out`` at a new or dedicated folder. Whether a path
   can be a destination at all is checked by the commands before any work
   (``arm3dof.commands._cli.check_path``). The command's
   own names from an earlier run are replaced as a set (a file the new run does not write
   disappears with the old set).
2. Under an exclusive ``fcntl.flock`` on the folder that holds ``DIR`` (so two runs cannot
   interleave; no lock file is left behind), the staging folder and ``DIR`` are exchanged by one ``renameat2(...,
   RENAME_EXCHANGE)`` on Linux (where the file system lacks it: ``DIR`` renamed to
   ``.DIR.old-PID-XXXX``, the staging folder renamed to ``DIR``, two renames); the old set,
   now under the staging name, is then removed. Ctrl-C and SIGTERM are held over these steps
   and acted on once the new set is in place.
3. Leftovers of a killed run (staging folders and ``.old`` folders whose process is gone,
   ``.NAME.*.tmp`` files) are removed by the next run writing the same destination, which
   says so on stderr; an ``.old`` folder left with ``DIR`` missing (a kill between the two
   fallback renames) is renamed back, restoring the old set.

So after a signal at any point, ``DIR`` holds exactly the old set or exactly the new one
(with the fallback renames: the old one once the next run has recovered it). A process
that has ``DIR`` as its working directory keeps seeing the old folder. One file
(``arm3dof export``) is written under a temporary name beside its destination, fsynced,
then renamed over it (:func:`atomic_write_bytes`).
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import json
import math
import os
import re
import shutil
import signal
import stat
import sys
import tempfile
import threading
from collections.abc import Callable, Collection, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from arm3dof.limits import MAX_JSON_BYTES


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to a temporary file beside ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}-", suffix=".tmp", dir=path.parent)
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


def read_json(path: str | Path, *, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """Parse a JSON file from outside as data; ValueError naming the file on anything malformed.

    Only a regular file is read (``/dev/zero`` or a FIFO would read without end), and at
    most ``max_bytes`` of it. Invalid UTF-8 or JSON, ``NaN`` and ``Infinity`` (not JSON, and
    never written by :func:`dumps_json`), integers beyond Python's digit limit, and nesting
    deep enough to exhaust the parser's recursion are all reported as ``ValueError``.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ValueError(f"{str(path)!r} is not a regular file")
            data = fh.read(max_bytes + 1)
        if len(data) > max_bytes:
            raise ValueError(f"{str(path)!r} is over {max_bytes} bytes, the most that is read")
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {str(path)!r}: {getattr(exc, 'strerror', None) or exc}") from None

    def constant(name: str) -> Any:
        raise ValueError(f"{name} is not a JSON number")

    try:
        return json.loads(text, parse_constant=constant)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{str(path)!r} is not valid JSON: {exc.msg} (line {exc.lineno})") from None
    except RecursionError:
        raise ValueError(f"{str(path)!r} is nested too deeply to be a result file") from None
    except ValueError as exc:  # parse_constant, or an integer over sys.get_int_max_str_digits()
        raise ValueError(f"{str(path)!r} is not valid JSON: {exc}") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# --------------------------------------------------------------------------- result sets

#: A destination holding more files than this that the command does not write is refused.
MAX_CARRIED_FILES = 200

Own = Callable[[str], bool] | Collection[str]


def _owns(own: Own, name: str) -> bool:
    return own(name) if callable(own) else name in own


def _is_leftover(name: str) -> bool:
    return name.startswith(".") and name.endswith(".tmp")


def check_destination(path: str | os.PathLike, own: Own, *, command: str, option: str = "--out") -> Path:
    """Refuse a folder whose other content could not be carried through the swap; the folder written.

    ``own(name)`` (or ``name in own``) says whether a file name is one of the command's
    outputs. An existing ``--out`` may hold, besides those, at most :data:`MAX_CARRIED_FILES`
    other files (kept through the swap) and no folder that is not one of the command's.
    Returns the folder the set is written to (a symbolic link to a folder is followed).
    Whether the path itself can be a destination (not under ``/proc``, writable parent) is
    the command's check, made before any work (``arm3dof.commands._cli.check_path``).
    """
    real = Path(os.path.realpath(path))
    if not real.is_dir():
        return real
    foreign = []
    for entry in os.scandir(real):
        if _owns(own, entry.name) or _is_leftover(entry.name):
            continue
        if entry.is_dir(follow_symlinks=False):
            raise ValueError(
                f"{option} {os.fspath(path)!r} holds the folder {entry.name!r}, which is not a {command} output; "
                "give a new folder or one that holds only files"
            )
        foreign.append(entry.name)
    if len(foreign) > MAX_CARRIED_FILES:
        raise ValueError(
            f"{option} {os.fspath(path)!r} holds {len(foreign)} files that are not {command} outputs (at most "
            f"{MAX_CARRIED_FILES} are kept through the swap); give a new folder"
        )
    return real


def write_result_file(path: str | os.PathLike, data: bytes) -> Path:
    """Write one file as a result: under the lock beside it, leftovers of killed runs removed."""
    real = Path(os.path.realpath(path))
    with locked(real):
        for line in recover(real):
            _note(line)
        atomic_write_bytes(real, data)
    return Path(path)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


_ACTIVE: set[str] = set()  # staging folders of this process that are still in use


def _side_re(dest: Path, kind: str) -> re.Pattern[str]:
    return re.compile(re.escape(f".{dest.name}.{kind}-") + r"(\d+)-")


def _note(text: str) -> None:
    print(f"arm3dof: {text}", file=sys.stderr)


def recover(dest: Path) -> list[str]:
    """Clean up after a killed run that wrote ``dest``; call under its lock. What was done, one line each."""
    done: list[str] = []
    parent = dest.parent
    if not parent.is_dir():
        return done
    stage_re, old_re = _side_re(dest, "stage"), _side_re(dest, "old")
    for entry in sorted(os.scandir(parent), key=lambda e: e.name):
        for regex, kind in ((stage_re, "stage"), (old_re, "old")):
            m = regex.match(entry.name)
            if not m or not entry.is_dir(follow_symlinks=False):
                continue
            pid = int(m.group(1))
            in_use = str(Path(entry.path)) in _ACTIVE if pid == os.getpid() else _pid_alive(pid)
            if in_use:
                continue
            if kind == "old" and not dest.exists() and not dest.is_symlink():
                os.rename(entry.path, dest)
                done.append(f"restored the previous result in {str(dest)!r} from {entry.name!r} (interrupted swap)")
            else:
                shutil.rmtree(entry.path, ignore_errors=True)
                done.append(f"removed {entry.name!r}, left beside {str(dest)!r} by an interrupted run")
    tmp_re = re.compile(re.escape(f".{dest.name}.") + r"(\d+)-.*\.tmp$")
    for entry in os.scandir(parent):
        m = tmp_re.match(entry.name)
        if m and entry.is_file(follow_symlinks=False) and not _pid_alive(int(m.group(1))):
            os.unlink(entry.path)
            done.append(f"removed {entry.name!r}, left beside {str(dest)!r} by an interrupted run")
    if dest.is_dir():
        for entry in os.scandir(dest):
            if _is_leftover(entry.name) and entry.is_file(follow_symlinks=False):
                os.unlink(entry.path)
                done.append(f"removed {entry.name!r}, left in {str(dest)!r} by an interrupted run")
    return done


@contextmanager
def locked(dest: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on the folder that holds ``dest``, and shared ones on the folders above it.

    Locking the parent folder itself, rather than a lock file beside ``dest``, leaves no
    file behind; runs writing other results into the same folder wait for each other's
    swap too, which takes milliseconds. The shared locks on every ancestor (taken root
    first, so two runs cannot deadlock) make a swap of ``X/Y`` wait for a swap of ``X``
    and the other way round: without them ``X/Y`` could land in the old ``X`` just before
    it was deleted, while its command said it was written. An ancestor that cannot be
    opened (no read permission) is skipped.
    """
    dest.parent.mkdir(parents=True, exist_ok=True)
    flags = os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
    fds: list[int] = []
    try:
        for folder in reversed(Path(os.path.realpath(dest.parent)).parents):
            try:
                fd = os.open(folder, flags)
            except OSError:
                continue
            fds.append(fd)
            fcntl.flock(fd, fcntl.LOCK_SH)
        fds.append(os.open(dest.parent, flags))
        fcntl.flock(fds[-1], fcntl.LOCK_EX)
        yield
    finally:
        for fd in fds:
            os.close(fd)  # releases the locks


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100
_renameat2: ctypes._NamedFuncPointer | None  # typeshed's type of a CDLL function
try:
    _renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    _renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
except (AttributeError, OSError):  # pragma: no cover - not glibc
    _renameat2 = None


def _exchange(a: Path, b: Path) -> bool:
    """Swap two folders in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    if _renameat2 is None:  # pragma: no cover
        return False
    if _renameat2(_AT_FDCWD, os.fsencode(str(a)), _AT_FDCWD, os.fsencode(str(b)), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _carry(dest: Path, stage: Path, own: Own) -> None:
    """Hard-link (or copy) the files of ``dest`` that the command does not write into ``stage``."""
    if not dest.is_dir():
        return
    for entry in os.scandir(dest):
        name = entry.name
        if _owns(own, name) or _is_leftover(name) or (stage / name).exists() or (stage / name).is_symlink():
            continue
        if entry.is_symlink():
            os.symlink(os.readlink(entry.path), stage / name)
        elif entry.is_dir(follow_symlinks=False):
            raise ValueError(f"{str(dest)!r} now holds the folder {name!r}, which is not an output; nothing written")
        else:
            try:
                os.link(entry.path, stage / name)
            except OSError:
                shutil.copy2(entry.path, stage / name)


def commit(stage: Path, dest: Path, own: Own = lambda name: True) -> None:
    """Swap the finished ``stage`` folder in as ``dest`` (see the module docstring, steps 1-3).

    Once the new set is in place nothing raises: an old set that cannot be removed (a file
    in it the user made immutable) is named on stderr and left for the next run, since an
    error would report a failure while the new set is in fact written. A Ctrl-C or SIGTERM
    received during the swap is delivered once it is complete (:func:`_signals_deferred`).
    """
    with locked(dest), _signals_deferred():
        for line in recover(dest):
            _note(line)
        if dest.is_symlink():
            raise ValueError(f"{str(dest)!r} is a symbolic link; nothing written")
        _carry(dest, stage, own)
        mode = dest.stat().st_mode & 0o7777 if dest.is_dir() else 0o777 & ~_umask()
        os.chmod(stage, mode)
        _fsync_dir(stage)
        old = None
        if not dest.exists():
            os.rename(stage, dest)
        elif _exchange(stage, dest):
            old = stage  # the old set, now under the staging name
        else:
            old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old-{os.getpid()}-", dir=dest.parent))
            os.rmdir(old)
            os.rename(dest, old)
            os.rename(stage, dest)
        _SWAPPED.append(dest)
        if old is not None:
            try:
                shutil.rmtree(old)
            except OSError as exc:
                _note(f"wrote {str(dest)!r}, but could not remove the previous set in {str(old)!r}: {exc}")
        _fsync_dir(dest.parent)


#: Destinations swapped in by this process, in order (what a command reports after a signal).
_SWAPPED: list[Path] = []


def swapped() -> tuple[Path, ...]:
    """Return the result sets this process has swapped in so far, oldest first."""
    return tuple(_SWAPPED)


def new_stage(dest: Path) -> Path:
    """Create a fresh, empty staging folder beside ``dest`` (parents created) and return it."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{dest.name}.stage-{os.getpid()}-", dir=dest.parent))
    _ACTIVE.add(str(stage))
    return stage


def discard_stage(stage: Path) -> None:
    _ACTIVE.discard(str(stage))
    shutil.rmtree(stage, ignore_errors=True)


@contextmanager
def staged_result(dest: str | os.PathLike, own: Own, *, command: str, option: str = "--out") -> Iterator[Path]:
    """Yield a staging folder for the complete output set; on a normal exit swap it in as ``dest``.

    An exception (or Ctrl-C) inside the block removes the staging folder and leaves ``dest``
    as it was.
    """
    real = check_destination(dest, own, command=command, option=option)
    stage = new_stage(real)
    try:
        yield stage
        commit(stage, real, own)
    finally:
        discard_stage(stage)


def write_result_set(
    dest: str | os.PathLike, files: Mapping[str, bytes], own: Own | None = None, *, command: str, option: str = "--out"
) -> list[Path]:
    """Write ``files`` (name -> bytes) as ``dest``'s result set in one swap; the paths written."""
    own = set(files) if own is None else own
    with staged_result(dest, own, command=command, option=option) as stage:
        for name, data in files.items():
            with open(stage / name, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(stage / name, 0o666 & ~_umask())
        real = Path(os.path.realpath(dest))
    return [real / name for name in files]


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover - some file systems refuse fsync on folders
        pass
    finally:
        os.close(fd)


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM over a swap (a few system calls), then act on the first one received.

    Once begun, the swap completes; a signal that arrived meanwhile is raised again with the
    previous handlers back in place, so the process stops right after the swap (Ctrl-C as
    ``KeyboardInterrupt``, SIGTERM by its handler or its default action), with the new set
    in place. Outside the main thread signals cannot be handled, and nothing is held.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received: list[int] = []
    previous = {
        s: signal.signal(s, lambda signum, frame: received.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)
    }
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
        if received:
            signal.raise_signal(received[0])
