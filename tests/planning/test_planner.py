import time

import numpy as np
import pytest
from planning_helpers import (
    clutter_grid,
    corridor_grid,
    dense_path_valid,
    door_grid,
    random_free_points,
    two_rooms_grid,
    walled,
)

from maslam.planning import Costmap, PlanningError, grid_shortest_path, plan, polyline_length
from maslam.slam.grid import OccupancyGrid

OMPL_PLANNERS = ["rrtconnect", "prmstar", "bitstar", "rrtstar"]


@pytest.mark.parametrize("planner", [*OMPL_PLANNERS, "grid"])
def test_straight_corridor(planner):
    cm = Costmap.from_grid(corridor_grid())
    r = plan(cm, (0.5, 0.6, 0.0), (9.5, 0.6), planner=planner, seed=3)
    assert r.ok and r.reason == "ok"
    assert r.length_m == pytest.approx(9.0, abs=0.05)
    assert np.allclose(r.path[0], (0.5, 0.6)) and np.allclose(r.path[-1], (9.5, 0.6))
    assert dense_path_valid(cm, r.path)


@pytest.mark.parametrize("planner", [*OMPL_PLANNERS, "grid"])
def test_narrow_door(planner):
    g = door_grid(0.8)
    cm = Costmap.from_grid(g)
    start, goal = (0.5, 3.0), (6.5, 5.0)
    r = plan(cm, start, goal, planner=planner, time_budget_s=0.2)
    assert r.ok, r.reason
    assert dense_path_valid(cm, r.path)
    ref = grid_shortest_path(cm, g.world_to_cell([start])[0], g.world_to_cell([goal])[0])
    assert r.length_m <= 1.1 * polyline_length(g.cell_to_world(ref))
    # a door narrower than the robot plus margin closes the passage
    assert plan(door_grid(0.4), start, goal, planner=planner).reason == "unreachable"


def test_unreachable_room_is_reported_fast_without_ompl(monkeypatch):
    from maslam.planning import ompl_facade

    def boom(*a, **k):
        raise AssertionError("OMPL must not be called for a disconnected goal")

    monkeypatch.setattr(ompl_facade, "solve", boom)
    cm = Costmap.from_grid(two_rooms_grid())
    t = time.perf_counter()
    r = plan(cm, (1.0, 2.0), (7.0, 2.0))
    assert (time.perf_counter() - t) < 0.5
    assert not r.ok and r.reason == "unreachable" and r.path is None
    assert r.length_m == float("inf")


def test_goal_in_unknown_space_is_blocked_but_next_to_it_is_fine():
    d = walled(60, 30)
    d[1:-1, 35:] = -1  # the right part is unexplored
    g = OccupancyGrid(d, 0.1)
    cm = Costmap.from_grid(g)
    assert plan(cm, (1.0, 1.5), (4.5, 1.5)).reason == "goal_blocked"
    near = plan(cm, (1.0, 1.5), (3.45, 1.5))  # the last free cell before unknown
    assert near.ok and dense_path_valid(cm, near.path)
    # unknown_traversable lets the planner go there
    assert plan(g, (1.0, 1.5), (4.5, 1.5), unknown_traversable=True).ok


def test_goal_in_wall_or_inflation_or_outside_is_blocked_unless_snapped():
    cm = Costmap.from_grid(corridor_grid())
    assert plan(cm, (0.5, 0.6), (5.0, 0.05)).reason == "goal_blocked"  # in the wall
    assert plan(cm, (0.5, 0.6), (5.0, 0.3)).reason == "goal_blocked"  # in the inflation
    assert plan(cm, (0.5, 0.6), (50.0, 0.6)).reason == "goal_blocked"  # off the map
    r = plan(cm, (0.5, 0.6), (5.0, 0.3), goal_snap_m=0.5)
    assert r.ok and dense_path_valid(cm, r.path)
    assert abs(r.path[-1][1] - 0.3) < 0.5


def test_start_in_inflation_escapes_first():
    cm = Costmap.from_grid(corridor_grid())
    start = np.array([3.0, 0.22, 0.0])  # 0.12 m from the wall cells' centres
    assert not cm.points_valid(start[None, :2])[0]
    r = plan(cm, start, (8.0, 0.6))
    assert r.ok and r.escaped_start
    assert np.allclose(r.path[0], start[:2])
    assert cm.points_valid(r.path[1:2])[0]
    assert dense_path_valid(cm, r.path[1:])  # everything after the escape is clear
    assert not plan(cm, (3.0, 0.6), (8.0, 0.6)).escaped_start


def test_start_in_wall_or_off_map_is_blocked():
    cm = Costmap.from_grid(two_rooms_grid())
    assert plan(cm, (-5.0, 2.0), (2.0, 2.0)).reason == "start_blocked"


def test_empty_map_gives_the_straight_line():
    g = OccupancyGrid(np.zeros((50, 50), dtype=np.int8), 0.1, np.array([2.0, 3.0, 0.0]))
    r = plan(g, (2.5, 3.5), (6.5, 7.0))
    assert r.ok and len(r.path) == 2
    assert r.length_m == pytest.approx(np.hypot(4.0, 3.5))


@pytest.mark.parametrize("planner", ["rrtconnect", "grid"])
def test_random_pairs_are_collision_free_and_near_grid_optimal(planner):
    g = clutter_grid(1)
    cm = Costmap.from_grid(g)
    pts = random_free_points(cm, 24, seed=5)
    ratios = []
    for a, b in zip(pts[::2], pts[1::2], strict=True):
        r = plan(cm, a, b, planner=planner, time_budget_s=0.1)
        ref = grid_shortest_path(cm, g.world_to_cell([a])[0], g.world_to_cell([b])[0])
        if ref is None:
            assert r.reason == "unreachable"
            continue
        assert r.ok, r.reason
        assert dense_path_valid(cm, r.path)
        ref_len = polyline_length(g.cell_to_world(ref))
        if ref_len > 1.0:
            ratios.append(r.length_m / ref_len)
    assert len(ratios) >= 6
    assert np.mean(ratios) <= 1.10


def test_rotated_grid_origin_paths_stay_valid():
    g0 = clutter_grid(2)
    g = OccupancyGrid(g0.data, 0.1, np.array([1.0, -2.0, 0.6]))
    cm = Costmap.from_grid(g)
    pts = random_free_points(cm, 6, seed=1)
    for a, b in zip(pts[::2], pts[1::2], strict=True):
        r = plan(cm, a, b, planner="grid")
        if r.ok:
            assert dense_path_valid(cm, r.path)


def test_timeout_without_fallback_and_bad_arguments():
    cm = Costmap.from_grid(clutter_grid(3))
    pts = random_free_points(cm, 40, seed=2)
    pairs = [(a, b) for a in pts for b in pts if np.linalg.norm(a - b) > 8.0]
    a, b = next((a, b) for a, b in pairs if plan(cm, a, b, planner="grid").ok)
    r = plan(cm, a, b, time_budget_s=1e-6, grid_fallback=False)
    assert r.reason in ("timeout", "ok")  # a 1 us budget almost always times out
    fb = plan(cm, a, b, time_budget_s=1e-6)
    assert fb.ok
    with pytest.raises(PlanningError, match="planner"):
        plan(cm, a, b, planner="astar")
    with pytest.raises(PlanningError, match="time_budget_s"):
        plan(cm, a, b, time_budget_s=0.0)


def test_goal_snap_stays_in_the_component_the_start_can_reach() -> None:
    """A goal beside a wall snaps to a reachable cell, never to the wall's far side."""
    d = np.zeros((30, 60), dtype=np.int8)  # 6 m x 3 m at 0.1 m
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    d[:, 30] = 100  # a closed wall at x = 3.0 .. 3.1 m
    g = OccupancyGrid(d, 0.1, np.zeros(3))
    start, goal = np.array([1.0, 1.5]), np.array([3.3, 1.5])  # goal 0.2 m past the wall
    kw = {"planner": "grid", "robot_radius_m": 0.25, "margin_m": 0.05}
    # the nearest traversable cells (x = 3.45 m) lie beyond the wall: not reachable
    assert plan(g, start, goal, goal_snap_m=0.5, **kw).reason == "goal_blocked"
    # a wider snap radius reaches the start's side of the wall (x = 2.65 m)
    r = plan(g, start, goal, goal_snap_m=0.7, **kw)
    assert r.ok and r.path[-1][0] == pytest.approx(2.65) and r.path[-1][0] < 3.0


def test_push_spacing_moves_straight_edges_away_from_a_door_jamb():
    from planning_helpers import door_grid

    g = door_grid(1.0)
    cm = Costmap.from_grid(g, robot_radius_m=0.25, margin_m=0.0)
    start, goal = (2.0, 2.5), (4.0, 2.5)  # both low: the shortest path hugs the lower jamb

    def clearances(path):
        pts = np.vstack([path[k] + (path[k + 1] - path[k]) * t for k in range(len(path) - 1)
                         for t in np.linspace(0, 1, 40)])  # fmt: skip
        return cm.clearance_at_local(cm.to_local(pts))

    plain = plan(cm, start, goal, planner="grid", comfort_clearance_m=0.1)
    spaced = plan(cm, start, goal, planner="grid", comfort_clearance_m=0.1, push_spacing_m=0.25)
    assert plain.ok and spaced.ok
    assert cm.path_valid(spaced.path) and len(spaced.path) > len(plain.path)
    near = 0.35  # inflation + comfort
    c0, c1 = clearances(plain.path), clearances(spaced.path)
    # less of the path runs inside the comfort band, and never closer than before
    assert (c1 < near).mean() < 0.8 * (c0 < near).mean()
    assert c1.min() >= c0.min() - 1e-9


@pytest.mark.parametrize("planner", OMPL_PLANNERS)
def test_ompl_objects_freed_before_exit(planner):
    """Plans on costmaps that go out of scope leave no OMPL objects alive at interpreter
    exit (a reference cycle through the C++ side made nanobind print leak reports)."""
    import subprocess
    import sys

    code = (
        "import gc, numpy as np\n"
        "from maslam.planning import plan\n"
        "from maslam.slam.grid import OccupancyGrid\n"
        "d = np.zeros((100, 100), np.int8); d[40:60, 50] = 100\n"
        "for k in range(3):\n"
        "    g = OccupancyGrid(d, 0.1, np.zeros(3))\n"
        f"    r = plan(g, (1.0, 5.0, 0.0), (9.0, 5.0), planner={planner!r}, time_budget_s=0.1)\n"
        "    assert r.ok, r.reason\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "leaked" not in out.stderr, out.stderr[-2000:]
