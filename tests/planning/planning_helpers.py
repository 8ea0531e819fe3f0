"""Synthetic maps and a kinematic unicycle for the planning tests."""

from __future__ import annotations

import itertools

import numpy as np

from maslam.planning import Costmap
from maslam.slam.grid import OccupancyGrid

RES = 0.1


def walled(w_cells: int, h_cells: int) -> np.ndarray:
    d = np.zeros((h_cells, w_cells), dtype=np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    return d


def corridor_grid() -> OccupancyGrid:
    """A 10 m x 1.2 m straight corridor (outer walls one cell thick)."""
    return OccupancyGrid(walled(100, 12), RES, np.array([0.0, 0.0, 0.0]))


def door_grid(door_m: float = 0.8) -> OccupancyGrid:
    """Two 4 m x 4 m rooms side by side joined by a door ``door_m`` wide."""
    d = walled(81, 40)
    d[:, 40] = 100
    n = round(door_m / RES)
    j0 = 20 - n // 2
    d[j0 : j0 + n, 40] = 0
    return OccupancyGrid(d, RES, np.array([-1.0, 2.0, 0.0]))


def two_rooms_grid() -> OccupancyGrid:
    """Two rooms separated by a closed wall (no door)."""
    d = walled(81, 40)
    d[:, 40] = 100
    return OccupancyGrid(d, RES, np.array([0.0, 0.0, 0.0]))


def clutter_grid(seed: int = 0) -> OccupancyGrid:
    """A 20 m x 15 m room with random boxes and a long wall with gaps."""
    rng = np.random.default_rng(seed)
    d = walled(200, 150)
    for _ in range(35):
        x, y = rng.integers(5, 185), rng.integers(5, 135)
        d[y : y + rng.integers(3, 15), x : x + rng.integers(3, 15)] = 100
    d[75, 10:190] = 100
    d[75, 50:60] = 0
    d[75, 140:150] = 0
    return OccupancyGrid(d, RES, np.array([-3.0, -2.0, 0.0]))


def dense_path_valid(cm: Costmap, path: np.ndarray, step: float = 0.005) -> bool:
    """Sample the polyline every ``step`` m and check every sample's cell (independent of
    the planner's exact traversal)."""
    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        pts.append(a + (b - a) * np.linspace(0, 1, n)[:, None])
    return bool(cm.points_valid(np.vstack(pts)).all())


def random_free_points(cm: Costmap, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    jj, ii = np.nonzero(cm.traversable)
    k = rng.integers(len(ii), size=n)
    return cm.grid.cell_to_world(np.column_stack([ii[k], jj[k]]))


def drive(follower, grid, start_pose, *, dt=0.1, t_max=200.0, obstacle_fn=None):
    """Integrate a unicycle under the follower's commands. Returns (poses, commands,
    final status)."""
    pose = np.asarray(start_pose, dtype=np.float64).copy()
    poses, cmds = [pose.copy()], []
    t = 0.0
    status = "following"
    while t < t_max:
        scan = obstacle_fn(pose) if obstacle_fn else None
        cmd = follower.step(pose, t, grid, scan)
        cmds.append((t, cmd.v, cmd.w, cmd.status))
        status = cmd.status
        if status in ("arrived", "failed", "timeout", "blocked_replan"):
            break
        pose[0] += cmd.v * np.cos(pose[2]) * dt
        pose[1] += cmd.v * np.sin(pose[2]) * dt
        pose[2] += cmd.w * dt
        poses.append(pose.copy())
        t += dt
    return np.array(poses), cmds, status
