import json
import math

import numpy as np
import pytest

from maslam.eval.cli import main
from maslam.eval.trajectory_metrics import (
    ate,
    load_trajectory,
    read_relations,
    relation_errors,
)
from maslam.slam.readers import IntelJsonReader, read_tum
from maslam.slam.replay import replay_log
from maslam.slam.writers import format_stamp, write_bag

OUTPUTS = ("map.pgm", "map.yaml", "map.png", "trajectory.tum", "graph.g2o", "summary.json")
SUMMARY_KEYS = (
    "scans",
    "keyframes",
    "loop_closures_accepted",
    "loop_closures_rejected",
    "log_duration_s",
    "wall_s",
    "realtime_factor",
)


def _intel_json(path, drive, n=None, mutate=None):
    entries = {}
    for k, (t, s, o) in enumerate(zip(drive.times_ns, drive.scans, drive.odom, strict=True)):
        if n is not None and k >= n:
            break
        r = [float(v) if math.isfinite(v) else 81.83 for v in s.ranges[::2][:180]]
        entries[format_stamp(int(t))] = {"range": r, "x": o[0], "y": o[1], "theta": o[2]}
    if mutate:
        mutate(entries)
    path.write_text(json.dumps({"map": entries}))
    return path


def test_replay_writes_every_output(tmp_path, loop_drive):
    log = _intel_json(tmp_path / "log.json", loop_drive, n=60)
    s = replay_log(log, tmp_path / "out")
    for name in OUTPUTS:
        assert (tmp_path / "out" / name).stat().st_size > 0
    on_disk = json.loads((tmp_path / "out" / "summary.json").read_text())
    for k in SUMMARY_KEYS:
        assert k in on_disk
    assert s["scans"] == 60 and s["mode"] == "odometry"
    tr = read_tum(tmp_path / "out" / "trajectory.tum")
    assert len(tr.times_ns) == 60


def test_bad_input_is_counted_not_fatal(tmp_path, loop_drive):
    def mutate(e):
        keys = sorted(e)
        e[keys[5]]["range"][:30] = [float("nan")] * 30  # NaN (as JSON NaN)
        e[keys[6]]["range"][:30] = [-1.0] * 30
        e[keys[7]]["range"][:30] = [float("inf")] * 30
        # a 60 s gap before the last 5 scans
        for k in keys[-5:]:
            sec, frac = k.split(".")
            e[f"{int(sec) + 60}.{frac}"] = e.pop(k)

    log = _intel_json(tmp_path / "bad.json", loop_drive, n=40, mutate=mutate)
    s = replay_log(log, tmp_path / "out")
    assert s["time_gaps"] == 1
    assert s["invalid_beams"] >= 90
    assert s["scans"] == 40
    # the drive moves at 1 m/s; a scan matched after odometry-only ones may correct the
    # pose (this log's 180 beams of a 360-degree scan read as a 180-degree one lag the
    # truth by up to 2 m, and a keyframe added by odometry lets one match catch up
    # 0.28 m in a 0.1 s step), a diverged pose jumps metres
    assert s["max_speed_between_scans_mps"] < 3.0


def test_duplicate_timestamps_in_a_bag(tmp_path, loop_drive):
    from maslam.slam.readers import LogFrame

    fr = [
        LogFrame(int(t), scan=s, odom=o)
        for t, s, o in zip(
            loop_drive.times_ns[:30], loop_drive.scans[:30], loop_drive.odom[:30], strict=True
        )
    ]
    fr.insert(10, fr[9])  # duplicate
    fr.insert(20, fr[5])  # backwards
    write_bag(tmp_path / "d.bag", fr, "ros1")
    s = replay_log(tmp_path / "d.bag", tmp_path / "out")
    assert s["skipped_scans_bad_timestamp"] == 2
    assert s["scans"] == 30


def test_cli_errors_are_one_line(tmp_path, capsys, loop_drive):
    code = main(["replay", str(tmp_path / "missing.bag"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "not found" in err
    p = tmp_path / "short.log"
    p.write_text("FLASER 180 1.0 2.0\n")
    code = main(["replay", str(p), "--out", str(tmp_path / "o2"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "short.log:1" in err and "Traceback" not in err


def test_cli_replay_and_eval(tmp_path, capsys, loop_drive):
    log = _intel_json(tmp_path / "log.json", loop_drive, n=50)
    assert main(["replay", str(log), "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["scans"] == 50
    traj = tmp_path / "o" / "trajectory.tum"
    assert main(["eval", "ate", str(traj), str(log)]) == 0
    res = json.loads(capsys.readouterr().out.strip())
    assert res["n"] == 50 and res["rmse_m"] >= 0
    assert main(["eval", "ate", str(traj), str(log), "--no-align"]) == 0
    raw = json.loads(capsys.readouterr().out.strip())
    assert raw["n"] == 50 and raw["rmse_m"] >= res["rmse_m"] - 1e-12 and "yaw_max_rad" in raw


def test_convert_cli(tmp_path, capsys, loop_drive):
    log = _intel_json(tmp_path / "log.json", loop_drive, n=10)
    assert main(["convert", str(log), str(tmp_path / "o.bag"), "--format", "ros1"]) == 0
    assert json.loads(capsys.readouterr().out)["scans"] == 10
    assert main(["convert", str(log), str(tmp_path / "o.bag")]) == 2  # exists
    assert "already exists" in capsys.readouterr().err


def test_intel_prefix(shared_data, tmp_path):
    """The first 150 scans of the real Intel log: local relations stay accurate."""
    src = shared_data / "intel" / "intel_raw_odometry.json"
    doc = json.loads(src.read_text())["map"]
    keys = sorted(doc, key=float)[:150]
    (tmp_path / "p.json").write_text(json.dumps({"map": {k: doc[k] for k in keys}}))
    s = replay_log(tmp_path / "p.json", tmp_path / "out")
    assert s["scans"] == 150
    t, p = load_trajectory(tmp_path / "out" / "trajectory.tum")
    trans, _rot = relation_errors(t, p, read_relations(shared_data / "intel" / "intel.relations"))
    assert len(trans) >= 5
    assert trans.mean() < 0.07


@pytest.mark.slow
def test_intel_full_accuracy(shared_data, tmp_path):
    d = shared_data / "intel"
    s = replay_log(d / "intel_raw_odometry.json", tmp_path / "out")
    t, p = load_trajectory(tmp_path / "out" / "trajectory.tum")
    trans, _ = relation_errors(t, p, read_relations(d / "intel.relations"))
    assert len(trans) >= 80
    assert trans.mean() <= 0.07
    ref = IntelJsonReader(d / "intel_corrected.json")
    rt = np.array([f.stamp_ns for f in ref])
    rp = np.array([f.odom for f in ref])
    ot, op = load_trajectory(d / "intel_raw_odometry.json")
    est = ate(t, p, rt, rp)["rmse_m"]
    odo = ate(ot, op, rt, rp)["rmse_m"]
    assert est * 10 <= odo
    assert s["loop_closures_accepted"] > 0


@pytest.mark.slow
def test_intel_scan_only_completes(shared_data, tmp_path):
    """Scan-only on Intel (a scan every 3.4 s, median 0.67 m and up to 63 deg apart).

    The constant-velocity guess fails there; before session 29 the failed scans were
    placed at that guess, the velocity taken from them ran away (keyframe steps of
    20-170 m) and iSAM2 stopped with an indeterminate system at keyframe 690. Now a
    failed guess is retried from standing still, the robot stands still if that fails
    too, and the prediction never outruns ``max_speed_mps``.
    """
    s = replay_log(
        shared_data / "intel" / "intel_raw_odometry.json", tmp_path / "out", use_odometry=False
    )
    assert s["mode"] == "scan-only" and s["scans"] == 910
    t, p = load_trajectory(tmp_path / "out" / "trajectory.tum")
    assert len(t) == 910 and np.all(np.isfinite(p))
    # The path stays within the building's scale (496 m of odometry; the run-away
    # keyframe steps alone were 20-170 m each).
    assert s["path_length_m"] < 1000.0


def _intel_prefix(shared_data, tmp_path, n):
    doc = json.loads((shared_data / "intel" / "intel_raw_odometry.json").read_text())["map"]
    keys = sorted(doc, key=float)[:n]
    p = tmp_path / "intel.json"
    p.write_text(json.dumps({"map": {k: doc[k] for k in keys}}))
    return p


def _convert_and_compare(src, tmp_path):
    from maslam.slam.readers import open_log

    ref = replay_log(src, tmp_path / "ref")
    rt = read_tum(tmp_path / "ref" / "trajectory.tum")
    for fmt in ("ros2-mcap", "ros2-sqlite3"):
        bag = tmp_path / fmt
        write_bag(bag, open_log(src), fmt)
        s = replay_log(bag, tmp_path / f"out-{fmt}")
        tr = read_tum(tmp_path / f"out-{fmt}" / "trajectory.tum")
        assert s["scans"] == ref["scans"]
        assert np.array_equal(tr.times_ns, rt.times_ns)
        assert np.abs(tr.poses[:, :2] - rt.poses[:, :2]).max() <= 1e-6


def test_intel_prefix_bag_round_trip(shared_data, tmp_path):
    _convert_and_compare(_intel_prefix(shared_data, tmp_path, 120), tmp_path)


@pytest.mark.slow
def test_intel_full_bag_round_trip(shared_data, tmp_path):
    _convert_and_compare(shared_data / "intel" / "intel_raw_odometry.json", tmp_path)


def test_ccny_bag_scan_only(shared_data, tmp_path):
    """The real ROS 1 bag (no odometry, no tf): scan matching alone carries the pose."""
    s = replay_log(shared_data / "ccny_demo_bag" / "demo.bag", tmp_path / "out")
    assert s["mode"] == "scan-only"
    assert s["scans"] == 360
    assert s["max_speed_between_scans_mps"] < 1.5  # no divergence
    assert s["registration_failures"] == 0
    for name in OUTPUTS:
        assert (tmp_path / "out" / name).stat().st_size > 0
    from maslam.slam.grid import OccupancyGrid

    g = OccupancyGrid.load(tmp_path / "out" / "map.yaml")
    assert g.occupied_mask().sum() > 50 and g.free_mask().sum() > 200


def test_config_reaches_the_pipeline():
    from maslam.slam.config import SlamConfig
    from maslam.slam.replay import pipeline_from_config

    p = pipeline_from_config(SlamConfig(local_map_keyframes=3, loop_closure=False))
    assert p.local_n == 3 and p.loop_closure is False
