"""Synthetic grids of the decision tests."""

from __future__ import annotations

import numpy as np

from maslam.slam.grid import OccupancyGrid


def half_known_grid(frontier_col: int = 50) -> OccupancyGrid:
    """10 m x 4 m at 0.1 m, origin (0, 0): columns < ``frontier_col`` known free (walled
    on three sides), the rest unknown."""
    d = np.full((40, 100), -1, dtype=np.int8)
    d[:, :frontier_col] = 0
    d[[0, -1], :frontier_col] = 100
    d[:, 0] = 100
    return OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))
