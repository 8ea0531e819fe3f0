"""Shared fixtures: the real third-party data folder and small synthetic inputs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from maslam.slam.datasets import shared_data_dir
from maslam.slam.grid import OccupancyGrid


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``; tests that need it are skipped when it is absent."""
    d = shared_data_dir()
    if d is None:
        pytest.skip("shared data folder ../shared/data is absent (set MASLAM_DATA to point at it)")
    return d


@pytest.fixture
def box_grid() -> OccupancyGrid:
    """A 6 m x 4 m walled room at 0.1 m, fully known, origin at (-1, -2)."""
    d = np.zeros((40, 60), dtype=np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    return OccupancyGrid(d, 0.1, np.array([-1.0, -2.0, 0.0]))


@pytest.fixture(scope="session", autouse=True)
def _sb3_logs_in_a_temporary_folder(tmp_path_factory: pytest.TempPathFactory):
    """stable-baselines3 makes a folder ``$TMPDIR/SB3-<time>`` at each ``learn()``
    without a logger; point it into pytest's own temporary tree instead."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3")))
        yield
