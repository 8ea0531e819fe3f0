"""A synthetic 3D-lidar (PointCloud2) bag replays through kiss-icp + a 2D slice."""

import numpy as np

from maslam.eval.trajectory_metrics import ate
from maslam.slam.readers import LogFrame, open_log, pointcloud2_xyz, read_tum
from maslam.slam.replay import cloud_to_scan, replay_log
from maslam.slam.writers import write_bag


def _ellipse(n):
    th = np.linspace(0, 2 * np.pi, 161)[:n]
    return np.column_stack(
        [4 + 3 * np.cos(th), 2 + 2 * np.sin(th), np.arctan2(2 * np.cos(th), -3 * np.sin(th))]
    )


def _clouds(office, raycast, truth, seed=0):
    rng = np.random.default_rng(seed)
    ang = -np.pi + np.arange(720) * 2 * np.pi / 720
    frames = []
    for i, p in enumerate(truth):
        r = raycast(office, p, ang, 20.0)
        ok = np.isfinite(r)
        rings = []
        for z in np.linspace(-1.0, 1.5, 12):
            rr = r[ok] + rng.normal(0, 0.01, ok.sum())
            rings.append(
                np.column_stack([rr * np.cos(ang[ok]), rr * np.sin(ang[ok]), np.full(ok.sum(), z)])
            )
        floor = rng.uniform(-3, 3, (300, 2))
        rings.append(np.column_stack([floor, np.full(300, -1.0)]))
        frames.append(LogFrame(10**9 + i * 10**8, cloud=np.vstack(rings)))
    return frames


def test_pointcloud2_bag_replays_to_the_scripted_path(tmp_path, office, raycast_fn):
    truth = _ellipse(90)
    frames = _clouds(office, raycast_fn, truth)
    counts = write_bag(tmp_path / "pc", frames, "ros2-mcap")
    assert counts["clouds"] == 90 and counts["scans"] == 0
    r = open_log(tmp_path / "pc")
    assert r.scan_topic == "/points"
    s = replay_log(tmp_path / "pc", tmp_path / "out")
    assert s["scans"] == 90
    tr = read_tum(tmp_path / "out" / "trajectory.tum")
    times = np.array([f.stamp_ns for f in frames])
    err = ate(tr.times_ns, tr.poses, times, truth)
    assert err["rmse_m"] < 0.05
    # the path length matches the scripted one (no scale drift)
    length = np.hypot(*np.diff(truth[:, :2], axis=0).T).sum()
    assert abs(s["path_length_m"] - length) < 0.05 * length


def test_cloud_helpers(office, raycast_fn):
    f = _clouds(office, raycast_fn, _ellipse(1))[0]
    scan = cloud_to_scan(f.cloud, 5)
    assert scan.n_beams == 720 and np.isfinite(scan.ranges).mean() > 0.7

    from types import SimpleNamespace as NS

    msg = NS(  # a minimal PointCloud2 stand-in
        fields=[NS(name=n, offset=4 * k, datatype=7, count=1) for k, n in enumerate("xyz")],
        width=2,
        height=1,
        point_step=12,
        is_bigendian=False,
        data=np.array([[1, 2, 3], [np.nan, 0, 0]], dtype="<f4").tobytes(),
    )
    pts = pointcloud2_xyz(msg)
    assert pts.tolist() == [[1.0, 2.0, 3.0]]
