import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def pytest_collection_modifyitems(config, items):
    """Run the longest tests, the two halves of ``report --check``, first (xdist hands out files in order)."""
    first = [item for item in items if item.nodeid.startswith("tests/test_report_check")]
    items[:] = first + [item for item in items if item not in first]
