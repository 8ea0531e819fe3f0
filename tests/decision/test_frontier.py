"""The frontier explorer on hand-made grids."""

import numpy as np
import pytest

from maslam.decision.explorer import Decision, make_explorer
from maslam.planning.costmap import Costmap
from maslam.planning.grid_search import path_cost_field
from maslam.slam.grid import OccupancyGrid


def corridor(unknown_east: bool = True, wall_gap: bool = False) -> OccupancyGrid:
    """A 10 m x 2 m corridor (0.1 m), walls north/south/west; east end unknown."""
    d = np.full((24, 120), -1, np.int8)
    d[2:22, 0:100] = 0
    d[1, 0:100] = 100
    d[22, 0:100] = 100
    d[1:23, 0] = 100
    if not unknown_east:
        d[1:23, 99] = 100
    return OccupancyGrid(d, 0.1)


def test_path_cost_field_is_geodesic():
    g = corridor(unknown_east=False)
    cm = Costmap.from_grid(g, robot_radius_m=0.25, margin_m=0.0)
    cost = path_cost_field(cm, np.array([10, 12]))
    assert cost[12, 10] == 0.0
    assert cost[12, 60] == pytest.approx(5.0, abs=1e-9)  # straight along the corridor
    assert np.isinf(cost[0, 0])  # a wall cell


def test_picks_the_open_end_and_faces_it():
    e = make_explorer("frontier")
    d = e.decide(corridor(), np.array([1.0, 1.2, 0.0]), None)
    assert isinstance(d, Decision)
    assert d.target[0] > 9.0  # near the frontier at x = 10 m
    assert d.look_at is not None and d.look_at[0] >= d.target[0] - 1e-9
    assert d.info["frontiers"] >= 1


def test_no_frontier_means_done():
    e = make_explorer("frontier")
    assert e.decide(corridor(unknown_east=False), np.array([1.0, 1.2, 0.0]), None) is None


def test_unreachable_target_is_never_picked_again():
    e = make_explorer("frontier")
    g = corridor()
    pose = np.array([1.0, 1.2, 0.0])
    first = e.decide(g, pose, None)
    e.report_unreachable(first.target)
    second = e.decide(g, pose, None)
    assert second is None or np.linalg.norm(second.target - first.target) > 0.5


def test_frontier_behind_a_wall_is_not_approached_through_it():
    # Unknown space beyond the closed east wall, 0.2 m away: no reachable approach.
    g = corridor(unknown_east=False)
    g.data[2:22, 100:102] = 0  # a free sliver outside the wall, next to unknown
    e = make_explorer("frontier", approach_m=0.6)
    assert e.decide(g, np.array([1.0, 1.2, 0.0]), None) is None


@pytest.mark.parametrize("origin", [(0.0, 0.0, 0.0), (-3.2, 1.7, 0.6)])
def test_blacklist_mask_matches_the_pointwise_test(origin):
    grid = OccupancyGrid(np.zeros((70, 90), dtype=np.int8), 0.05, origin=np.array(origin))
    ex = make_explorer("frontier")
    rng = np.random.default_rng(0)
    jj, ii = np.nonzero(np.ones(grid.shape, dtype=bool))
    xy = grid.cell_to_world(np.column_stack([ii, jj]))
    for p in xy[rng.integers(0, len(xy), 6)]:
        ex.report_unreachable(p + rng.normal(0, 0.02, 2))
    ex.report_unreachable(xy[0] - 0.2)  # near the map edge, partly outside
    b = np.asarray(ex._blacklist)  # the point-wise test, every cell against every target
    ref = (((xy[:, None, :] - b[None, :, :]) ** 2).sum(axis=2) <= ex.blacklist_radius_m**2).any(1)
    got = ex._blacklist_mask(grid)[jj, ii]
    assert ref.any() and not ref.all()
    assert np.array_equal(got, ref)


def test_grow_labels_reaches_like_the_masked_dilation_and_nearest_wins():
    from scipy import ndimage

    from maslam.decision._kernels import grow_labels

    rng = np.random.default_rng(1)
    passable = rng.random((40, 50)) > 0.25
    labels = np.zeros((40, 50), dtype=np.int32)
    for k, (j, i) in enumerate(rng.integers(0, 40, (6, 2)), start=1):
        labels[j, i] = k
        passable[j, i] = True
    four = ndimage.generate_binary_structure(2, 1)
    got = grow_labels(labels, passable, 5)
    reach = ndimage.binary_dilation(labels > 0, structure=four, iterations=5, mask=passable)
    assert np.array_equal(got > 0, reach)
    # every reached cell carries a label whose source is among the nearest (4-conn steps)
    dist = np.full((6, *labels.shape), np.inf)
    for k in range(1, 7):
        grown = labels == k
        for step in range(6):
            dist[k - 1][grown & np.isinf(dist[k - 1])] = step
            grown = ndimage.binary_dilation(grown, structure=four, mask=passable)
    jj, ii = np.nonzero(reach)
    best = dist[:, jj, ii].min(axis=0)
    assert np.all(dist[got[jj, ii] - 1, jj, ii] == best)
