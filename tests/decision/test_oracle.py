"""The privileged oracle: a route planned on the true map, and the explorer driving it."""

import math

import numpy as np
import pytest

from maslam.decision.errors import DecisionError
from maslam.decision.explorer import explorer_names, make_explorer
from maslam.decision.oracle import OracleExplorer, _TrueViews, open_tour, plan_oracle_route
from maslam.planning import polyline_length
from maslam.planning.costmap import Costmap
from maslam.sim.generator import generate_office
from maslam.slam.grid import OccupancyGrid


@pytest.fixture(scope="module")
def office():
    return generate_office(1, target_area_m2=40, flavour="rooms")


@pytest.fixture(scope="module")
def route(office):
    return plan_oracle_route(office)


def _distances(pts):
    return np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))


def test_open_tour_on_a_line_visits_in_order_from_the_start():
    xs = np.array([0.0, 5.0, 1.0, 4.0, 2.0, 3.0])
    order, length = open_tour(np.abs(xs[:, None] - xs[None, :]))
    assert order[0] == 0
    assert [xs[k] for k in order] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    assert length == pytest.approx(5.0)


def test_open_tour_is_near_the_brute_force_optimum():
    from itertools import pairwise, permutations

    rng = np.random.default_rng(3)
    exact = 0
    for _ in range(20):
        pts = rng.uniform(0, 10, (7, 2))
        d = _distances(pts)
        order, length = open_tour(d)
        assert sorted(order) == list(range(7)) and order[0] == 0
        assert length == pytest.approx(sum(d[a, b] for a, b in pairwise(order)))
        best = min(sum(d[a, b] for a, b in pairwise((0, *p))) for p in permutations(range(1, 7)))
        assert length <= 1.1 * best
        exact += length <= best + 1e-9
    assert exact >= 15
    with pytest.raises(DecisionError, match="square"):
        open_tour(np.zeros((2, 3)))


def test_route_sees_the_target_by_its_own_model(office, route):
    assert route.coverage >= 0.93
    assert len(route.points) >= 1 and route.length_m > 0
    # every viewpoint is a cell the inflated robot can stand on in the truth
    trav = Costmap.from_grid(office.grid, robot_radius_m=0.25, margin_m=0.05).traversable
    ij = office.grid.world_to_cell(route.points)
    assert trav[ij[:, 1], ij[:, 0]].all()
    # the tour is no shorter than the straight lines between its stops
    stops = np.vstack([office.start[None, :2], route.points])
    assert route.length_m >= np.hypot(*np.diff(stops, axis=0).T).sum() - 1e-6
    # a lower target needs no longer a route; the planner is deterministic
    low = plan_oracle_route(office, coverage=0.6)
    assert low.length_m <= route.length_m + 1e-9 and low.coverage >= 0.6
    again = plan_oracle_route(office)
    np.testing.assert_array_equal(again.points, route.points)


def test_views_stop_at_walls(office):
    views = _TrueViews(office, 8.0, 180)
    start = np.asarray(office.start[:2], dtype=np.float64)
    all_round = views.seen(start)
    ahead = views.seen(start, heading=0.0, fov_rad=math.radians(60))
    assert 0 < len(ahead) < len(all_round)
    assert np.isin(ahead, all_round).mean() > 0.95
    # nothing beyond a wall: a far shorter range sees a subset
    near = _TrueViews(office, 1.0, 180).seen(start)
    assert len(near) < len(all_round) and np.isin(near, all_round).mean() > 0.95


def test_bad_arguments_raise(office):
    with pytest.raises(DecisionError, match="coverage"):
        plan_oracle_route(office, coverage=1.0)
    with pytest.raises(DecisionError, match="needs the world"):
        make_explorer("oracle")
    assert "oracle" in explorer_names()


def _known_near_start(world, radius_m=2.0):
    """A SLAM map stand-in: ``world``'s truth within ``radius_m`` of its start, unknown
    elsewhere (the map frame taken as the world frame)."""
    g = world.grid
    start = np.asarray(world.start, dtype=np.float64)
    jj, ii = np.mgrid[0 : g.data.shape[0], 0 : g.data.shape[1]]
    xy = g.cell_to_world(np.column_stack([ii.ravel(), jj.ravel()])).reshape(*ii.shape, 2)
    near = np.hypot(*(xy - start[:2]).transpose(2, 0, 1)) < radius_m
    data = np.full_like(g.data, -1)
    data[near] = g.data[near]
    return OccupancyGrid(data, g.resolution, g.origin)


def test_the_explorer_heads_along_the_route_within_the_known_map(office, route):
    # the SLAM map frame taken as the world frame (map_to_world identity)
    ex = OracleExplorer(world=office, coverage=0.93, map_to_world=np.zeros(3))
    g = office.grid
    start = np.asarray(office.start, dtype=np.float64)
    known = _known_near_start(office)
    d = ex.decide(known, start)
    assert d is not None and d.hold and d.look_around_m2 == ex.look_around_m2
    assert np.hypot(*(d.target - start[:2])) < 2.0
    cell = known.world_to_cell(d.target[None])[0]
    assert known.free_mask()[cell[1], cell[0]]  # a target the run's planner can reach
    # with the whole truth known, every viewpoint's view is seen: frontier takes over
    ex.reset()
    d = ex.decide(OccupancyGrid(g.data.copy(), g.resolution, g.origin), start)
    assert ex._next == len(route.points) and not ex.on_route
    assert d is None or not d.hold


def test_the_rest_of_a_run_is_planned_from_what_was_seen(office, route):
    from maslam.decision.oracle import explorable_cells

    cells = explorable_cells(office)
    assert len(cells) == int(office.explorable_mask.sum())
    # half the office seen (the cells west of the median): the route covers the rest
    seen = cells[:, 0] < np.median(cells[:, 0])
    here = np.asarray(office.start[:2], dtype=np.float64)
    rest = plan_oracle_route(office, start_xy=here, seen=seen)
    assert rest.coverage >= 0.93 and len(rest.points) >= 1
    # everything seen: nothing left to plan
    done = plan_oracle_route(office, start_xy=here, seen=np.ones(len(cells), dtype=bool))
    assert len(done.points) == 0 and done.length_m == 0.0
    with pytest.raises(DecisionError, match="one flag per explorable cell"):
        plan_oracle_route(office, seen=np.ones(3, dtype=bool))
    # the explorer reads the same mask off a SLAM map: the truth itself is all seen
    ex = OracleExplorer(world=office, map_to_world=np.zeros(3))
    g = office.grid
    assert ex.seen_mask(OccupancyGrid(g.data.copy(), g.resolution, g.origin)).all()
    blank = OccupancyGrid(np.full_like(g.data, -1), g.resolution, g.origin)
    assert not ex.seen_mask(blank).any()


def test_the_same_target_from_the_same_spot_is_not_given_again(office):
    """No headway (the planner stops short of a held target): the oracle does not ask
    for the same place a second time from where it stands."""
    ex = OracleExplorer(world=office, coverage=0.93, map_to_world=np.zeros(3))
    start = np.asarray(office.start, dtype=np.float64)
    known = _known_near_start(office)
    first = ex.decide(known, start)
    assert first is not None and first.hold
    again = ex.decide(known, start)  # the robot did not move, the map did not change
    assert again is None or not again.hold or np.hypot(*(again.target - first.target)) >= 0.3
    assert ex._stalls == 1 or ex.passed_over >= 1


def test_bad_driving_arguments_raise(office):
    with pytest.raises(DecisionError, match="near_m and local_m"):
        OracleExplorer(world=office, near_m=0.0)
    with pytest.raises(DecisionError, match="near_m and local_m"):
        OracleExplorer(world=office, local_m=-1.0)


def test_the_way_on_follows_a_path_clear_of_corners():
    """Round the end of a wall the shortest path hugs the corner at the footprint's
    clearance; the centred path the explorer follows keeps the room the truth leaves."""
    from maslam.decision.oracle import _TruePaths

    res = 0.05
    data = np.zeros((100, 100), dtype=np.int8)  # 5 x 5 m, walled round
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    data[: round(3.0 / res), round(2.5 / res)] = 100  # a divider open at the north end
    grid = OccupancyGrid(data, res, np.zeros(3))
    paths = _TruePaths(grid, robot_radius_m=0.25, margin_m=0.05)
    clearance = Costmap.from_grid(grid, robot_radius_m=0.25, margin_m=0.0).clearance_m

    def least_clearance(path):
        ij = grid.world_to_cell(path)
        return float(clearance[ij[:, 1], ij[:, 0]].min())

    a, b = np.array([1.0, 1.0]), np.array([4.0, 1.0])
    plain, centred = paths.path(a, b), paths.centred_path(a, b)
    np.testing.assert_allclose(plain[0], a, atol=res)
    np.testing.assert_allclose(centred[-1], b, atol=res)
    assert least_clearance(plain) < 0.3 + 0.08  # round the divider's end at 0.3 m
    assert least_clearance(centred) >= 0.3 + 0.15 - res  # the widest extra clearance
    # a start beside the divider is moved at most 0.5 m to the roomier cells
    tight = np.array([2.2, 1.0])  # 0.3 m from the divider
    start = paths.centred_path(tight, b)[0]
    assert 0.0 < np.hypot(*(start - tight)) <= 0.5 * math.sqrt(2)
    # no room anywhere (a corridor 0.7 m wide): the plain path
    narrow = np.full((40, 100), 100, dtype=np.int8)
    narrow[13:27, 2:-2] = 0
    g2 = OccupancyGrid(narrow, res, np.zeros(3))
    p2 = _TruePaths(g2, robot_radius_m=0.25, margin_m=0.05)
    a2, b2 = np.array([0.5, 1.0]), np.array([4.5, 1.0])
    np.testing.assert_allclose(p2.centred_path(a2, b2), p2.path(a2, b2))
    # room only by a long way round (a door 0.7 m wide, or a wide gap far east): the
    # door, by the plain path
    split = np.zeros((100, 100), dtype=np.int8)
    split[0, :] = split[-1, :] = split[:, 0] = split[:, -1] = 100
    split[50, :] = 100
    split[50, round(1.0 / res) : round(1.7 / res)] = 0  # the door
    split[50, round(3.8 / res) : -1] = 0  # the wide gap
    p3 = _TruePaths(OccupancyGrid(split, res, np.zeros(3)), robot_radius_m=0.25, margin_m=0.05)
    a3, b3 = np.array([1.35, 1.0]), np.array([1.35, 4.0])
    np.testing.assert_allclose(p3.centred_path(a3, b3), p3.path(a3, b3))
    assert polyline_length(p3.path(a3, b3)) < 3.5
