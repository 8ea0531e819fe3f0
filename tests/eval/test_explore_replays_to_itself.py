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
        seed=1,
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
