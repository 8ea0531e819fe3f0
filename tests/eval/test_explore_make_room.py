"""Physics mode's way out of a wedge: backing off after paths blocked before the robot
moved (eval/explore.py, ``ExplorationRun._make_room``)."""

import math

import numpy as np
import pytest
from loop_fakes import FixedGridSlam

from maslam.decision.frontier import FrontierExplorer
from maslam.eval.config import MaslamConfig
from maslam.eval.errors import EvalError
from maslam.eval.explore import ExplorationRun
from maslam.sim.generator import generate_office
from maslam.slam.grid import OccupancyGrid

RES = 0.05


def _box(x0: float, x1: float) -> OccupancyGrid:
    """Free space for x in [x0, x1] m and y in [0, 2] m inside a 4 x 2.4 m grid of walls."""
    data = np.full((round(2.4 / RES), round(4.0 / RES)), 100, dtype=np.int8)
    data[round(0.2 / RES) : round(2.2 / RES), round(x0 / RES) : round(x1 / RES)] = 0
    return OccupancyGrid(data, RES, np.array([0.0, -0.2, 0.0]))


class _Robot:
    """A unicycle that does what it is told (no walls), without scans."""

    collisions = 0

    def __init__(self, pose):
        self.pose = np.asarray(pose, dtype=np.float64)
        self.time_ns = 0
        self.cmd = (0.0, 0.0)

    def odometry_pose(self):
        return self.pose.copy()

    def apply_command(self, v, w):
        self.cmd = (v, w)

    def advance(self, dt):
        v, w = self.cmd
        self.pose += [v * dt * math.cos(self.pose[2]), v * dt * math.sin(self.pose[2]), w * dt]
        self.time_ns += round(dt * 1e9)
        return []


def _run(grid, pose, **kw):
    robot = _Robot(pose)
    run = ExplorationRun(
        generate_office(1, target_area_m2=40, flavour="rooms"),
        FrontierExplorer(robot_radius_m=0.25),
        robot,
        FixedGridSlam(grid),
        mode="physics",
        **kw,
    )
    run._odom_scan = robot.pose.copy()
    run._est_scan = robot.pose.copy()
    return run, robot


def test_a_wedged_robot_backs_off_as_far_as_the_map_shows_room():
    # facing a wall 0.2 m ahead (inside its 0.25 m footprint), open space behind
    grid = _box(0.2, 3.8)
    run, robot = _run(grid, [3.6, 1.0, 0.0])
    moved = run._make_room(grid)
    assert moved == pytest.approx(0.2, abs=0.02)
    assert robot.pose[0] == pytest.approx(3.4, abs=0.02) and robot.pose[1] == pytest.approx(1.0)
    assert robot.cmd == (0.0, 0.0) and run.record.room_backoffs == 1
    # a shorter limit backs off less
    run, robot = _run(grid, [3.6, 1.0, 0.0], make_room_m=0.1)
    assert run._make_room(grid) == pytest.approx(0.1, abs=0.02)


def test_no_room_behind_means_no_move():
    # centred in a 0.4 m wide box: a step back comes nearer the wall behind
    grid = _box(1.0, 1.4)
    run, robot = _run(grid, [1.2, 1.0, 0.0])
    assert run._make_room(grid) == 0.0
    assert robot.pose[0] == pytest.approx(1.2) and run.record.room_backoffs == 0


def test_backing_off_stops_where_the_footprint_would_come_nearer_a_wall():
    # the wall behind (cell centres at x = 2.975 m) comes within the footprint, less
    # 3 cm of map noise, 0.15 m back: the robot stops there, short of the 0.2 m limit
    grid = _box(3.0, 3.8)
    run, robot = _run(grid, [3.35, 1.0, 0.0])
    assert run._make_room(grid) == pytest.approx(0.15, abs=0.02)
    assert robot.pose[0] - 2.975 >= 0.25 - 0.03 - 0.01


def test_the_option_is_validated_and_reaches_the_run():
    grid = _box(0.2, 3.8)
    for bad in ({"make_room_after": -1}, {"make_room_after": 1.5}, {"make_room_m": 0.0}):
        with pytest.raises(EvalError, match="make_room"):
            _run(grid, [1.0, 1.0, 0.0], **bad)
    assert MaslamConfig().eval.explore_make_room_after == 8
    with pytest.raises(ValueError):
        MaslamConfig.model_validate({"eval": {"explore_make_room_after": -1}})
