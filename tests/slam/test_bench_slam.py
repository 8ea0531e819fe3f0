"""The SLAM benchmark's pieces on a short simulated drive (fast kinematic robot)."""

import numpy as np
import pytest

pytest.importorskip("maslam.sim.robot")


def test_route_is_free_and_reaches_the_goal():
    from maslam.eval.bench_slam import route_through
    from maslam.sim.worlds import load_world

    w = load_world("env2")
    goal = (w.start[0] + 4.0, w.start[1])
    r = route_through(w, [goal])
    assert np.allclose(r[0], w.start[:2], atol=0.3)
    ij = w.grid.world_to_cell(r)
    assert np.all(w.clearance_m[ij[:, 1], ij[:, 0]] >= 0.45 - 1e-9)
    assert np.all(np.hypot(*np.diff(r, axis=0).T) < 0.6)  # dense waypoints


def test_short_fast_drive_beats_odometry():
    from maslam.eval.bench_slam import run_bench_slam

    res = run_bench_slam(mode="fast", max_route_m=10.0, posegraphs=False)
    summ = res["summary"]
    assert res["scans"] > 100 and res["collisions"] == 0
    assert summ["sim_odometry_ate_rmse_m"] > 0.05
    assert summ["sim_ate_rmse_m"] < 0.1
    assert summ["sim_ate_rmse_m"] < summ["sim_odometry_ate_rmse_m"]
    for k in ("scan_update_ms_median", "intel_g2o_optimize_s", "m3500_g2o_optimize_s"):
        assert k in summ
