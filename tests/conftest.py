import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


#: the longest files, longest first: ``report --check`` (minutes), then the generic-CPU build (it
#: compiles every kernel afresh); xdist hands out files in this order, so the two start at once on
#: the two workers of a 2-core machine and the rest of the suite fills in behind them
FIRST = ("tests/test_report_check.py", "tests/test_reproducibility.py")


def pytest_collection_modifyitems(config, items):
    """Run the longest files first (:data:`FIRST`), in that order, then the rest in collection order."""
    rank = {name: i for i, name in enumerate(FIRST)}
    first = sorted(
        (it for it in items if it.nodeid.split("::")[0] in rank), key=lambda it: rank[it.nodeid.split("::")[0]]
    )
    items[:] = first + [item for item in items if item.nodeid.split("::")[0] not in rank]


@pytest.fixture(autouse=True)
def _default_signal_dispositions():
    """Start every test with Python's own SIGINT handler and the default SIGTERM action.

    Child processes inherit an ignored signal, so a test that leaves SIGINT ignored in its
    xdist worker (an in-process Ray client can) would make every later Ctrl-C test of that
    worker see its child ignore the signal. Each test's children get the dispositions a
    user's shell gives them.
    """
    import signal

    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield


@pytest.fixture(autouse=True)
def _numba_cache_dir_unchanged():
    """Fail a test that leaves numba's cache folder changed in its worker.

    numba picks a new kernel's cache folder from ``NUMBA_CACHE_DIR`` (read into its config):
    a test that leaves the variable set (monkeypatch restores only what it recorded) makes
    every later kernel of its worker cache into the test's temporary folder, so every later
    test of that worker compiles every kernel afresh (minutes of the suite).
    """
    import os
    import sys

    def numba_env() -> dict[str, str]:
        return {k: v for k, v in os.environ.items() if k.startswith("NUMBA_")}

    before = numba_env()
    yield
    after = numba_env()
    assert after == before, f"numba's variables were left at {after!r} (they were {before!r})"
    config = sys.modules.get("numba.core.config")
    if config is not None:
        cache_dir = config.CACHE_DIR
        config.reload_config()
        assert config.CACHE_DIR == cache_dir, f"numba's cache folder was left at {cache_dir!r}"
