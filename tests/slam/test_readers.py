import gzip
import json

import numpy as np
import pytest

from maslam.slam.readers import (
    CarmenReader,
    IntelJsonReader,
    LogFrame,
    LogReader,
    LogReadError,
    RosbagReader,
    as_logged,
    open_log,
    read_tum,
)
from maslam.slam.writers import write_bag, write_tum


def _frames(drive, n=20):
    return [
        LogFrame(int(t), scan=s, odom=o)
        for t, s, o in zip(drive.times_ns[:n], drive.scans[:n], drive.odom[:n], strict=True)
    ]


def test_intel_json_sorted_exact_times(tmp_path):
    doc = {
        "map": {
            "976052890.244111": {"range": [1.0] * 180, "x": 1.0, "y": 2.0, "theta": 0.5},
            "976052889.1": {"range": [2.0] * 180, "x": 0.0, "y": 0.0, "theta": 0.0},
        }
    }
    p = tmp_path / "log.json"
    p.write_text(json.dumps(doc))
    r = open_log(p)
    assert isinstance(r, IntelJsonReader) and isinstance(r, LogReader)
    fr = list(r)
    assert [f.stamp_ns for f in fr] == [976052889_100000000, 976052890_244111000]
    s = fr[1].scan
    assert s.n_beams == 180
    assert np.isclose(s.angle_min, -np.pi / 2) and np.isclose(np.rad2deg(s.angle_max), 89.0)
    assert np.allclose(fr[1].odom, [1.0, 2.0, 0.5])


@pytest.mark.parametrize(
    "text,match",
    [
        ("{", "not valid JSON"),
        ('{"x": 1}', "'map'"),
        ('{"map": {"abc": {"range": [1, 2]}}}', "not a time"),
        ('{"map": {"1.5": {"range": [1, 2]}}}', "bad or missing field"),
    ],
)
def test_intel_json_errors(tmp_path, text, match):
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(LogReadError, match=match):
        IntelJsonReader(p)


def _flaser(t, n=180):
    r = " ".join(["1.5"] * n)
    return f"FLASER {n} {r} 0.1 0.2 0.3 1.0 2.0 0.5 {t} host {t}\n"


def test_carmen_flaser_and_gzip(tmp_path):
    p = tmp_path / "x.log.gz"
    with gzip.open(p, "wt") as fh:
        fh.write("# comment\nPARAM a b\nODOM 0 0 0 0 0 0 0.1 h 0.1\n")
        fh.write(_flaser("0.5"))
        fh.write(_flaser("0.7"))
    r = open_log(p)
    assert isinstance(r, CarmenReader)
    fr = list(r)
    assert len(fr) == 2 and fr[0].stamp_ns == 500_000_000
    assert np.allclose(fr[0].odom, [1.0, 2.0, 0.5])
    assert r.stats["carmen_lines_ignored"] == 2


def test_carmen_short_line_names_file_and_line(tmp_path):
    p = tmp_path / "short.log"
    p.write_text(_flaser("0.5") + "FLASER 180 1.0 1.0 1.0\n")
    with pytest.raises(LogReadError, match=r"short\.log:2: FLASER line has 5 fields"):
        list(CarmenReader(p))


def test_real_carmen_log(shared_data):
    r = CarmenReader(shared_data / "intel" / "intel-corrected.log.gz")
    n = 0
    for f in r:
        assert f.scan.n_beams == 180
        n += 1
        if n >= 50:
            break
    assert n == 50


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap", "ros2-sqlite3"])
def test_bag_round_trip(tmp_path, loop_drive, fmt):
    frames = _frames(loop_drive)
    out = tmp_path / ("b.bag" if fmt == "ros1" else "b")
    counts = write_bag(out, frames, fmt)
    assert counts["scans"] == 20
    r = open_log(out)
    assert isinstance(r, RosbagReader) and r.scan_topic == "/scan" and r.odom_topic == "/odom"
    back = list(r)
    assert [f.stamp_ns for f in back] == [f.stamp_ns for f in frames]
    for a, b in zip(frames, back, strict=True):
        assert np.array_equal(a.scan.ranges, b.scan.ranges, equal_nan=True)
        assert np.allclose(a.odom, b.odom, atol=1e-12)
        assert np.isclose(a.scan.angle_increment, b.scan.angle_increment)


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap"])
def test_logged_values_survive_a_bag_exactly(tmp_path, loop_drive, fmt):
    """What as_logged gives is what a bag gives back, to the bit; the raw values of a
    simulated sweep (float64 angles, headings off the readers' grid) are not."""
    raw = _frames(loop_drive)
    raw = [LogFrame(f.stamp_ns, scan=f.scan, odom=f.odom + np.array([0.0, 0.0, 1e-3])) for f in raw]
    logged = [LogFrame(f.stamp_ns, *as_logged(f.scan, f.odom)) for f in raw]
    for frames, name in ((raw, "raw"), (logged, "logged")):
        out = tmp_path / (f"{name}.bag" if fmt == "ros1" else name)
        write_bag(out, frames, fmt)
        back = list(open_log(out))
        same = all(
            a.scan.angle_min == b.scan.angle_min
            and a.scan.angle_increment == b.scan.angle_increment
            and a.scan.range_min == b.scan.range_min
            and a.scan.range_max == b.scan.range_max
            and np.array_equal(a.scan.ranges, b.scan.ranges, equal_nan=True)
            and np.array_equal(a.odom, b.odom)
            for a, b in zip(frames, back, strict=True)
        )
        assert same == (name == "logged"), name
    scan, odom = as_logged(raw[0].scan, raw[0].odom)
    assert np.array_equal(scan.ranges, raw[0].scan.ranges) and scan.stamp_ns == raw[0].scan.stamp_ns
    assert abs(scan.angle_increment - raw[0].scan.angle_increment) < 1e-7
    assert np.array_equal(odom[:2], raw[0].odom[:2]) and abs(odom[2] - raw[0].odom[2]) < 1e-10
    assert as_logged(raw[0].scan, None)[1] is None


def _odom_only_bag(path):
    from rosbags.rosbag1 import Writer

    from maslam.slam.readers import ros1_typestore

    ts = ros1_typestore()
    with Writer(path) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(
            c,
            1,
            ts.serialize_ros1(ts.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"),
        )


def test_bag_without_laserscan_lists_topics(tmp_path):
    p = tmp_path / "none.bag"
    _odom_only_bag(p)
    with pytest.raises(LogReadError, match=r"no sensor_msgs/LaserScan topic; it has: /chatter"):
        open_log(p)


def test_wrong_topic_and_truncated_bag(tmp_path, loop_drive):
    p = tmp_path / "ok.bag"
    write_bag(p, _frames(loop_drive), "ros1")
    with pytest.raises(LogReadError, match=r"topic /laser not in the bag; it has: /odom"):
        open_log(p, scan_topic="/laser")
    with pytest.raises(LogReadError, match=r"/odom is nav_msgs/msg/Odometry, not"):
        open_log(p, scan_topic="/odom")
    data = p.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(LogReadError, match=r"cut\.bag"):
        list(open_log(cut))


def test_unknown_format_and_missing(tmp_path):
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(LogReadError, match="unknown log format"):
        open_log(tmp_path / "a.txt")
    with pytest.raises(LogReadError, match="not found"):
        open_log(tmp_path / "nope.bag")


def test_tum_round_trip(tmp_path):
    t = np.array([1_000_000_001, 2_500_000_000], dtype=np.int64)
    p = np.array([[1.0, 2.0, 3.0], [-1.0, 0.5, -3.1]])
    write_tum(tmp_path / "t.tum", t, p)
    tr = read_tum(tmp_path / "t.tum")
    assert np.array_equal(tr.times_ns, t)
    assert np.allclose(tr.poses, p, atol=1e-9)
    (tmp_path / "bad.tum").write_text("1.0 2 3\n")
    with pytest.raises(LogReadError, match=r"bad\.tum:1"):
        read_tum(tmp_path / "bad.tum")


def test_odometry_from_tf_when_no_odometry_topic(tmp_path, loop_drive):
    frames = _frames(loop_drive, 8)
    write_bag(tmp_path / "tf.bag", frames, "ros1", odometry_topic=False)
    r = open_log(tmp_path / "tf.bag")
    assert r.odom_topic is None and r.tf_topic == "/tf"
    back = list(r)
    assert len(back) == 8
    for a, b in zip(frames, back, strict=True):
        assert np.allclose(a.odom[:2], b.odom[:2]) and np.isclose(a.odom[2], b.odom[2])


def test_carmen_robotlaser1(tmp_path):
    n = 5
    ranges = " ".join(["2.0"] * n)
    line = (
        f"ROBOTLASER1 0 -1.5708 3.1416 0.7854 8.0 0.01 0 {n} {ranges} 0 "
        "0.1 0.2 0.3 1.0 2.0 0.4 0 0 0 0 0 12.5 host 12.5\n"
    )
    p = tmp_path / "r.clf"
    p.write_text(line + "ROBOTLASER1 0 -1.5 3.1 0.7 8.0 0.01 0 5 1 1\n")
    it = iter(CarmenReader(p))
    f = next(it)
    assert f.stamp_ns == 12_500_000_000 and f.scan.n_beams == n
    assert np.isclose(f.scan.angle_increment, 0.7854, atol=1e-6)
    assert np.isclose(f.scan.range_max, 8.0) and np.allclose(f.odom, [1.0, 2.0, 0.4])
    with pytest.raises(LogReadError, match=r"r\.clf:2: ROBOTLASER1 line is too short"):
        next(it)


@pytest.mark.parametrize("fmt,ext", [("ros2-mcap", ".mcap"), ("ros2-sqlite3", ".db3")])
def test_truncated_ros2_bag_is_one_clear_error(tmp_path, loop_drive, fmt, ext):
    bag = tmp_path / "b"
    write_bag(bag, _frames(loop_drive), fmt)
    data = next(bag.glob(f"*{ext}"))
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    with pytest.raises(LogReadError, match=r"b: "):
        list(open_log(bag))
