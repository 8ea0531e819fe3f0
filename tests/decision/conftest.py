"""Fixtures of the decision tests: half-explored corridors."""

from __future__ import annotations

import pytest
from _decision_grids import half_known_grid

from maslam.slam.grid import OccupancyGrid


@pytest.fixture
def half_known() -> OccupancyGrid:
    """x < 5 m known free (walled), x >= 5 m unknown."""
    return half_known_grid(50)
