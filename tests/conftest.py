import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def pytest_collection_modifyitems(config, items):
    """Run the longest tests, the two halves of ``report --check``, first (xdist hands out files in order)."""
    first = [item for item in items if item.nodeid.startswith("tests/test_report_check")]
    items[:] = first + [item for item in items if item not in first]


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
