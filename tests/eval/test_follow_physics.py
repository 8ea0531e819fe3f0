"""Acceptance: following a ~20 m planned path in env3 with the pybullet robot."""

from __future__ import annotations

import math

import numpy as np
import pytest

from maslam.planning import Costmap, Follower, Limits, plan, smooth

robot_mod = pytest.importorskip(
    "maslam.sim.robot", reason="maslam.sim.robot (the physics simulator) is not importable"
)
worlds_mod = pytest.importorskip("maslam.sim.worlds", reason="maslam.sim.worlds is missing")

V_MAX = 0.45
DT = 0.1


def _pick_goal(cm: Costmap, start: np.ndarray, want_m: float = 20.0) -> np.ndarray:
    """A goal whose planned path from ``start`` is closest to ``want_m`` long (seeded)."""
    rng = np.random.default_rng(3)
    lab = cm.labels[tuple(cm.grid.world_to_cell(start[None, :2])[0][::-1])]
    jj, ii = np.nonzero(cm.labels == lab)
    best, best_err = None, math.inf
    for k in rng.integers(len(ii), size=60):
        goal = cm.grid.cell_to_world([[ii[k], jj[k]]])[0]
        r = plan(cm, start, goal, planner="grid")
        if r.ok and abs(r.length_m - want_m) < best_err:
            best, best_err = goal, abs(r.length_m - want_m)
    assert best is not None
    return best


def test_follow_20m_path_in_env3_physics():
    world = worlds_mod.load_world("env3")
    cm = Costmap.from_grid(world.grid, robot_radius_m=world.robot_radius_m)
    start = np.asarray(world.start, dtype=np.float64)
    goal = _pick_goal(cm, start)
    res = plan(cm, start, goal, seed=0)
    assert res.ok, res.reason
    assert 17.0 <= res.length_m <= 24.0, res.length_m
    traj = smooth(res.path, Limits(v_max=V_MAX))
    first = res.path[1] - res.path[0]
    start_pose = np.array([start[0], start[1], math.atan2(first[1], first[0])])
    robot = robot_mod.PhysicsRobot(world, start=start_pose, lidar_enabled=False, seed=0)
    try:
        robot.reset(0)
        follower = Follower(traj, v_max=V_MAX)
        poses, status, t = [robot.ground_truth_pose().copy()], "following", 0.0
        while t < traj.duration * 2 + 30:
            cmd = follower.step(robot.ground_truth_pose(), t, world.grid)
            status = cmd.status
            if status in ("arrived", "failed", "timeout", "blocked_replan"):
                break
            assert cmd.v <= V_MAX + 1e-9
            robot.apply_command(cmd.v, cmd.w)
            robot.advance(DT)
            t += DT
            poses.append(robot.ground_truth_pose().copy())
        collisions = robot.collisions
    finally:
        robot.close()
    poses = np.asarray(poses)
    assert status == "arrived", status
    assert collisions == 0
    assert np.linalg.norm(poses[-1, :2] - goal) <= 0.2
    # speed on straight stretches: path segments >= 2 m, away from their ends by 0.75 m
    step = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1) / DT
    mids = 0.5 * (poses[1:, :2] + poses[:-1, :2])
    on_straight = np.zeros(len(mids), dtype=bool)
    for a, b in zip(traj.path[:-1], traj.path[1:], strict=True):
        seg = b - a
        ln = float(np.linalg.norm(seg))
        if ln < 2.0:
            continue
        u = seg / ln
        along = (mids - a) @ u
        across = np.abs((mids - a) @ np.array([-u[1], u[0]]))
        on_straight |= (along > 0.75) & (along < ln - 0.75) & (across < 0.2)
    assert on_straight.sum() >= 20
    mean_speed = float(step[on_straight].mean())
    print(
        f"path {res.length_m:.2f} m, time {t:.1f} s (reference {traj.duration:.1f} s), "
        f"straight-segment mean speed {mean_speed:.3f} m/s = {mean_speed / V_MAX:.0%} of "
        f"v_max, collisions {collisions}"
    )
    assert mean_speed >= 0.7 * V_MAX
