"""The grid ray caster and the pybullet lidar against analytic ranges in box rooms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _simworlds import NOISE_OFF

from maslam.sim.raycast import GridRaycaster, raycast_grid
from maslam.sim.robot import FastRobot, PhysicsRobot
from maslam.slam.grid import OccupancyGrid


def analytic_box_ranges(pose, angles, x0, y0, x1, y1):
    """Distance from a point inside the rectangle to its boundary along each beam."""
    th = pose[2] + np.asarray(angles)
    c, s = np.cos(th), np.sin(th)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (x1 - pose[0]) / c, (x0 - pose[0]) / c)
        ty = np.where(s > 0, (y1 - pose[1]) / s, (y0 - pose[1]) / s)
    return np.minimum(np.abs(tx), np.abs(ty))


def test_raycast_grid_matches_box_grid_fixture(box_grid):
    # conftest box: 6 m x 4 m at origin (-1, -2), walls one cell thick -> inner faces
    pose = np.array([1.23, 0.41, 0.7])
    angles = np.linspace(-math.pi, math.pi, 721)
    got = raycast_grid(box_grid, pose, angles, 20.0)
    want = analytic_box_ranges(pose, angles, -0.9, -1.9, 4.9, 1.9)
    assert np.max(np.abs(got - want)) < 0.01


def test_fast_lidar_matches_analytic_box(box6x4):
    robot = FastRobot(box6x4, **NOISE_OFF)
    scan = robot.scan()
    want = analytic_box_ranges(box6x4.start, scan.angles(), 0.1, 0.1, 5.9, 3.9)
    assert scan.n_beams == 360
    assert math.isclose(scan.angle_max - scan.angle_min, math.pi, rel_tol=1e-9)
    assert np.max(np.abs(scan.ranges - want)) < 0.01


def test_physics_lidar_matches_analytic_box(box6x4):
    with PhysicsRobot(box6x4, **NOISE_OFF) as robot:
        scan = robot.scan()
        pose = robot.ground_truth_pose()
    want = analytic_box_ranges(pose, scan.angles(), 0.1, 0.1, 5.9, 3.9)
    # no beam hits the robot itself (its body is 0.25 m around the sensor)
    assert scan.ranges.min() > 0.5
    assert np.max(np.abs(scan.ranges - want)) < 0.01


def test_beyond_max_range_is_inf(box6x4):
    angles = np.array([0.0, math.pi / 2])
    r = raycast_grid(box6x4.grid, [1.0, 1.0, 0.0], angles, 2.0)
    assert np.isinf(r[0])  # the east wall is 4.9 m away
    assert r[1] == pytest.approx(2.9 - 1.0 + 0.0, abs=0.01) or np.isinf(r[1])
    r2 = raycast_grid(box6x4.grid, [1.0, 1.0, 0.0], angles, 10.0)
    assert r2[0] == pytest.approx(4.9, abs=0.01)
    assert r2[1] == pytest.approx(2.9, abs=0.01)


def test_cache_follows_grid_replacement(box6x4):
    g = box6x4.grid.copy()
    before = raycast_grid(g, [1.0, 1.0, 0.0], np.array([0.0]), 10.0)[0]
    d = g.data.copy()
    d[:, 30] = 100  # a wall at x in [2.0, 2.1) (origin -1.0)
    g.data = d
    after = raycast_grid(g, [1.0, 1.0, 0.0], np.array([0.0]), 10.0)[0]
    assert after < before
    assert GridRaycaster(g).cast([1.0, 1.0, 0.0], [0.0], 10.0)[0] == pytest.approx(after)


def test_physics_and_fast_agree_on_env1():
    from maslam.sim.worlds import load_world

    world = load_world("env1")
    rng = np.random.default_rng(7)
    ok = world.explorable_mask & (world.clearance_m >= world.robot_radius_m)
    idx = rng.choice(np.flatnonzero(ok.ravel()), size=20, replace=False)
    j, i = np.divmod(idx, world.grid.width)
    xy = world.grid.cell_to_world(np.column_stack([i, j])) + rng.uniform(-0.04, 0.04, (20, 2))
    fast = FastRobot(world, **NOISE_OFF)
    errs, mismatch = [], 0
    with PhysicsRobot(world, **NOISE_OFF) as phys:
        for k in range(20):
            pose = np.array([xy[k, 0], xy[k, 1], rng.uniform(-math.pi, math.pi)])
            a, b = phys.true_ranges(pose), fast.true_ranges(pose)
            both = np.isfinite(a) & np.isfinite(b)
            mismatch += int(np.count_nonzero(np.isfinite(a) != np.isfinite(b)))
            errs.append(np.abs(a[both] - b[both]))
    e = np.concatenate(errs)
    assert e.size > 20 * 300
    assert float(np.median(e)) <= 0.02
    assert mismatch < 0.02 * 20 * 360


def test_grid_traversal_finds_the_first_cell_a_fine_march_finds():
    rng = np.random.default_rng(4)
    data = np.zeros((50, 70), dtype=np.int8)
    cells = rng.integers(0, [50, 70], (120, 2))
    data[cells[:, 0], cells[:, 1]] = 100  # isolated cells: corner clips are common
    g = OccupancyGrid(data, 0.1, origin=np.array([-1.0, 2.0, 0.3]))
    occ = g.occupied_mask()
    free = np.argwhere(~occ)
    angles = np.linspace(-np.pi, np.pi, 60, endpoint=False)
    checked = 0
    for j, i in free[rng.integers(0, len(free), 12)]:
        xy = g.cell_to_world([[i, j]])[0]
        pose = np.array([xy[0], xy[1], rng.uniform(-np.pi, np.pi)])
        got = raycast_grid(g, pose, angles, 4.0)
        for a, r in zip(angles, got, strict=True):
            ts = np.arange(1, 40001) * 1e-4  # 0.1 mm steps up to 4 m
            th = pose[2] + a
            ij = g.world_to_cell(
                np.column_stack([pose[0] + ts * np.cos(th), pose[1] + ts * np.sin(th)])
            )
            ok = g.in_bounds(ij)
            hit = np.zeros(len(ts), dtype=bool)
            hit[ok] = occ[ij[ok, 1], ij[ok, 0]]
            ref = ts[np.argmax(hit)] if hit.any() else np.inf
            if np.isinf(ref):
                assert np.isinf(r)
            else:
                assert abs(r - ref) < 2e-4
                checked += 1
    assert checked > 300
