import numpy as np
import pytest

from maslam.eval.trajectory_metrics import ate
from maslam.slam.errors import ConfigError
from maslam.slam.grid import OccupancyGrid
from maslam.slam.pipeline import SlamPipeline
from maslam.slam.scan import LaserScan


@pytest.fixture(scope="module")
def loop_run(loop_drive):
    p = SlamPipeline()
    out = [p.process(s, o) for s, o in zip(loop_drive.scans, loop_drive.odom, strict=True)]
    return p, np.asarray(out)


def test_loop_drive_beats_odometry(loop_run, loop_drive):
    p, _ = loop_run
    t, poses = p.trajectory()
    assert len(t) == len(loop_drive.scans)
    est = ate(t, poses, loop_drive.times_ns, loop_drive.truth)
    odo = ate(loop_drive.times_ns, loop_drive.odom, loop_drive.times_ns, loop_drive.truth)
    assert odo["rmse_m"] > 0.3  # the odometry really drifts
    assert est["rmse_m"] < 0.05
    assert est["rmse_m"] < 0.1 * odo["rmse_m"]
    assert p.stats["loop_closures_accepted"] >= 1
    assert p.stats["keyframes"] < p.stats["scans"]


def test_outputs_and_frames(loop_run, loop_drive):
    p, online = loop_run
    assert np.allclose(online[0], 0.0)  # map frame = frame of the first pose
    kf = p.keyframe_poses()
    assert kf.shape == (p.stats["keyframes"], 3)
    g = p.grid()
    assert isinstance(g, OccupancyGrid)
    assert g.occupied_mask().sum() > 100 and g.free_mask().sum() > 1000
    assert p.grid() is g  # cheap: cached until the map changes


def test_asking_for_outputs_does_not_change_the_run(loop_drive):
    """A caller that reads the map, keyframes and trajectory after every scan (a live
    view, the exploration loop) gets the same run, to the bit, as one that reads them
    only at the end: outputs read the graph fresh and leave the front end's stale
    estimates (those of the loop search) alone."""
    quiet = SlamPipeline(estimate_full_every=10)
    watched = SlamPipeline(estimate_full_every=10)
    for s, o in zip(loop_drive.scans, loop_drive.odom, strict=True):
        a, b = quiet.process(s, o), watched.process(s, o)
        np.testing.assert_array_equal(a, b)
        watched.grid()
        watched.keyframe_poses()
        watched.trajectory()
    assert watched.graph.partial_estimates > 0  # the lazy read-back was in play
    assert quiet.stats["loop_closures_accepted"] >= 1
    np.testing.assert_array_equal(quiet.trajectory()[1], watched.trajectory()[1])
    np.testing.assert_array_equal(quiet.keyframe_poses(), watched.keyframe_poses())
    np.testing.assert_array_equal(quiet.grid().data, watched.grid().data)
    # and the outputs are the graph's full estimate, not the front end's partial cache
    np.testing.assert_array_equal(quiet.keyframe_poses(), quiet.graph.current_estimates())


def test_scan_only_mode(loop_drive):
    p = SlamPipeline()
    n = 120  # first straight and corner
    for s in loop_drive.scans[:n]:
        p.process(s, None)
    t, poses = p.trajectory()
    truth = loop_drive.truth[:n]
    est = ate(t, poses, loop_drive.times_ns[:n], truth)
    assert est["rmse_m"] < 0.05
    # no divergence: no step faster than 1.5 m/s
    v = np.hypot(*np.diff(poses[:, :2], axis=0).T) / 0.1
    assert v.max() < 1.5


def test_bad_timestamps_and_empty_scans_are_counted(loop_drive):
    p = SlamPipeline(min_update_distance_m=0.0, min_update_angle_rad=0.0)  # match every scan
    s0, s1 = loop_drive.scans[:2]
    p.process(s0, loop_drive.odom[0])
    p.process(s0, loop_drive.odom[0])  # duplicate stamp
    back = LaserScan(s1.ranges, s1.angle_min, s1.angle_increment, 0.05, 8.0, s0.stamp_ns - 5)
    p.process(back, loop_drive.odom[1])  # backwards
    bad = np.full(360, np.nan, dtype=np.float32)
    bad[:100] = -1.0
    bad[100:200] = np.inf
    nan_scan = LaserScan(bad, s1.angle_min, s1.angle_increment, 0.05, 8.0, s1.stamp_ns)
    pose = p.process(nan_scan, loop_drive.odom[1])  # no valid beam: odometry carries it
    assert np.all(np.isfinite(pose))
    assert p.stats["skipped_scans_bad_timestamp"] == 2
    assert p.stats["skipped_scans_few_points"] == 1
    assert p.stats["invalid_beams"] >= 360
    gap = LaserScan(
        s1.ranges, s1.angle_min, s1.angle_increment, 0.05, 8.0, s1.stamp_ns + 60_000_000_000
    )
    p.process(gap, loop_drive.odom[1])
    assert p.stats["time_gaps"] == 1
    t, _ = p.trajectory()
    assert np.all(np.diff(t) > 0)


def test_small_odometry_steps_are_placed_by_odometry_not_matched(loop_drive):
    every = SlamPipeline(min_update_distance_m=0.0, min_update_angle_rad=0.0)
    gated = SlamPipeline(min_update_distance_m=0.25, min_update_angle_rad=0.25)
    n = 120
    for s, o in zip(loop_drive.scans[:n], loop_drive.odom[:n], strict=True):
        every.process(s, o)
        gated.process(s, o)
    assert every.stats["scans_odometry_only"] == 0
    # 0.1 m per scan: at most every 3rd scan (0.3 m) is matched, the rest by odometry
    assert gated.stats["scans_odometry_only"] >= n // 2
    assert gated.stats["scans"] == every.stats["scans"] == n
    t_e, p_e = every.trajectory()
    t_g, p_g = gated.trajectory()
    np.testing.assert_array_equal(t_e, t_g)  # every scan is in the trajectory
    # both stay on the truth's shape (same start frame): per-pose difference is small
    assert np.abs(p_g[:, :2] - p_e[:, :2]).max() < 0.1


def test_a_match_stuck_on_the_last_keyframe_adds_keyframes_by_odometry(office, raycast_fn):
    """The scan does not change while the odometry drives on 2 m (the match wins
    every time): with the rule a keyframe is added per 2 x 0.2 m of odometry, at the
    matched pose; without it the first keyframe stays the only one."""
    angles = -np.pi + np.arange(360) * (2 * np.pi / 360)
    still = np.array([1.0, 1.0, 0.0])
    rng = np.random.default_rng(4)
    runs = {}
    for factor in (None, 2.0):
        slam = SlamPipeline(keyframe_odometry_factor=factor, loop_closure=False)
        for i in range(41):
            r = raycast_fn(office, still, angles, 8.0)
            r = r + rng.normal(0, 0.01, 360).astype(np.float32)
            scan = LaserScan(r, -np.pi, 2 * np.pi / 360, 0.05, 8.0, 1_000_000_000 + i * 10**8)
            slam.process(scan, np.array([0.05 * i, 0.0, 0.0]))
        runs[factor] = slam
    off, on = runs[None], runs[2.0]
    assert off.stats["keyframes"] == 1 and off.stats["keyframes_by_odometry"] == 0
    assert on.stats["keyframes_by_odometry"] == on.stats["keyframes"] - 1
    assert 4 <= on.stats["keyframes_by_odometry"] <= 5  # 2 m / 0.4 m, float edges aside
    # the keyframes keep the matched pose: wheels spinning in place do not move the map
    kf = on.keyframe_poses()
    assert np.abs(kf[:, :2]).max() < 0.05
    # scans between matches are placed by odometry from the last match (up to 0.2 m
    # on), not 2 m out as the odometry has it
    assert np.abs(on.trajectory()[1][:, :2]).max() < 0.25


def test_keyframe_odometry_factor_below_one_is_refused():
    with pytest.raises(ConfigError, match="keyframe_odometry_factor"):
        SlamPipeline(keyframe_odometry_factor=0.5)
