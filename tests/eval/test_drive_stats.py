"""How a run drove: legs by outcome up to a length, and turning (eval/drive_stats.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from maslam.eval.drive_stats import (
    IN_PLACE_M_S,
    drive_markdown,
    drive_stats,
    drive_table,
    turning,
)
from maslam.eval.errors import EvalError
from maslam.slam.writers import write_tum

HEADER = (
    "start_time_s,start_length_m,start_x_m,start_y_m,target_x_m,target_y_m,planned_m,"
    "end_time_s,end_length_m,end_x_m,end_y_m,outcome\n"
)


def write_paths(path, legs):
    """legs: (start_length_m, end_length_m, outcome)."""
    rows = [f"0,{a},0,0,1,1,1,1,{b},0,0,{o}\n" for a, b, o in legs]
    path.write_text(HEADER + "".join(rows))


def run_folder(tmp_path, legs, poses, dt_s=0.1):
    write_paths(tmp_path / "paths.csv", legs)
    times = (np.arange(len(poses)) * dt_s * 1e9).astype(np.int64) + 100_000_000
    write_tum(tmp_path / "trajectory_ground_truth.tum", times, np.asarray(poses, float))
    return tmp_path


def test_legs_are_split_by_outcome_and_cut_at_the_length(tmp_path):
    legs = [
        (0.0, 2.0, "arrived"),
        (2.0, 3.5, "blocked_replan"),
        (3.5, 4.0, "target_explored"),
        (4.0, 6.0, "arrived"),  # crosses the cut at 5 m: 1 m counts
        (6.0, 9.0, "arrived"),  # after the cut: not counted
    ]
    poses = [[0.1 * k, 0.0, 0.0] for k in range(100)]
    got = drive_stats(run_folder(tmp_path, legs, poses), upto_m=5.0)
    assert got is not None
    assert got["legs"]["arrived"] == {"n": 2, "driven_m": pytest.approx(3.0)}
    assert got["legs"]["blocked_replan"] == {"n": 1, "driven_m": pytest.approx(1.5)}
    assert got["legs"]["target_explored"] == {"n": 1, "driven_m": pytest.approx(0.5)}
    assert got["legs"]["other"] == {"n": 0, "driven_m": 0.0}
    assert got["between_m"] == pytest.approx(0.0, abs=1e-9)
    whole = drive_stats(tmp_path, upto_m=None)
    assert whole["legs"]["arrived"]["n"] == 3
    assert whole["legs"]["arrived"]["driven_m"] == pytest.approx(7.0)


def test_unknown_outcomes_pool_as_other(tmp_path):
    legs = [(0.0, 1.0, "run_end"), (1.2, 1.5, "timeout")]
    got = drive_stats(run_folder(tmp_path, legs, [[0, 0, 0], [2, 0, 0]]), upto_m=None)
    assert got["legs"]["other"] == {"n": 2, "driven_m": pytest.approx(1.3)}
    assert got["between_m"] == pytest.approx(0.7)  # 2 m driven, 1.3 m of it on legs


def test_turning_in_place_and_on_the_move():
    # a quarter turn in place (no translation), then 1 m straight at 1 m/s while
    # turning another quarter, then a half turn in place past the length cut
    t = np.arange(31) * 0.1
    yaw = np.r_[np.linspace(0, math.pi / 2, 11), np.linspace(math.pi / 2, math.pi, 11)[1:]]
    x = np.r_[np.zeros(11), np.linspace(0, 1, 11)[1:]]
    yaw = np.r_[yaw, np.linspace(math.pi, 2 * math.pi, 11)[1:]]
    x = np.r_[x, np.ones(10)]
    poses = np.column_stack([x, np.zeros_like(x), yaw])
    total, in_place = turning(poses, t, upto_m=math.inf)
    assert total == pytest.approx(2 * math.pi)
    assert in_place == pytest.approx(1.5 * math.pi)
    cut_total, cut_in_place = turning(poses, t, upto_m=0.95)
    assert cut_total == pytest.approx(math.pi)  # the last half turn comes after 1 m
    assert cut_in_place == pytest.approx(math.pi / 2)
    # yaw wraps at +-pi without counting a full turn
    wrap = np.array([[0, 0, math.pi - 0.05], [0, 0, -math.pi + 0.05]])
    assert turning(wrap, np.array([0.0, 1.0]), math.inf)[0] == pytest.approx(0.1)
    # the threshold is a speed: the same 0.01 m step is slow over 1 s, not over 0.1 s
    step = np.array([[0, 0, 0], [0.01, 0, 0.3]])
    assert 0.01 / 1.0 < IN_PLACE_M_S < 0.01 / 0.1
    assert turning(step, np.array([0.0, 1.0]), math.inf)[1] == pytest.approx(0.3)
    assert turning(step, np.array([0.0, 0.1]), math.inf)[1] == 0.0


def test_bad_and_missing_input(tmp_path):
    with pytest.raises(EvalError, match="3 poses but 2 times"):
        turning(np.zeros((3, 3)), np.zeros(2), 1.0)
    assert drive_stats(tmp_path, 1.0) is None  # an old run folder without the files
    write_paths(tmp_path / "paths.csv", [(0, 1, "arrived")])
    assert drive_stats(tmp_path, 1.0) is None  # no trajectory
    (tmp_path / "paths.csv").write_text("start_length_m\n1\n")
    write_tum(tmp_path / "trajectory_ground_truth.tum", np.array([0, 1]), np.zeros((2, 3)))
    assert drive_stats(tmp_path, 1.0) is None  # columns missing


def test_table_means_per_world_and_method_and_markdown():
    def drive(arrived_m, blocked_m, turn):
        legs = {o: {"n": 0, "driven_m": 0.0} for o in ("target_explored", "other")}
        legs["arrived"] = {"n": 2, "driven_m": arrived_m}
        legs["blocked_replan"] = {"n": 1, "driven_m": blocked_m}
        return {"legs": legs, "between_m": 0.5, "turn_rad": turn, "turn_in_place_rad": turn / 2}

    runs = [
        {"world": "env2", "method": "frontier", "drive": drive(10.0, 1.0, 20.0)},
        {"world": "env2", "method": "frontier", "drive": drive(20.0, 3.0, 40.0)},
        {"world": "env2", "method": "ma-slam", "drive": drive(5.0, 9.0, 8.0)},
        {"world": "env2", "method": "ma-slam", "drive": None},  # an old run: left out
    ]
    table = drive_table(runs, methods=["frontier", "ma-slam"], worlds=["env2"])
    fr, ms = table["env2"]["frontier"], table["env2"]["ma-slam"]
    assert fr["n"] == 2 and ms["n"] == 1
    assert fr["driven_m_arrived"] == pytest.approx(15.0)
    assert fr["driven_m_blocked_replan"] == pytest.approx(2.0)
    assert fr["between_m"] == pytest.approx(0.5)
    assert fr["turn_rad"] == pytest.approx(30.0) and fr["turn_in_place_rad"] == 15.0
    assert ms["driven_m_blocked_replan"] == pytest.approx(9.0)
    md = drive_markdown(table)
    row = "| env2 | frontier | 2 | 15.0 m (2.0) | 0.0 m (0.0) | 2.0 m (1.0) | 0.0 m (0.0) | 0.5 m "
    assert row + "| 30 | 15 |" in md
    assert "| env2 | ma-slam | 1 | 5.0 m (2.0)" in md
    assert drive_table([{"world": "a", "method": "b"}]) == {}
    assert drive_markdown({}) == ""
