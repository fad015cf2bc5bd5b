"""Where numba caches the compiled kernels, and one line on stderr before it compiles them.

The kernels are compiled by numba on their first call and cached on disk (``cache=True``),
so only the first run after an install or a change of the kernels pays the compilation.

1. **Cache folder.** numba writes its cache next to the sources (``__pycache__``). When the
   package is installed into a folder this user cannot write (a read-only site-packages)
   and ``NUMBA_CACHE_DIR`` is not set, :func:`configure_cache` points ``NUMBA_CACHE_DIR`` at
   ``$XDG_CACHE_HOME/arm3dof/numba`` (``~/.cache/arm3dof/numba``) before numba is imported,
   so that the compiled kernels are kept between runs in a known place.
2. **Notice.** :func:`notify_if_compiling` writes one line on stderr when a kernel is about
   to be compiled: it is not compiled in this process yet and numba's cache index holds no
   entry for these argument types (numba's own index key: signature, CPU, bytecode and
   closure hashes). A warm cache stays silent; so does anything the check cannot read.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["configure_cache", "notify_if_compiling"]

_PACKAGE_DIR = Path(__file__).resolve().parent
_NOTIFIED: set[str] = set()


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

        config.CACHE_DIR = folder
    return folder


def _is_cached(dispatcher, args) -> bool:
    cache = getattr(dispatcher, "_cache", None)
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
    sys.stderr.write(
        f"arm3dof: compiling the {what} (numba, about 15 s); this happens once, the result is cached for later runs\n"
    )
    sys.stderr.flush()


configure_cache()  # at import: arm3dof/__init__.py imports this module before anything imports numba
