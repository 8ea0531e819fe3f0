"""``maslam bench sim``: simulator speed, every number measured in the same run.

* ``physics_realtime_factor``: robot seconds per wall second of :class:`PhysicsRobot`
  in the world (default env1) with the 10 Hz lidar on and default noise, driven by a
  simple reactive wanderer that reads the scans (target >= 50).
* ``fast_scan_ms``: mean wall time of one 360-beam numpy raycast from random free poses
  (target <= 1 ms); ``physics_scan_ms`` is the physics robot's lidar for the same poses
  (``physics_lidar_backend``: the exact shape caster on vector worlds), and
  ``pybullet_scan_ms`` pybullet's ``rayTestBatch`` beside it.
* ``fast_drive_5m_ms``: wall time of :meth:`FastRobot.follow_path` over 5 m of
  collision-free path with a scan every 0.25 m, each scan integrated into a
  :class:`~maslam.sim.mapping_fast.FastMapper` (target <= 25 ms).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.sim.worlds import World, load_world

log = logging.getLogger(__name__)


def _random_free_poses(world: World, n: int, rng: np.random.Generator) -> NDArray[np.float64]:
    ok = world.explorable_mask & (world.clearance_m >= world.robot_radius_m)
    idx = np.flatnonzero(ok.ravel())
    pick = rng.choice(idx, size=n, replace=True)
    j, i = np.divmod(pick, world.grid.width)
    xy = world.grid.cell_to_world(np.column_stack([i, j]))
    return np.column_stack([xy, rng.uniform(-math.pi, math.pi, n)])


def free_polyline(
    world: World,
    length_m: float,
    rng: np.random.Generator,
    *,
    step_m: float = 0.05,
    max_turn: float = math.radians(25.0),
) -> NDArray[np.float64]:
    """A collision-free polyline of ``length_m`` from the start pose: random straight
    legs of 1-3 m, each turning at most ``max_turn`` from the previous heading."""
    g = world.grid
    clr = world.clearance_m
    r = world.robot_radius_m

    def free(x: float, y: float) -> bool:
        i, j = g.world_to_cell([[x, y]])[0]
        return bool(0 <= i < g.width and 0 <= j < g.height and clr[j, i] >= r)

    pts = [world.start[:2].copy()]
    left = length_m
    heading = float(world.start[2])
    for k in range(2000):
        if left <= 1e-9:
            break
        # gentle turns (<= max_turn) like a smoothed planner path; widen if stuck
        span = max_turn if k < 1000 else math.pi
        a = heading + rng.uniform(-span, span)
        leg = min(left, rng.uniform(1.0, 3.0))
        x0, y0 = pts[-1]
        ok = all(
            free(x0 + s * math.cos(a), y0 + s * math.sin(a))
            for s in np.arange(step_m, leg + 1e-9, step_m)
        )
        if ok:
            pts.append(np.array([x0 + leg * math.cos(a), y0 + leg * math.sin(a)]))
            left -= leg
            heading = a
    if left > 1e-6:
        raise RuntimeError("could not build a free path of the requested length")
    return np.asarray(pts)


class Wanderer:
    """A reactive lidar wanderer: drive on, turn in place (keeping one direction) when
    the way ahead is closer than 0.8 m, until it is clear to 1.5 m."""

    def __init__(self, angles: NDArray[np.float64]) -> None:
        self.angles = angles
        self.front = np.abs(angles) < math.radians(35)
        self.turning = 0.0

    def __call__(self, ranges: NDArray[np.float32]) -> tuple[float, float]:
        r = np.where(np.isfinite(ranges), ranges, 8.0)
        ahead = float(r[self.front].min())
        if self.turning:
            if ahead > 1.5:
                self.turning = 0.0
            else:
                return 0.0, 1.2 * self.turning
        if ahead < 0.8:
            left = r[(self.angles > 0) & ~self.front].mean()
            right = r[(self.angles < 0) & ~self.front].mean()
            self.turning = 1.0 if left >= right else -1.0
            return 0.0, 1.2 * self.turning
        bias = r[self.angles > 0].mean() - r[self.angles < 0].mean()
        return 0.45, float(np.clip(0.3 * bias, -0.4, 0.4)) if ahead < 2.5 else 0.0


def run_bench(
    world_name: str = "env1", *, robot_seconds: float = 60.0, n_scans: int = 300, seed: int = 0
) -> dict[str, Any]:
    """Run the three measurements; ``summary`` holds the JSON line's keys."""
    from maslam.sim.mapping_fast import FastMapper
    from maslam.sim.raycast import raycast_grid
    from maslam.sim.robot import FastRobot, PhysicsRobot

    world = load_world(world_name)
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {"world": world.name, "explorable_area_m2": world.explorable_area_m2}

    # ---------------------------------------------------------------- physics
    t0 = time.perf_counter()
    robot = PhysicsRobot(world, seed=seed)
    out["physics_setup_s"] = round(time.perf_counter() - t0, 3)
    angles = robot.lidar.angles()
    wander = Wanderer(angles)
    n_scans_phys = 0
    t0 = time.perf_counter()
    steps = round(robot_seconds / 0.1)
    for _ in range(steps):
        got = robot.advance(0.1)
        n_scans_phys += len(got)
        if got:
            robot.apply_command(*wander(got[-1].ranges))
    wall = time.perf_counter() - t0
    rtf = robot_seconds / wall
    out["physics_robot_s"] = robot_seconds
    out["physics_wall_s"] = round(wall, 3)
    out["physics_scans"] = n_scans_phys
    out["physics_distance_m"] = round(robot.distance_m, 2)
    out["physics_collisions"] = robot.collisions

    # ----------------------------------------------------------- ray casting
    poses = _random_free_poses(world, n_scans, rng)
    raycast_grid(world.grid, poses[0], angles, 8.0)  # build the cache outside the timing
    t0 = time.perf_counter()
    for p in poses:
        raycast_grid(world.grid, p, angles, 8.0)
    fast_scan_ms = (time.perf_counter() - t0) / len(poses) * 1e3
    sub = poses[: min(len(poses), 100)]
    t0 = time.perf_counter()
    for p in sub:
        robot.true_ranges(p)
    phys_scan_ms = (time.perf_counter() - t0) / len(sub) * 1e3
    lidar_backend = robot.lidar_backend
    robot.close()
    out["physics_scan_ms"] = round(phys_scan_ms, 3)
    # the same poses through pybullet's own ray cast, side by side
    with PhysicsRobot(world, seed=seed, lidar_backend="pybullet") as pb_robot:
        t0 = time.perf_counter()
        for p in sub:
            pb_robot.true_ranges(p)
        pb_scan_ms = (time.perf_counter() - t0) / len(sub) * 1e3

    # -------------------------------------------------------- fast 5 m drive
    path = free_polyline(world, 5.0, rng)
    fast = FastRobot(world, seed=seed)
    mapper = FastMapper(world.grid)
    times = []
    for _ in range(5):
        fast.reset(seed)
        mapper = FastMapper(world.grid)
        t0 = time.perf_counter()
        res = fast.follow_path(path, scan_every_m=0.25)
        for pose, scan in zip(res.poses, res.scans, strict=True):
            mapper.integrate(pose, scan)
        times.append((time.perf_counter() - t0) * 1e3)
    drive_ms = float(np.median(times))
    out["fast_drive_scans"] = len(res.scans)
    out["fast_drive_length_m"] = round(res.length_m, 3)
    out["fast_drive_mapped_m2"] = round(mapper.explored_area_m2(), 1)
    import os

    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    out["summary"] = {
        "world": world.name,
        "cpu_load_1min": round(load1, 2),
        "cpu_count": os.cpu_count(),
        "physics_realtime_factor": round(rtf, 1),
        "physics_scan_ms": round(phys_scan_ms, 3),
        "physics_lidar_backend": lidar_backend,
        "pybullet_scan_ms": round(pb_scan_ms, 3),
        "pybullet_vs_physics_scan_ratio": round(pb_scan_ms / phys_scan_ms, 1),
        "fast_scan_ms": round(fast_scan_ms, 3),
        "fast_vs_physics_scan_speedup": round(phys_scan_ms / fast_scan_ms, 1),
        "fast_drive_5m_ms": round(drive_ms, 2),
        "targets": {
            "physics_realtime_factor": ">= 50",
            "fast_scan_ms": "<= 1",
            "fast_drive_5m_ms": "<= 25",
        },
    }
    return out
