"""End to end: a small generated office explored in fast mode with SLAM in the loop."""

import json
import subprocess
import sys

import numpy as np
import pytest

from maslam.decision.errors import DecisionError
from maslam.decision.explorer import explorer_names, make_explorer
from maslam.sim.generator import generate_office
from maslam.sim.worlds import save_world


@pytest.fixture(scope="module")
def small_world(tmp_path_factory):
    path = tmp_path_factory.mktemp("world") / "small.yaml"
    save_world(generate_office(3, target_area_m2=60, flavour="rooms"), path)
    return path


def explore_cmd(world, out, *extra):
    """The ``maslam explore`` command line of a fast-mode run."""
    cmd = [sys.executable, "-m", "maslam.eval.cli", "explore", "--world", str(world)]
    return [*cmd, "--mode", "fast", "--out", str(out), *extra]


def explore(world, out, *extra):
    cmd = explore_cmd(world, out, "--max-time", "600", *extra)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def run_a(small_world, tmp_path_factory):
    out = tmp_path_factory.mktemp("run_a")
    r = explore(small_world, out)
    assert r.returncode == 0, r.stderr[-2000:]
    return out


def test_metrics_consistent(run_a):
    m = json.loads((run_a / "metrics.json").read_text())
    assert m["method"] == "frontier" and m["mode"] == "fast"
    assert m["explorable_area_m2"] > 40
    assert not m["failure"] and m["time_to_93_s"] is not None
    assert 0 < m["time_to_75_s"] <= m["time_to_93_s"] <= m["stop_time_s"]
    assert 0 < m["length_to_75_m"] <= m["length_to_93_m"] <= m["stop_length_m"]
    assert m["stop_completeness"] >= 0.93
    assert m["decisions"] > 0 and m["decision_latency_ms_mean"] > 0
    # SLAM in the loop beats dead reckoning.
    assert m["ate_rmse_m"] < m["odometry_ate_rmse_m"]
    # the same error unaligned (the frame coverage is scored in) is never smaller
    assert m["anchored_error_rmse_m"] >= m["ate_rmse_m"] - 1e-9
    assert m["anchored_error_max_m"] >= m["anchored_error_rmse_m"]
    assert 0 <= m["anchored_yaw_error_rmse_rad"] < 0.2
    # the back-end's counters come along
    assert 0 < m["slam"]["keyframes"] <= m["slam"]["scans"]
    assert m["slam"]["loop_closures_accepted"] >= 0


def test_files_written_and_readable(run_a):
    from maslam.eval.trajectory_metrics import load_trajectory
    from maslam.slam.grid import OccupancyGrid

    for f in (
        "map.png",
        "map.pgm",
        "map.yaml",
        "coverage.png",
        "config.yaml",
        "trajectory_estimated.tum",
        "trajectory_ground_truth.tum",
    ):
        assert (run_a / f).is_file(), f
    grid = OccupancyGrid.load(run_a / "map.yaml")
    assert grid.free_mask().sum() > 1000
    t_est, p_est = load_trajectory(run_a / "trajectory_estimated.tum")
    t_gt, p_gt = load_trajectory(run_a / "trajectory_ground_truth.tum")
    assert len(t_est) == len(t_gt) > 10
    assert np.all(np.diff(t_est) > 0)
    # Both in the SLAM frame: they start together at the origin.
    assert np.allclose(p_gt[0], 0.0, atol=1e-9) and np.allclose(p_est[0], 0.0, atol=1e-9)


def test_coverage_nearly_monotone(run_a):
    # Coverage can dip slightly when a loop closure re-rasterises the map; never by much.
    c = np.loadtxt(run_a / "coverage.csv", delimiter=",", skiprows=1)
    assert len(c) > 3
    assert np.all(np.diff(c[:, 0]) >= 0) and np.all(np.diff(c[:, 1]) >= 0)
    assert np.all(np.diff(c[:, 2]) > -0.02)
    assert c[-1, 2] > c[0, 2]
    m = json.loads((run_a / "metrics.json").read_text())
    assert m["stop_completeness"] == pytest.approx(c[-1, 2])


def test_same_seed_same_metrics(run_a, small_world, tmp_path):
    r = explore(small_world, tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    a = json.loads((run_a / "metrics.json").read_text())
    b = json.loads((tmp_path / "metrics.json").read_text())
    for k in (
        "wall_s",
        "robot_time_per_wall_s",
        "decision_latency_ms_mean",
        "decision_latency_ms_p95",
    ):
        a.pop(k), b.pop(k)
    assert a == b


def test_registry_lists_methods():
    assert "frontier" in explorer_names()
    with pytest.raises(DecisionError, match=r"valid methods: .*frontier"):
        make_explorer("nope")


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--world", "env9"], "env1"),
        (["--method", "nope"], "frontier"),
        (["--mode", "warp"], "physics, fast"),
    ],
)
def test_bad_input_is_one_line(args, needle, tmp_path):
    cmd = [sys.executable, "-m", "maslam.eval.cli", "explore", "--out", str(tmp_path / "o"), *args]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("maslam: error")]
    assert len(err) == 1 and needle in err[0]


def test_output_folder_is_a_file(tmp_path, small_world):
    f = tmp_path / "file"
    f.write_text("x")
    r = explore(small_world, f)
    assert r.returncode != 0 and "is an existing file" in r.stderr


def test_ctrl_c_leaves_valid_partial_outputs(tmp_path):
    import signal
    import time

    out = tmp_path / "run"
    # physics mode: a whole env2 run takes 20 s or more of wall time (a fast one only
    # ~7 s, which a loaded machine can finish before the interrupt arrives)
    cmd = explore_cmd("env2", out, "--mode", "physics")
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    # Wait until the run loop reports progress, then interrupt it.
    deadline = time.monotonic() + 120
    for line in p.stderr:
        if "coverage" in line or time.monotonic() > deadline:
            break
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-2000:]
    assert "Traceback" not in err
    m = json.loads((out / "metrics.json").read_text())
    assert m["partial"] is True and m["stop_reason"] == "interrupted"
    from maslam.slam.grid import OccupancyGrid

    assert OccupancyGrid.load(out / "map.yaml").free_mask().any()
    assert (out / "trajectory_estimated.tum").read_text().strip()


def test_robot_radius_option_sets_robot_and_planner(small_world, tmp_path):
    import yaml

    r = subprocess.run(
        explore_cmd(small_world, tmp_path, "--max-time", "20", "--robot-radius", "0.2"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert cfg["sim"]["robot_radius_m"] == 0.2 == cfg["planning"]["robot_radius_m"]
    bad = subprocess.run(
        explore_cmd(small_world, tmp_path / "b", "--robot-radius", "0"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert bad.returncode != 0 and "robot-radius" in bad.stderr


@pytest.fixture
def built_runs(monkeypatch):
    """Every ExplorationRun built during the test, in order (its __init__ spied on)."""
    from maslam.eval import explore as explore_mod

    seen = []
    init = explore_mod.ExplorationRun.__init__

    def spy(self, *a, **k):
        init(self, *a, **k)
        seen.append(self)

    monkeypatch.setattr(explore_mod.ExplorationRun, "__init__", spy)
    return seen


def test_structure_section_reaches_the_explorer_and_the_run(small_world, tmp_path, built_runs):
    from maslam.decision.explorer import explorer_accepts
    from maslam.eval.config import load_config
    from maslam.eval.run_explore import run_explore_command

    assert explorer_accepts("nearest-boundary", "structure")
    assert explorer_accepts("ma-slam", "structure")
    assert explorer_accepts("boundary-score", "structure")
    assert not explorer_accepts("frontier", "structure")
    seen = built_runs
    cfg = load_config(None)
    cfg = cfg.model_copy(
        update={"structure": cfg.structure.model_copy(update={"bandwidth_quantile": 0.1})}
    )
    for n, method in enumerate(("nearest-boundary", "frontier")):
        run_explore_command(
            cfg,
            world=str(small_world),
            method=method,
            seed=0,
            out=tmp_path / method,
            mode="fast",
            max_time_s=15.0,
        )
        assert seen[n].state.params.bandwidth_quantile == 0.1
    assert seen[0].explorer.structure.bandwidth_quantile == 0.1


def test_ma_slam_runs_with_the_structure_of_its_weights_and_records_it(small_world, tmp_path):
    import json
    import shutil

    import yaml

    from maslam.decision.masl import DEFAULT_WEIGHTS
    from maslam.eval.config import load_config
    from maslam.eval.run_explore import run_explore_command
    from maslam.structure.config import StructureParams

    w = tmp_path / "w.zip"
    shutil.copy(DEFAULT_WEIGHTS, w)
    side = json.loads(DEFAULT_WEIGHTS.with_suffix(".json").read_text())
    side["structure_config"] = StructureParams(bandwidth_quantile=0.1).model_dump()
    w.with_suffix(".json").write_text(json.dumps(side))
    cfg = load_config(None)
    cfg = cfg.model_copy(update={"decision": cfg.decision.model_copy(update={"weights": str(w)})})
    for name, structure in (("trained", cfg.structure), ("set", None)):
        if structure is None:  # a config that sets the quantile explicitly wins
            structure = cfg.structure.model_copy(update={"bandwidth_quantile": 0.3})
        run_cfg = cfg.model_copy(update={"structure": structure})
        run_explore_command(
            run_cfg,
            world=str(small_world),
            method="ma-slam",
            seed=0,
            out=tmp_path / name,
            mode="fast",
            max_time_s=10.0,
        )
        recorded = yaml.safe_load((tmp_path / name / "config.yaml").read_text())
        used = recorded["structure"]
        assert used["bandwidth_quantile"] == (0.1 if name == "trained" else 0.3)
        # the frame of the shipped weights' sidecar, not the config's default "map"
        assert recorded["decision"]["action_frame"] == side["decision_config"]["action_frame"]
        assert recorded["decision"]["action_frame"] != cfg.decision.action_frame


def test_pocket_and_remnant_options_reach_the_learned_explorer(small_world, tmp_path, monkeypatch):
    import json

    import maslam.decision.explorer as registry
    from maslam.eval.config import load_config
    from maslam.eval.run_explore import run_explore_command

    made = []
    real = registry.make_explorer

    def spy(name, **kwargs):
        ex = real(name, **kwargs)
        made.append(ex)
        return ex

    monkeypatch.setattr(registry, "make_explorer", spy)
    cfg = load_config(None)
    dec = cfg.decision.model_copy(
        update={
            "local_first_m": 3.5,
            "local_first_max_view_m2": 6.0,
            "local_first_detour_m": 0.5,
            "behind_first_m": 9.0,
            "behind_first_share": 0.5,
        }
    )
    run_explore_command(
        cfg.model_copy(update={"decision": dec}),
        world=str(small_world),
        method="ma-slam",
        seed=0,
        out=tmp_path / "lf",
        mode="fast",
        max_time_s=10.0,
    )
    assert made and made[0].local_first == {
        "local_m": 3.5,
        "min_view_m2": 1.0,
        "max_view_m2": 6.0,
        "detour_m": 0.5,
    }
    assert made[0].behind_first == {
        "radius_m": 9.0,
        "min_view_m2": 12.0,
        "max_total_m2": 40.0,
        "max_share": 0.5,
    }
    metrics = json.loads((tmp_path / "lf" / "metrics.json").read_text())
    assert metrics["local_firsts"] == made[0].local_firsts
    assert metrics["behind_firsts"] == made[0].behind_firsts


def test_stop_at_ends_the_run_at_that_completeness(small_world, run_a, tmp_path):
    import yaml

    full = json.loads((run_a / "metrics.json").read_text())
    r = explore(small_world, tmp_path, "--stop-at", "0.75")
    assert r.returncode == 0, r.stderr[-2000:]
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["stop_reason"] == "stop at 75.0 % completeness" and not m["natural_stop"]
    assert "(stop at 75.0 % completeness)" in r.stdout  # the summary line says why it ended
    assert 0.75 <= m["stop_completeness"] < full["stop_completeness"]
    assert m["stop_time_s"] < full["stop_time_s"]
    # fast mode repeats exactly: the same run up to the stop
    assert m["time_to_75_s"] == full["time_to_75_s"] and m["time_to_93_s"] is None
    cfg = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert cfg["eval"]["stop_at_completeness"] == 0.75  # the run directory records it
    bad = explore(small_world, tmp_path / "b", "--stop-at", "1.5")
    assert bad.returncode != 0 and "stop-at" in bad.stderr


def test_paths_csv_has_a_row_per_followed_path(run_a):
    import csv

    from maslam.eval.explore import PATH_COLUMNS

    m = json.loads((run_a / "metrics.json").read_text())
    with (run_a / "paths.csv").open() as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == PATH_COLUMNS
        rows = list(reader)
    outcomes = [r["outcome"] for r in rows]
    # every counted outcome has its row; the path under way at the stop ends as run_end
    for k, n in m["path_outcomes"].items():
        assert outcomes.count(k) == n
    assert len(rows) - sum(m["path_outcomes"].values()) == outcomes.count("run_end") <= 1
    num = np.array([[float(r[c]) for c in PATH_COLUMNS[:-1]] for r in rows])
    start_t, start_l, end_t, end_l = num[:, 0], num[:, 1], num[:, 7], num[:, 8]
    assert np.all(end_t >= start_t) and np.all(end_l >= start_l - 1e-6)
    assert np.all(start_t[1:] >= end_t[:-1] - 1e-6)  # one after the other
    assert np.all(num[:, 6] > 0)  # planned lengths
    assert end_l[-1] <= m["stop_length_m"] + 1e-3
    arrived = np.array([o == "arrived" for o in outcomes])
    # an arrival ends at its target (fast mode follows the path exactly; SLAM frame)
    gap = np.hypot(num[arrived, 9] - num[arrived, 4], num[arrived, 10] - num[arrived, 5])
    assert arrived.any() and np.median(gap) < 0.3


def test_body_check_settings_reach_the_run(small_world, tmp_path, built_runs):
    from maslam.eval.config import load_config
    from maslam.eval.run_explore import run_explore_command

    seen = built_runs
    cfg = load_config(None)
    assert cfg.eval.explore_body_check_m == 0.1  # on by default (session 35)
    cfg = cfg.model_copy(
        update={
            "eval": cfg.eval.model_copy(update={"explore_body_check_m": 0.2}),
            "sim": cfg.sim.model_copy(update={"robot_radius_m": 0.22}),
        }
    )
    run_explore_command(
        cfg, world=str(small_world), method="frontier", seed=0, out=tmp_path / "r",
        mode="fast", max_time_s=5.0,
    )  # fmt: skip
    assert (seen[0].body_check_m, seen[0].body_radius_m) == (0.2, 0.22)
    m = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert m["body_turns"] == 0  # fast mode has no follower


def test_hidden_view_setting_reaches_the_ma_slam_explorer(small_world, tmp_path, built_runs):
    from maslam.eval.config import load_config
    from maslam.eval.run_explore import run_explore_command

    cfg = load_config(None)
    assert cfg.decision.hidden_view is False  # off by default
    for n, flag in enumerate((False, True)):
        run_explore_command(
            cfg.model_copy(
                update={"decision": cfg.decision.model_copy(update={"hidden_view": flag})}
            ),
            world=str(small_world), method="ma-slam", seed=0, out=tmp_path / str(n),
            mode="fast", max_time_s=5.0,
        )  # fmt: skip
        assert built_runs[n].explorer.hidden_view is flag


def test_the_oracle_explores_with_the_truth(small_world, tmp_path):
    """The privileged oracle plans on the world file's truth and reaches 93 %."""
    r = explore(small_world, tmp_path, "--method", "oracle")
    assert r.returncode == 0, r.stderr[-2000:]
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["method"] == "oracle" and m["time_to_93_s"] is not None
    assert m["length_to_93_m"] > 0 and m["decisions"] > 0


def test_recheck_period_sets_how_often_a_physics_run_looks_at_the_map(
    small_world, tmp_path, built_runs
):
    from maslam.eval.config import MaslamConfig, load_config
    from maslam.eval.errors import EvalError
    from maslam.eval.explore import ExplorationRun
    from maslam.eval.run_explore import run_explore_command

    cfg = load_config(None)
    assert cfg.eval.explore_recheck_period_s == 1.0
    looks = {}
    for period in (1.0, 0.25):
        run_cfg = cfg.model_copy(
            update={"eval": cfg.eval.model_copy(update={"explore_recheck_period_s": period})}
        )
        run_explore_command(
            run_cfg,
            world=str(small_world),
            method="frontier",
            seed=0,
            out=tmp_path / str(period),
            mode="physics",
            max_time_s=20.0,
        )
        run = built_runs[-1]
        assert run.recheck_period_s == period
        t = np.asarray(run.record.coverage.times_s)
        # coverage is sampled at each look while a path is followed (and at decisions)
        looks[period] = int((np.diff(t) >= 0.9 * period).sum())
    assert looks[0.25] >= 2.5 * looks[1.0] > 0
    with pytest.raises(ValueError):
        MaslamConfig.model_validate({"eval": {"explore_recheck_period_s": 0}})
    with pytest.raises(EvalError, match="recheck_period_s"):
        ExplorationRun(None, None, None, None, mode="physics", recheck_period_s=0.0)
