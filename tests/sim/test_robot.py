"""Robots: commanded motion, odometry drift, collisions, scan schedule, fast paths."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from _simworlds import NOISE_OFF, box_world

from maslam.sim.errors import SimError
from maslam.sim.lidar import LidarModel
from maslam.sim.odometry import OdometryDrift
from maslam.sim.robot import FastRobot, PhysicsRobot, make_robot
from maslam.sim.source import SensorSource
from maslam.slam import pose2


def expected_arc(start, v, w, t):
    x, y, th = start
    if abs(w) < 1e-12:
        return np.array([x + v * t * math.cos(th), y + v * t * math.sin(th), th])
    th1 = th + w * t
    return np.array(
        [
            x + v / w * (math.sin(th1) - math.sin(th)),
            y - v / w * (math.cos(th1) - math.cos(th)),
            th1,
        ]
    )


@pytest.mark.parametrize("cls", [PhysicsRobot, FastRobot])
@pytest.mark.parametrize("v,w", [(0.3, 0.0), (0.3, 0.2), (0.45, -0.3)])
def test_commanded_motion_reaches_expected_pose(big_box, cls, v, w):
    robot = cls(big_box, **NOISE_OFF)
    robot.apply_command(v, w)
    robot.advance(10.0)
    got = robot.ground_truth_pose()
    want = expected_arc(big_box.start, v, w, 10.0)
    tol_xy, tol_th = (0.1, 0.05) if cls is PhysicsRobot else (1e-6, 1e-9)
    assert math.hypot(got[0] - want[0], got[1] - want[1]) < tol_xy
    assert abs(float(pose2.wrap_angle(got[2] - want[2]))) < tol_th
    assert robot.time_ns == 10_000_000_000
    assert robot.collisions == 0
    # noise off: the odometry is the ground truth
    np.testing.assert_allclose(robot.odometry_pose(), got, atol=1e-9)


@pytest.mark.parametrize("cls", [PhysicsRobot, FastRobot])
def test_interface_speed_limits_and_scan_schedule(big_box, cls):
    robot = cls(big_box)
    assert isinstance(robot, SensorSource)
    robot.apply_command(2.0, -9.0)
    assert robot.command == (0.45, -1.5)
    scans = robot.advance(1.0)
    assert [s.stamp_ns for s in scans] == [k * 100_000_000 for k in range(1, 11)]
    assert scans[0].n_beams == 360 and scans[0].range_max == 8.0
    assert robot.advance(0.05) == []  # no scan due yet
    assert len(robot.advance(0.05)) == 1
    robot.reset()
    assert robot.time_ns == 0
    np.testing.assert_allclose(robot.ground_truth_pose()[:2], big_box.start[:2], atol=1e-3)
    with pytest.raises(SimError):
        robot.apply_command(float("nan"), 0.0)


def _odom_error(cls, world, drift, seed=3):
    robot = cls(
        world,
        lidar_enabled=False,
        odom_trans_drift=drift,
        odom_rot_per_m_rad=drift * math.radians(1.0) / 0.02,
        odom_rot_drift=drift,
        seed=seed,
    )
    err = 0.0
    for v, w in [(0.4, 0.0), (0.3, 0.25), (0.4, -0.1)]:
        robot.apply_command(v, w)
        robot.advance(6.0)
        d = pose2.between(robot.ground_truth_pose(), robot.odometry_pose())
        err = max(err, math.hypot(d[0], d[1]))
    return err, robot.distance_m


@pytest.mark.parametrize("cls", [PhysicsRobot, FastRobot])
def test_odometry_drift_grows_with_noise_and_is_zero_when_off(big_box, cls):
    e0, dist = _odom_error(cls, big_box, 0.0)
    e1, _ = _odom_error(cls, big_box, 0.02)
    e3, _ = _odom_error(cls, big_box, 0.06)
    assert dist > 5.0
    assert e0 < 1e-9
    assert 0.0 < e1 < e3
    assert e3 > 1.5 * e1


def test_drift_magnitude_is_about_two_percent():
    """Over many seeds the default model's error after 10 m is a few % of the distance."""
    errs = []
    for seed in range(60):
        od = OdometryDrift(seed=seed)
        od.reset(np.zeros(3), seed)
        for _ in range(100):
            od.update([0.1, 0.0, 0.0])
        errs.append(abs(od.pose[0] - 10.0) / 10.0)
    rms = math.sqrt(float(np.mean(np.square(errs))))
    assert 0.01 < rms < 0.04
    od = OdometryDrift(0.0, 0.0, 0.0, seed=1)
    for _ in range(50):
        od.update([0.1, 0.02, 0.05])
    truth = np.zeros(3)
    for _ in range(50):
        truth = pose2.compose(truth, [0.1, 0.02, 0.05])
    np.testing.assert_allclose(od.pose, truth, atol=1e-12)


def test_lidar_noise_has_configured_sigma():
    lm = LidarModel(noise_sigma_m=0.02)
    true = np.full(lm.beams, 3.0)
    rng = np.random.default_rng(0)
    d = np.concatenate([lm.make_scan(true, 0, rng).ranges - 3.0 for _ in range(20)])
    assert abs(float(np.std(d)) - 0.02) < 0.002
    assert abs(float(np.mean(d))) < 0.002
    assert np.all(lm.make_scan(true, 0, None).ranges == 3.0)


@pytest.mark.parametrize("mode", ["physics", "fast"])
def test_wall_collision_is_detected(mode):
    world = box_world(4.0, 4.0, (2.0, 2.0, 0.0))
    robot = make_robot(world, mode, **NOISE_OFF)
    robot.apply_command(0.45, 0.0)
    robot.advance(3.0)  # 1.35 m of free road, then the east wall at 3.9 m
    assert robot.collisions == 0
    robot.advance(5.0)
    assert robot.collisions >= 1
    assert robot.in_collision
    # it did not pass through the wall
    assert robot.ground_truth_pose()[0] < 3.9 - 0.2


def test_fast_follow_path_scans_every_step(big_box):
    robot = FastRobot(big_box, **NOISE_OFF)
    path = np.array([[6.0, 6.0], [11.0, 6.0]])
    res = robot.follow_path(path, scan_every_m=0.25)
    assert res.completed
    assert res.length_m == pytest.approx(5.0)
    assert len(res.scans) == 21
    np.testing.assert_allclose(res.poses[-1], [11.0, 6.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(np.diff(res.poses[:, 0]), 0.25, atol=1e-9)
    assert res.time_s == pytest.approx(5.0 / 0.45, rel=1e-6)
    # a turn of 90 deg in place with a scan every 30 deg
    res2 = robot.follow_path([[11.0, 9.0]], scan_every_m=1.0, scan_every_rad=math.radians(30))
    yaws = res2.poses[:4, 2]
    np.testing.assert_allclose(yaws, np.radians([0, 30, 60, 90]), atol=1e-9)


def test_fast_turn_in_place_scans_every_step(big_box):
    robot = FastRobot(big_box, **NOISE_OFF)
    start = robot.ground_truth_pose()
    res = robot.turn(-math.radians(100), scan_every_rad=math.radians(30))
    assert res.completed and res.length_m == 0.0
    # 100 deg in 4 equal steps of 25 deg: a scan after 2 steps (50 deg), 4 steps, none else
    assert len(res.scans) == len(res.poses) == 2
    np.testing.assert_allclose(res.poses[:, :2], [start[:2], start[:2]], atol=1e-12)
    np.testing.assert_allclose(
        pose2.wrap_angle(res.poses[:, 2] - start[2]), np.radians([-50, -100]), atol=1e-9
    )
    assert res.time_s == pytest.approx(math.radians(100) / robot.max_yaw_rate_rps, rel=1e-6)
    assert res.scans[-1].stamp_ns == robot.time_ns


def test_fast_follow_path_stops_at_walls(big_box):
    robot = FastRobot(big_box, **NOISE_OFF)
    res = robot.follow_path([[6.0, 6.0], [14.0, 6.0]])
    assert not res.completed
    assert robot.collisions == 1
    # stopped one footprint radius before the east wall's face (to half a cell)
    assert 11.9 - 0.25 - 0.1 < res.poses[-1, 0] < 11.9 - 0.25 + 0.05 + 1e-6


def test_split_polyline_keeps_vertices_and_arc_length():
    from maslam.sim.robot import split_polyline

    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.3]])
    parts = split_polyline(path, 0.5)
    assert len(parts) == 7  # 3.3 m in 0.5 m parts, the last 0.3 m
    lengths = [float(np.hypot(*np.diff(p, axis=0).T).sum()) for p in parts]
    np.testing.assert_allclose(lengths, [0.5] * 6 + [0.3], atol=1e-12)
    for a, b in itertools.pairwise(parts):
        np.testing.assert_array_equal(a[-1], b[0])  # continuous
    np.testing.assert_array_equal(parts[0][0], path[0])
    np.testing.assert_array_equal(parts[-1][-1], path[-1])
    # a part that straddles the corner keeps the corner vertex
    long = split_polyline(path, 1.2)
    np.testing.assert_allclose(long[0], [[0, 0], [1, 0], [1, 0.2]], atol=1e-12)
    assert len(split_polyline(path, 10.0)) == 1
    with pytest.raises(SimError):
        split_polyline(path, 0.0)


def test_fast_follow_path_in_parts_matches_one_call_and_can_stop(big_box):
    path = np.array([[6.0, 6.0], [9.0, 6.0], [9.0, 8.0]])
    whole = FastRobot(big_box, **NOISE_OFF).follow_path(path, scan_every_m=0.25)
    robot = FastRobot(big_box, **NOISE_OFF)
    parts = list(robot.follow_path_in_parts(path, 0.5, scan_every_m=0.25))
    assert len(parts) == 10  # 5 m of path (from the start pose) in 0.5 m parts
    assert sum(p.length_m for p in parts) == pytest.approx(whole.length_m)
    assert sum(p.time_s for p in parts) == pytest.approx(whole.time_s)
    np.testing.assert_allclose(parts[-1].poses[-1], whole.poses[-1], atol=1e-9)
    # the same scan places (part ends fall on the scan spacing)
    ours = np.vstack([p.poses for p in parts])
    np.testing.assert_allclose(ours[:, :2], whole.poses[:, :2], atol=1e-9)
    # not asking for the next part stops the robot where the last part ended
    robot2 = FastRobot(big_box, **NOISE_OFF)
    for k, _ in enumerate(robot2.follow_path_in_parts(path, 0.5)):
        if k == 2:
            break
    assert robot2.distance_m == pytest.approx(1.5)
    # a collision ends the parts
    robot3 = FastRobot(big_box, **NOISE_OFF)
    hit = list(robot3.follow_path_in_parts([[6.0, 6.0], [14.0, 6.0]], 1.0))
    assert not hit[-1].completed and all(p.completed for p in hit[:-1])
    assert robot3.collisions == 1


def test_robot_from_config():
    from maslam.sim.config import SimConfig
    from maslam.sim.robot import robot_from_config

    cfg = SimConfig(mode="fast", lidar_beams=90, max_speed_mps=0.3)
    robot = robot_from_config(cfg)
    assert isinstance(robot, FastRobot)
    assert robot.world.name == "env1"
    assert robot.scan().n_beams == 90
    robot.apply_command(1.0, 0.0)
    assert robot.command[0] == 0.3
    with pytest.raises(SimError):
        robot_from_config(SimConfig(mode="warp"))


def test_robot_from_config_sets_fast_scan_spacing_and_ray_threads(big_box):
    from maslam.sim.config import SimConfig
    from maslam.sim.robot import robot_from_config

    cfg = SimConfig(mode="fast", fast_scan_every_m=0.5, **NOISE_OFF)
    robot = robot_from_config(cfg, big_box)
    res = robot.follow_path([[6.0, 6.0], [11.0, 6.0]])
    np.testing.assert_allclose(np.diff(res.poses[:, 0]), 0.5, atol=1e-9)
    assert len(res.scans) == 11
    with pytest.raises(SimError):
        FastRobot(big_box, scan_every_m=0.0)
    with robot_from_config(SimConfig(mode="physics", ray_threads=1), big_box) as phys:
        assert phys._ray_threads == 1
    with robot_from_config(SimConfig(mode="physics", lidar_backend="pybullet"), big_box) as phys:
        assert phys.lidar_backend == "pybullet"
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        SimConfig(lidar_backend="laser")


@pytest.mark.parametrize("cls", [PhysicsRobot, FastRobot])
def test_scan_poses_are_sampled_at_scan_time(big_box, cls):
    robot = cls(big_box, **NOISE_OFF)
    robot.apply_command(0.0, 1.0)  # a fast in-place turn: end-of-step poses would lag
    for _ in range(5):
        scans = robot.advance(0.25)
        assert len(robot.scan_poses) == len(scans)
    odom, gt = robot.scan_poses[-1]
    # The last scan of the step was taken before its end: its pose differs from "now".
    t_scan = scans[-1].stamp_ns * 1e-9
    assert t_scan < robot.time_ns * 1e-9
    assert abs(pose2.wrap_angle(gt[2] - robot.ground_truth_pose()[2])) > 0.01
    np.testing.assert_allclose(pose2.between(odom, gt), 0.0, atol=1e-6)  # noise off


def test_fast_back_off_makes_room_after_stopping_at_a_wall(big_box):
    robot = FastRobot(big_box, **NOISE_OFF)
    # drive east into the wall: the robot stops touching-close to it
    x_wall = big_box.grid.origin[0] + big_box.grid.width * big_box.grid.resolution
    res = robot.follow_path([[x_wall + 5.0, 6.0]])
    assert not res.completed
    gt = robot.ground_truth_pose()
    before = robot.clearance_at(gt[0], gt[1])
    assert before < robot.robot_radius_m + 0.1
    off = robot.back_off(distance_m=0.2, want_clearance_m=0.1)
    gt2 = robot.ground_truth_pose()
    assert off.completed and len(off.scans) == 1
    assert gt2[0] < gt[0] and gt2[2] == pytest.approx(gt[2])  # backwards, no turn
    assert robot.clearance_at(gt2[0], gt2[1]) > before
    assert 0 < off.length_m <= 0.2 + 1e-9
