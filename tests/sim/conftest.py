"""Fixtures of the simulator tests: small analytic worlds."""

from __future__ import annotations

import pytest
from _simworlds import box_world

from maslam.sim.worlds import World


@pytest.fixture
def box6x4() -> World:
    return box_world()


@pytest.fixture
def big_box() -> World:
    return box_world(12.0, 12.0, (6.0, 6.0, 0.0))
