"""The fast mapper and the ``maslam worlds`` / ``maslam bench sim`` commands."""

from __future__ import annotations

import json
import re

import numpy as np
from _simworlds import NOISE_OFF
from typer.testing import CliRunner

from maslam.sim.mapping_fast import FastMapper
from maslam.sim.robot import FastRobot


def test_fast_mapper_marks_free_and_walls(box6x4):
    robot = FastRobot(box6x4, lidar_fov_rad=2 * np.pi * 359 / 360, **NOISE_OFF)
    m = FastMapper(box6x4.grid)
    m.integrate(robot.ground_truth_pose(), robot.scan())
    g = m.to_grid()
    truth = box6x4.grid
    seen = g.data >= 0
    assert m.explored_area_m2() > 0.8 * box6x4.explorable_area_m2
    # cells the map calls occupied are walls in the ground truth (within one cell)
    occ = g.occupied_mask()
    assert occ.sum() > 100
    from scipy import ndimage

    near_wall = ndimage.binary_dilation(truth.occupied_mask(), iterations=1)
    assert np.all(near_wall[occ])
    assert np.all(truth.free_mask()[g.free_mask() & seen] | near_wall[g.free_mask() & seen])


def test_cli_worlds_lists_builtins_with_computed_areas():
    from maslam.eval.cli import app

    out = CliRunner().invoke(app, ["worlds"])
    assert out.exit_code == 0, out.output
    rows = {
        m.group(1): float(m.group(2)) for m in re.finditer(r"^(env\d)\s+([\d.]+)", out.output, re.M)
    }
    assert sorted(rows) == ["env1", "env2", "env3", "env4"]
    assert all(400.0 <= a <= 520.0 for a in rows.values())


def test_cli_bench_sim_last_line_is_json():
    from maslam.eval.cli import app

    out = CliRunner().invoke(app, ["bench", "sim", "--robot-seconds", "2", "--scans", "20"])
    assert out.exit_code == 0, out.output
    last = json.loads(out.output.strip().splitlines()[-1])
    for key in ("physics_realtime_factor", "fast_scan_ms", "fast_drive_5m_ms", "pybullet_scan_ms"):
        assert last[key] > 0
    assert last["physics_lidar_backend"] == "shapes"  # env1 is a vector world
