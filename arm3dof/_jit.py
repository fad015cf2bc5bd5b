"""Where numba caches the compiled kernels, and one line on stderr before it compiles them.

The kernels are compiled by numba on their first call and cached on disk (``cache=True``),
so only the first run after an install or a change of the kernels pays the compilation.

1. **Cache folder.** numba writes its cache next to the sources (``__pycache__``). When the
   package is installed into a folder this user cannot write (a read-only site-packages)
   and ``NUMBA_CACHE_DIR`` is not set, :func:`configure_cache` points ``NUMBA_CACHE_DIR`` at
   ``$XDG_CACHE_HOME/arm3dof/numba`` (``~/.cache/arm3dof/numba``) before numba is imported,
   so that the compiled kernels are kept between runs in a known place.
2. **Notice.** One line on stderr each time numba compiles one of arm3dof's kernels, whichever
   it is (simulation, lanes, environment, RL policy, cmpc): :func:`install_compile_notice`
   registers a listener on numba's ``numba:compile`` event, which numba fires only after
   the in-process and on-disk caches both missed. The line names the kernel, not a
   duration: compile time ranges from seconds to a minute with the machine's load, so an
   estimate would be wrong somewhere. A kernel compiled while another compiles (a callee
   numba types on the way) is part of that one notice. ``arm3dof.model`` installs the
   listener when it loads numba, so ``import arm3dof`` alone still loads no numba.
   :func:`notify_if_compiling` lets a caller announce a kernel by a plain name (the
   closed-loop simulation kernel) before it calls it; the listener then stays quiet for it.
"""

from __future__ import annotations

import os
import sys
import threading
from pathlib import Path

__all__ = ["configure_cache", "install_compile_notice", "notify_if_compiling"]

_PACKAGE_DIR = Path(__file__).resolve().parent
_NOTIFIED: set[str] = set()
_ANNOUNCED: set[int] = set()  # id() of the dispatchers notify_if_compiling has announced
_LISTENER = None  # the installed _CompileNotice, once


def user_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/arm3dof/numba``, ``~/.cache/arm3dof/numba`` by default."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "arm3dof" / "numba"


def configure_cache(package_dir: Path = _PACKAGE_DIR) -> str | None:
    """Set ``NUMBA_CACHE_DIR`` to :func:`user_cache_dir` if ``package_dir`` is not writable.

    Does nothing when ``NUMBA_CACHE_DIR`` is already set (the user's choice wins) or the
    package folder is writable (numba's ``__pycache__`` next to the sources). Must run
    before numba is imported: numba reads the variable once. Returns the folder it set.
    """
    if os.environ.get("NUMBA_CACHE_DIR") or os.access(package_dir, os.W_OK):
        return None
    folder = str(user_cache_dir())
    os.environ["NUMBA_CACHE_DIR"] = folder
    if "numba" in sys.modules:  # imported before arm3dof: numba's config has to be told
        from numba.core import config

        setattr(config, "CACHE_DIR", folder)  # noqa: B010 (numba sets its config attributes dynamically: typed code cannot name them)
    return folder


def _is_cached(dispatcher, args) -> bool:
    cache = dispatcher._cache  # a missing cache raises here, and notify_if_compiling stays silent
    sig = tuple(dispatcher.typeof_pyval(a) for a in args)
    key = cache._index_key(sig, dispatcher.targetctx.codegen())
    return key in cache._cache_file._load_index()


def notify_if_compiling(dispatcher, args, what: str) -> None:
    """One line on stderr if calling ``dispatcher(*args)`` is going to compile it.

    Cheap when warm: a kernel already compiled or loaded in this process returns at once;
    otherwise numba's cache index (one small file) is read.
    """
    if dispatcher.signatures or what in _NOTIFIED:
        return
    try:
        cached = _is_cached(dispatcher, args)
    except Exception:  # numba internals changed: say nothing rather than something false
        return
    if cached:
        return
    _NOTIFIED.add(what)
    _ANNOUNCED.add(id(dispatcher))
    _write(f"the {what}")


def _write(what: str) -> None:
    sys.stderr.write(f"arm3dof: numba is compiling {what}; it is cached on disk for later runs\n")
    sys.stderr.flush()


def _kernel_name(dispatcher) -> str | None:
    """``module.function`` of an arm3dof kernel, None for anyone else's numba function."""
    func = getattr(dispatcher, "py_func", None)
    module = getattr(func, "__module__", "") or ""
    if module != "arm3dof" and not module.startswith("arm3dof."):
        return None
    return f"{module}.{getattr(func, '__name__', '?')}"


class _CompileNotice:
    """numba ``numba:compile`` listener: one line when an outermost arm3dof compile starts."""

    def __init__(self) -> None:
        self._local = threading.local()  # compile nesting depth, per thread

    def on_start(self, event) -> None:
        depth = getattr(self._local, "depth", 0)
        self._local.depth = depth + 1
        if depth:
            return  # a callee typed on the way: part of the outer compile's notice
        dispatcher = (event.data or {}).get("dispatcher")
        if id(dispatcher) in _ANNOUNCED:
            return
        name = _kernel_name(dispatcher)
        if name is not None:
            _write(name)

    def on_end(self, event) -> None:
        self._local.depth = max(0, getattr(self._local, "depth", 1) - 1)


def install_compile_notice() -> None:
    """Register the compile notice with numba (idempotent; imports numba's event module).

    Called by :mod:`arm3dof.model` once it has loaded numba, so that every kernel of the
    package is covered from its first compile on.
    """
    global _LISTENER
    if _LISTENER is not None:
        return
    try:
        from numba.core import event
    except ImportError:  # pragma: no cover - numba without its event API: stay silent
        return

    class CompileNotice(_CompileNotice, event.Listener):  # numba's base gives notify()
        pass

    listener = CompileNotice()
    event.register("numba:compile", listener)
    _LISTENER = listener


configure_cache()  # at import: arm3dof/__init__.py imports this module before anything imports numba
