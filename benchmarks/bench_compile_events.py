"""Where a command's first run spends its compile time: numba's compile events, function by function.

    python benchmarks/bench_compile_events.py [--min 0.2] -- arm3dof.commands.tune_pid --quiet --out DIR

Runs the module after ``--`` (``python -m`` style, with its arguments) in this process with an empty
``NUMBA_CACHE_DIR``, so that every kernel it needs compiles, and prints each compilation that took at
least ``--min`` seconds, in the order they finished. Times are inclusive: a function's line includes the
callees numba compiled for it (the driver's ``run_chunk`` inside ``run_batch``). A function listed twice was compiled for two signatures.
"""

from __future__ import annotations

import argparse
import os
import runpy
import sys
import tempfile
import time


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--" not in argv:
        print("usage: bench_compile_events.py [--min S] -- MODULE [ARGS...]", file=sys.stderr)
        return 2
    cut = argv.index("--")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--min", type=float, default=0.2, help="print compilations of at least this many seconds")
    args = ap.parse_args(argv[:cut])
    target = argv[cut + 1 :]
    if not target:
        print("bench_compile_events.py: name the module to run after --", file=sys.stderr)
        return 2
    os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="arm3dof-compile-")  # before numba is imported

    from numba.core import event

    started: dict[tuple[int, str], float] = {}
    done: list[tuple[float, str]] = []

    class Listener(event.Listener):
        def on_start(self, ev):
            started[id(ev.data["dispatcher"]), str(ev.data["args"])] = time.perf_counter()

        def on_end(self, ev):
            key = (id(ev.data["dispatcher"]), str(ev.data["args"]))
            func = ev.data["dispatcher"].py_func
            done.append((time.perf_counter() - started.pop(key), f"{func.__module__}.{func.__qualname__}"))

    event.register("numba:compile", Listener())
    sys.argv = target
    t0 = time.perf_counter()
    try:
        runpy.run_module(target[0], run_name="__main__")
    except SystemExit:
        pass
    wall = time.perf_counter() - t0
    print(f"\n{' '.join(target)}: {wall:.1f} s in all, cold numba cache", file=sys.stderr)
    for seconds, name in done:
        if seconds >= args.min:
            print(f"{seconds:7.2f} s  {name}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
