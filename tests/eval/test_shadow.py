"""Shadow mode: an explorer decides along a recorded drive; decisions land in the final frame."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from maslam.decision.explorer import make_explorer
from maslam.eval.shadow import ShadowDecider
from maslam.sim.robot import FastRobot
from maslam.sim.worlds import load_world
from maslam.slam.pipeline import SlamPipeline


def test_shadow_decisions_along_a_drive(tmp_path: Path) -> None:
    world = load_world("env4")
    robot = FastRobot(world, seed=0)
    x0, y0 = world.start[:2]
    res = robot.turn(2 * math.pi)
    drive = robot.follow_path(np.array([[x0 + 2.0, y0]]), scan_at_start=False)
    slam = SlamPipeline()
    shadow = ShadowDecider(make_explorer("frontier"), every_keyframes=5)
    for r in (res, drive):
        for scan, odom in zip(r.scans, r.odom_poses, strict=True):
            shadow(slam, slam.process(scan, odom))
    n_kf = int(slam.stats["keyframes"])
    assert len(shadow.decisions) == n_kf // 5 >= 1
    summary = shadow.write(slam, tmp_path, title="test")
    rows = json.loads((tmp_path / "decisions.json").read_text())
    assert summary["decisions"] == len(rows) == len(shadow.decisions)
    assert (tmp_path / "decisions.png").stat().st_size > 10_000
    g = slam.grid()
    lo = g.origin[:2]
    hi = lo + np.array([g.width, g.height]) * g.resolution
    for r in rows:
        assert r["target"] is not None and r["boundary_points"] >= 0
        # every waypoint lies inside the final map and within the lidar's reach of the robot
        t = np.asarray(r["target"])
        assert np.all(t >= lo) and np.all(t <= hi)
        assert np.hypot(*(t - np.asarray(r["pose"][:2]))) < robot.lidar.range_max + 1.0
