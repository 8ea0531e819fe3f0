"""The exploration loop's way out of a room whose door map noise has narrowed."""

import numpy as np
import pytest
from loop_fakes import FixedGridSlam

from maslam.decision.frontier import FrontierExplorer
from maslam.eval import explore as explore_module
from maslam.eval.errors import EvalError
from maslam.eval.explore import ExplorationRun
from maslam.sim.generator import generate_office
from maslam.slam.grid import OccupancyGrid

RES = 0.05


def _two_rooms(small_w_m: float, big_w_m: float, door_m: float) -> OccupancyGrid:
    """Room A (x in [0, small_w_m]) and room B (to its east, big_w_m wide), both 4 m
    tall, joined by a door ``door_m`` wide; the east half of B is unknown (a frontier)."""
    w = round((small_w_m + big_w_m + 0.3) / RES)
    h = round(4.2 / RES)
    data = np.full((h, w), 100, dtype=np.int8)
    wall = round(0.1 / RES)
    a1 = wall + round(small_w_m / RES)
    data[wall:-wall, wall:a1] = 0  # room A
    b0 = a1 + wall
    data[wall:-wall, b0:-wall] = 0  # room B
    mid, half = h // 2, round(door_m / RES / 2)
    data[mid - half : mid + half, a1:b0] = 0  # the door
    data[wall:-wall, b0 + (w - wall - b0) // 2 : -wall] = -1  # B's unexplored half
    return OccupancyGrid(data, RES, np.zeros(3))


class _Robot:
    time_ns = 0
    collisions = 0

    def odometry_pose(self):
        return np.zeros(3)


def _run(grid, pose, **kw):
    run = ExplorationRun(
        generate_office(1, target_area_m2=40, flavour="rooms"),
        FrontierExplorer(robot_radius_m=0.25),
        _Robot(),
        FixedGridSlam(grid),
        mode="fast",
        planner="grid",
        **kw,
    )
    run._est_scan = np.asarray(pose, dtype=np.float64)
    return run


def test_a_robot_shut_into_a_small_room_squeezes_through_the_door():
    grid = _two_rooms(1.5, 30.0, door_m=0.5)  # too narrow for a 0.25 m radius
    pose = [0.85, 2.1, 0.0]
    assert FrontierExplorer(robot_radius_m=0.25).decide(grid, np.asarray(pose)) is None
    run = _run(grid, pose)
    assert run._trapped(grid, np.asarray(pose))
    target, path = run._decide_and_plan()
    assert target[0] > 1.7 and path[-1][0] > 1.7  # beyond the door, in room B
    assert run.record.squeezed == 1
    assert run._radius_now == pytest.approx(0.20)
    # with the squeeze off the robot stops there
    off = _run(grid, pose, squeeze_m=0.0)
    assert off._decide_and_plan() is None


def test_a_large_room_with_a_long_frontier_behind_its_narrowed_door_squeezes():
    # the robot's room is most of the known space (the fraction test does not fire),
    # but a 3.8 m frontier is left behind the door: the Willow Garage start room
    grid = _two_rooms(10.0, 2.0, door_m=0.5)
    pose = [5.0, 2.1, 0.0]
    run = _run(grid, pose)
    assert run._trapped(grid, np.asarray(pose))
    target, _path = run._decide_and_plan()
    assert target[0] > 10.2 and run.record.squeezed == 1
    # with that test off (or a longer threshold) it is a natural stop
    for kw in ({"squeeze_frontier_m": 0.0}, {"squeeze_frontier_m": 5.0}):
        off = _run(grid, pose, **kw)
        assert not off._trapped(grid, np.asarray(pose))
        assert off._decide_and_plan() is None and off.record.squeezed == 0


def test_a_door_narrowed_by_two_cells_a_side_takes_the_second_squeeze(monkeypatch):
    # 0.4 m: too narrow for the first squeeze (0.20 m radius), wide enough for the
    # second (0.15 m); on 0.1 m SLAM cells a door the robot came through can read so
    grid = _two_rooms(1.5, 30.0, door_m=0.4)
    pose = [0.85, 2.1, 0.0]
    assert FrontierExplorer(robot_radius_m=0.20).decide(grid, np.asarray(pose)) is None
    run = _run(grid, pose)
    target, path = run._decide_and_plan()
    assert target[0] > 1.7 and path[-1][0] > 1.7
    assert run.record.squeezed == 1 and run._radius_now == pytest.approx(0.15)
    # with one squeeze of 0.05 m only (the old loop) the robot stays shut in
    monkeypatch.setattr(explore_module, "SQUEEZE_STEPS", 1)
    assert _run(grid, pose)._decide_and_plan() is None


def test_a_finished_exploration_does_not_squeeze_into_narrow_rooms():
    # a door too narrow even for the squeezed footprint: no squeezed decision, a stop
    grid = _two_rooms(10.0, 2.0, door_m=0.3)
    pose = [5.0, 2.1, 0.0]
    run = _run(grid, pose)
    assert run._decide_and_plan() is None
    assert run.record.squeezed == 0


def test_squeeze_must_be_smaller_than_the_footprint():
    with pytest.raises(EvalError, match="squeeze"):
        _run(_two_rooms(2.0, 4.0, 0.6), [1.0, 2.1, 0.0], squeeze_m=0.3)
