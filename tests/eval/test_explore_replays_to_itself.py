"""A live exploration's SLAM run is the run of its inputs: fed the same scans and
odometry with no outputs read until the end, a fresh pipeline gives the same trajectory
to the bit, although the loop read the map many times while it ran."""

import numpy as np

from maslam.eval.config import MaslamConfig
from maslam.eval.run_explore import run_explore_command
from maslam.sim.generator import generate_office
from maslam.sim.worlds import save_world
from maslam.slam.pipeline import SlamPipeline
from maslam.slam.replay import pipeline_from_config


def test_a_live_run_replays_to_its_own_trajectory(tmp_path, monkeypatch):
    world = tmp_path / "office.yaml"
    save_world(generate_office(5, target_area_m2=80, flavour="rooms"), world)
    fed: list[tuple] = []
    live: list[SlamPipeline] = []
    looks = {"n": 0}
    process, grid = SlamPipeline.process, SlamPipeline.grid

    def recording_process(self, scan, odom_pose=None):
        if not live:
            live.append(self)
        fed.append((scan, None if odom_pose is None else np.array(odom_pose, dtype=float)))
        return process(self, scan, odom_pose)

    def counting_grid(self):
        looks["n"] += 1
        return grid(self)

    monkeypatch.setattr(SlamPipeline, "process", recording_process)
    monkeypatch.setattr(SlamPipeline, "grid", counting_grid)
    cfg = MaslamConfig()
    run_explore_command(
        cfg,
        world=str(world),
        method="frontier",
        seed=0,  # a run with loop closures in its 150 s (seed 1 has none since session 48)
        out=tmp_path / "run",
        mode="fast",
        max_time_s=150.0,
        live_progress=False,
    )
    monkeypatch.undo()
    slam = live[0]
    assert looks["n"] > 20  # the loop looked at the map all along
    assert slam.graph.partial_estimates > 0  # with the front end's lazy read-back in play
    quiet = pipeline_from_config(cfg.slam)
    for scan, odom in fed:
        quiet.process(scan, odom)
    t_live, p_live = slam.trajectory()
    t_quiet, p_quiet = quiet.trajectory()
    np.testing.assert_array_equal(t_live, t_quiet)
    np.testing.assert_array_equal(p_live, p_quiet)
    assert quiet.stats["loop_closures_accepted"] == slam.stats["loop_closures_accepted"] > 0


def test_a_recorded_run_replays_through_its_bag_to_the_bit(tmp_path):
    """``maslam explore --record`` writes the run's SLAM inputs as a bag, and ``maslam
    replay`` of that bag gives the run's estimated trajectory to the last printed digit,
    and ``maslam eval ate`` of that against the run's ground truth the run's own ATE."""
    import json
    import subprocess
    import sys

    world = tmp_path / "office.yaml"
    save_world(generate_office(7, target_area_m2=60, flavour="rooms"), world)
    cli = [sys.executable, "-m", "maslam.eval.cli"]
    explore = [*cli, "explore", "--world", str(world)]
    run = tmp_path / "run"
    r = subprocess.run(
        [*explore, "--mode", "fast", "--max-time", "120", "--out", str(run), "--record", "ros1"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    m = json.loads((run / "metrics.json").read_text())
    assert m["recording"]["file"] == "recording.bag" and m["recording"]["format"] == "ros1"
    assert m["recording"]["scans"] == m["slam"]["scans"] > 50
    rep, ref = tmp_path / "replay", run / "trajectory_ground_truth.tum"
    r = subprocess.run(
        [*cli, "replay", "--no-progress", str(run / "recording.bag"), "--out", str(rep)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    live = (run / "trajectory_estimated.tum").read_text().splitlines()
    again = (rep / "trajectory.tum").read_text().splitlines()
    assert len(live) == m["slam"]["scans"] + 1 and again == live
    s = json.loads((rep / "summary.json").read_text())
    assert s["loop_closures_accepted"] == m["slam"]["loop_closures_accepted"]
    r = subprocess.run(
        [*cli, "eval", "ate", str(rep / "trajectory.tum"), str(ref)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    err = json.loads(r.stdout.strip().splitlines()[-1])
    assert abs(err["rmse_m"] - m["ate_rmse_m"]) < 1e-8 and err["n"] > 50
    bad = subprocess.run(
        [*explore, "--mode", "fast", "--record", "rosbag", "--out", str(tmp_path / "bad")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "--record must be one of ros1" in bad.stderr
    assert not (tmp_path / "bad").exists()
