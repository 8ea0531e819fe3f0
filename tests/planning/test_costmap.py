import numpy as np
import pytest
from planning_helpers import corridor_grid, door_grid

from maslam.planning import Costmap, PlanningError
from maslam.slam.grid import OccupancyGrid


def test_inflation_uses_radius_plus_margin():
    d = np.zeros((30, 30), dtype=np.int8)
    d[15, 15] = 100
    cm = Costmap.from_grid(OccupancyGrid(d, 0.1), robot_radius_m=0.25, margin_m=0.05)
    # clearance is measured to the occupied cell's edge: 4 cells away = 0.35 m is fine,
    # 3 cells away = 0.25 m is not
    assert cm.traversable[15, 19] and not cm.traversable[15, 18]
    assert cm.traversable[19, 15] and not cm.traversable[17, 17]
    cm2 = Costmap.from_grid(OccupancyGrid(d, 0.1), robot_radius_m=0.35, margin_m=0.05)
    assert not cm2.traversable[15, 19]
    assert cm.clearance_m[15, 18] == pytest.approx(0.25)


def test_unknown_not_traversable_by_default_and_not_inflated():
    d = np.zeros((20, 40), dtype=np.int8)
    d[:, 30:] = -1
    g = OccupancyGrid(d, 0.1)
    cm = Costmap.from_grid(g)
    assert not cm.traversable[10, 30] and cm.traversable[10, 29]
    assert Costmap.from_grid(g, unknown_traversable=True).traversable[10, 35]


def test_exact_segment_traversal_catches_corner_clip():
    d = np.zeros((10, 10), dtype=np.int8)
    g = OccupancyGrid(d, 1.0)
    cm = Costmap.from_grid(g, robot_radius_m=0.1, margin_m=0.0)
    cm.traversable[5, 5] = False  # block one cell by hand
    # passes 1.5 mm below the cell's top-left corner (5, 6), far from the midpoint
    assert not cm.segment_valid_local((2.0, 7.5), (6.0, 5.498))
    assert cm.segment_valid_local((2.0, 7.5), (4.99, 6.01))
    cells = cm.segment_cells_local((0.5, 0.5), (3.5, 0.5))
    assert {tuple(c) for c in cells} == {(0, 0), (1, 0), (2, 0), (3, 0)}


def test_corridor_and_door_have_traversable_centres():
    cm = Costmap.from_grid(corridor_grid())
    assert cm.traversable[6, 50] and not cm.traversable[2, 50]
    cm = Costmap.from_grid(door_grid(0.8))
    assert cm.traversable[20, 40]  # the door's centre stays open for a 0.5 m robot


def test_bad_radius_is_an_error():
    with pytest.raises(PlanningError, match="robot_radius_m"):
        Costmap.from_grid(corridor_grid(), robot_radius_m=0.0)


@pytest.mark.parametrize("size", [10, 60])  # a short segment (cell walk) and a long one
def test_a_segment_through_a_blocked_cells_corner_is_invalid(size: int) -> None:
    d = np.zeros((size, size), dtype=np.int8)
    c = size // 2
    d[c, c] = 100  # only this cell is blocked with a 1 cm footprint
    cm = Costmap.from_grid(OccupancyGrid(d, 0.1, np.zeros(3)), robot_radius_m=0.01, margin_m=0.0)
    assert cm.traversable.sum() == size * size - 1
    corner = np.array([c * 0.1, c * 0.1])  # the blocked cell's lower-left corner
    # through that corner only, and not at the segment's midpoint (checked on its own)
    back, ahead = (0.45, 0.25) if size == 10 else (2.95, 1.05)
    a, b = corner + np.array([-back, back]), corner + np.array([ahead, -ahead])
    assert not cm.segment_valid_local(a, b)
    assert not cm.segment_valid_local(b, a)
    # shifted by a millimetre the segment clears the corner on the free side
    assert cm.segment_valid_local(a - 0.001, b - 0.001)
