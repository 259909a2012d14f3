import os
import pathlib
import sys

import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))


@pytest.fixture
def rng():
    return np.random.default_rng(20241214)


def shared_data_dir() -> pathlib.Path | None:
    """../shared/data beside the repository, or ROMO_SHARED_DATA."""
    env = os.environ.get("ROMO_SHARED_DATA")
    path = pathlib.Path(env) if env else pathlib.Path(__file__).resolve().parents[1].parent / "shared" / "data"
    return path if path.is_dir() else None


def _require_shared_data():
    """The shared data folder; in CI its absence fails the test, elsewhere it skips it."""
    path = shared_data_dir()
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("shared data not found: set ROMO_SHARED_DATA or place it at ../shared/data")
        pytest.skip("shared data not found (ROMO_SHARED_DATA or ../shared/data)")
    return path


@pytest.fixture
def shared_data():
    return _require_shared_data()


@pytest.fixture(scope="module")
def shared_data_module():
    """shared_data for module-scoped fixtures."""
    return _require_shared_data()
