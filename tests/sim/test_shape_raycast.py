"""The exact shape ray caster: hand-worked ranges and agreement with pybullet."""

import math

import numpy as np
import pytest

from maslam.sim.raycast import ShapeRaycaster
from maslam.slam.errors import InputError


def test_box_and_circle_ranges_are_exact():
    # a wall box whose near face is at x = 3 (centre 3.1, 0.2 thick, 4 m long), a
    # 45 deg rotated square, and a circle of radius 0.5 at (0, -4)
    boxes = [[3.1, 0.0, 0.2, 4.0, 0.0], [-3.0, 0.0, 1.0, 1.0, math.pi / 4]]
    rc = ShapeRaycaster(boxes, [[0.0, -4.0, 0.5]])
    angles = np.array([0.0, math.atan2(1.9, 3.0), math.pi, -math.pi / 2, math.pi / 2])
    r = rc.cast([0.0, 0.0, 0.0], angles, 8.0)
    assert r[0] == pytest.approx(3.0, abs=1e-6)
    assert r[1] == pytest.approx(math.hypot(3.0, 1.9), abs=1e-5)  # near the box's end
    assert r[2] == pytest.approx(3.0 - math.sqrt(0.5), abs=1e-6)  # the square's corner
    assert r[3] == pytest.approx(3.5, abs=1e-6)  # the circle
    assert np.isinf(r[4])  # nothing up there
    # the sensor's yaw turns the beams; a short range cuts them
    r2 = rc.cast([0.0, 0.0, math.pi / 2], np.array([-math.pi / 2]), 8.0)
    assert r2[0] == pytest.approx(3.0, abs=1e-6)
    assert np.isinf(rc.cast([0.0, 0.0, 0.0], np.array([0.0]), 2.5)[0])


def test_beams_parallel_to_a_face_and_from_inside():
    rc = ShapeRaycaster([[0.0, 2.0, 2.0, 1.0, 0.0]])  # x in [-1, 1], y in [1.5, 2.5]
    # along the line y = 1.5 (the face's own line) from outside: touches the face
    r = rc.cast([-3.0, 1.5, 0.0], np.array([0.0]), 8.0)
    assert r[0] == pytest.approx(2.0, abs=1e-6)
    # beside the box, parallel to it: no hit
    assert np.isinf(rc.cast([-3.0, 1.4, 0.0], np.array([0.0]), 8.0)[0])
    # a sensor inside a shape sees it at 0
    assert rc.cast([0.0, 2.0, 0.3], np.array([0.0, 1.0]), 8.0).tolist() == [0.0, 0.0]
    ci = ShapeRaycaster(np.zeros((0, 5)), [[0.0, 0.0, 1.0]])
    assert ci.cast([0.2, 0.0, 0.0], np.array([0.0]), 8.0)[0] == 0.0


def test_bad_shapes_and_poses_are_refused():
    with pytest.raises(InputError):
        ShapeRaycaster([[0.0, 0.0, -1.0, 1.0, 0.0]])
    with pytest.raises(InputError):
        ShapeRaycaster([[0.0, np.nan, 1.0, 1.0, 0.0]])
    with pytest.raises(InputError):
        ShapeRaycaster(np.zeros((0, 5))).cast([0.0, 0.0], np.array([0.0]), 8.0)


def test_matches_pybullet_on_a_built_in_world():
    from maslam.sim.robot import PhysicsRobot
    from maslam.sim.worlds import load_world

    w = load_world("env2")
    rng = np.random.default_rng(0)
    free = np.argwhere(w.explorable_mask)
    close = total = 0
    with PhysicsRobot(w, lidar_backend="pybullet") as pb_robot:
        shapes = ShapeRaycaster(w.solid_boxes(), w.circles)
        for _ in range(40):
            j, i = free[rng.integers(len(free))]
            xy = w.grid.cell_to_world(np.array([[i, j]]))[0]
            p = np.array([xy[0], xy[1], rng.uniform(-3, 3)])
            a = pb_robot.true_ranges(p).astype(float)
            b = shapes.cast(p, pb_robot.lidar.angles(), pb_robot.lidar.range_max).astype(float)
            with np.errstate(invalid="ignore"):
                same = (np.isinf(a) & np.isinf(b)) | (np.abs(a - b) <= 1e-3)
            close += int(same.sum())
            total += len(a)
    # pybullet's box margins disagree only on beams that graze a corner
    assert close >= 0.995 * total


def test_physics_robot_picks_the_backend():
    from maslam.sim.errors import SimError
    from maslam.sim.robot import PhysicsRobot
    from maslam.sim.worlds import load_world

    w = load_world("env3")
    with PhysicsRobot(w) as r:
        assert r.lidar_backend == "shapes"
    with PhysicsRobot(w, lidar_backend="pybullet") as r:
        assert r.lidar_backend == "pybullet"
    with pytest.raises(SimError, match="lidar_backend"):
        PhysicsRobot(w, lidar_backend="laser")
