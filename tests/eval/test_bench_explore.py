"""``maslam bench explore``: aggregation, argument parsing, one tiny real run, resume."""

import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from maslam.eval.bench_explore import (
    RunSpec,
    _read_done,
    _run_one,
    aggregate,
    check_methods,
    expand_worlds,
    failures_markdown,
    group_aggregate,
    group_table,
    paired_ratios,
    paired_table,
    parse_names,
    parse_seeds,
    plan_runs,
    plot_ratios,
    plot_reach,
    reach_columns,
    reach_levels,
    reach_markdown,
    reach_table,
    results_table,
    world_groups,
    world_labels,
)
from maslam.eval.drive_stats import OUTCOMES as DRIVE_OUTCOMES
from maslam.eval.errors import EvalError

MASLAM = [sys.executable, "-m", "maslam.eval.cli"]


def m(world, method, seed, t93, l93, collisions=0, ate=0.05):
    """A metrics.json-like record; ``t93`` None: the run never reached 93 %."""
    return {
        "world": world,
        "method": method,
        "seed": seed,
        "time_to_93_s": t93,
        "length_to_93_m": l93,
        "failure": t93 is None,
        "collisions": collisions,
        "ate_rmse_m": ate,
        "anchored_error_max_m": 4 * ate,
        "wall_s": 10.0,
    }


@pytest.fixture
def runs():
    return [
        # env2: frontier 100/200/300 s (one failure besides), ma-slam 150/250 s
        m("env2", "frontier", 0, 100.0, 20.0, collisions=1),
        m("env2", "frontier", 1, 200.0, 40.0),
        m("env2", "frontier", 2, 300.0, 60.0, collisions=2),
        m("env2", "frontier", 3, None, None, ate=float("nan")),
        m("env2", "ma-slam", 0, 150.0, 30.0),
        m("env2", "ma-slam", 1, 250.0, 50.0),
        # env3: the baseline fails every run
        m("env3", "frontier", 0, None, None),
        m("env3", "frontier", 1, None, None),
        m("env3", "ma-slam", 0, 400.0, 80.0),
    ]


def test_aggregate_means_stds_failures_and_ratios(runs):
    agg = aggregate(runs, methods=["frontier", "ma-slam"], worlds=["env2", "env3"])
    assert agg["baseline"] == "frontier" and agg["runs"] == 9 and agg["failures"] == 3
    f = agg["table"]["env2"]["frontier"]
    assert f["n"] == 4 and f["failures"] == 1  # the failed run counts ...
    assert f["time_to_93_s_mean"] == pytest.approx(200.0)  # ... but not in the mean
    assert f["time_to_93_s_std"] == pytest.approx(np.std([100.0, 200.0, 300.0]))
    assert f["length_to_93_m_mean"] == pytest.approx(40.0)
    assert f["length_to_93_m_std"] == pytest.approx(np.std([20.0, 40.0, 60.0]))
    assert f["collisions"] == 3
    assert f["time_ratio"] is None and f["length_ratio"] is None  # the baseline itself
    assert f["ate_rmse_m_mean"] == pytest.approx(0.05)  # the NaN is left out
    assert f["anchored_error_max_m_max"] == pytest.approx(0.2)
    s = agg["table"]["env2"]["ma-slam"]
    assert s["n"] == 2 and s["failures"] == 0
    assert s["time_to_93_s_mean"] == pytest.approx(200.0)
    assert s["time_to_93_s_std"] == pytest.approx(50.0)  # population std
    assert s["time_ratio"] == pytest.approx(1.0)
    assert s["length_ratio"] == pytest.approx(40.0 / 40.0)


def test_aggregate_baseline_failed_everywhere_gives_no_ratio(runs):
    agg = aggregate(runs, methods=["frontier", "ma-slam"])
    f3, s3 = agg["table"]["env3"]["frontier"], agg["table"]["env3"]["ma-slam"]
    assert f3["n"] == 2 and f3["failures"] == 2
    assert f3["time_to_93_s_mean"] is None and f3["time_to_93_s_std"] is None
    assert s3["time_to_93_s_mean"] == pytest.approx(400.0) and s3["time_to_93_s_std"] == 0.0
    assert s3["time_ratio"] is None and s3["length_ratio"] is None
    # pooled over both worlds: frontier 100/200/300, ma-slam 150/250/400
    o = agg["overall"]["ma-slam"]
    assert o["n"] == 3 and o["time_ratio"] == pytest.approx((800.0 / 3) / 200.0)
    table = results_table(agg)
    assert "| env3 | frontier | 2 | 2 | — | — | baseline | baseline | 0 |" in table
    assert "| env2 | frontier | 4 | 1 | 200 ± 82 | 40.0 ± 16.3 | baseline |" in table
    assert "| all | ma-slam | 3 |" in table
    json.dumps(agg, allow_nan=False)  # strict JSON


def test_paired_ratios_pair_by_seed_and_skip_unfinished(runs):
    p = paired_ratios(runs, methods=["frontier", "ma-slam"], worlds=["env2", "env3"])
    c = p["env2"]["ma-slam"]
    # seed 0: 150 / 100 s, 30 / 20 m; seed 1: 250 / 200 s, 50 / 40 m
    assert c["seeds"] == [0, 1]
    assert c["time_ratio"] == pytest.approx([1.5, 1.25])
    assert c["length_ratio"] == pytest.approx([1.5, 1.25])
    assert c["time_ratio_mean"] == pytest.approx(1.375)
    assert c["time_ratio_se"] == pytest.approx(np.std([1.5, 1.25], ddof=1) / np.sqrt(2))
    # the ratio of means (1.0) and the mean of the per-seed ratios differ: both are kept
    agg = aggregate(runs, methods=["frontier", "ma-slam"])
    assert agg["table"]["env2"]["ma-slam"]["time_ratio"] == pytest.approx(1.0)
    # env3: the baseline never reached 93 %, so there is nothing to pair
    e3 = p["env3"]["ma-slam"]
    assert e3["seeds"] == [] and e3["time_ratio_mean"] is None and e3["time_ratio_se"] is None
    assert "frontier" not in p["env2"]  # the baseline has no cell of its own
    one = paired_ratios([m("env4", "a", 0, 10.0, 2.0), m("env4", "b", 0, 5.0, 3.0)])
    assert one["env4"]["b"]["time_ratio_mean"] == pytest.approx(0.5)
    assert one["env4"]["b"]["length_ratio_se"] is None  # one seed: no standard error
    table = paired_table(p, "frontier")
    assert "| env2 | ma-slam | 2 | 1.38 ± 0.12 | 1.38 ± 0.12 |" in table
    assert "| env3 | ma-slam | 0 | — | — |" in table
    assert paired_table({}, "frontier") == ""
    json.dumps(p, allow_nan=False)


def test_group_aggregate_pools_worlds_of_one_flavour():
    runs = [
        m("a1", "frontier", 0, 100.0, 10.0),
        m("a1", "rule", 0, 50.0, 20.0),
        m("a2", "frontier", 0, 300.0, 30.0),
        m("a2", "rule", 0, 150.0, 30.0),
        m("a2", "rule", 1, 150.0, 30.0),  # no frontier run of seed 1: not paired
        m("b1", "frontier", 0, 200.0, 40.0),
        m("b1", "rule", 0, None, None),
        m("c1", "frontier", 0, 10.0, 1.0),  # a world without a flavour
        m("c1", "rule", 0, 10.0, 1.0),
    ]
    groups = {"a1": "corridors", "a2": "corridors", "b1": "dense"}
    g = group_aggregate(runs, groups, methods=["frontier", "rule"])
    assert list(g) == ["corridors", "dense"]
    corr = g["corridors"]
    assert corr["worlds"] == ["a1", "a2"]
    assert corr["rows"]["frontier"]["time_to_93_s_mean"] == pytest.approx(200.0)
    assert corr["rows"]["rule"]["n"] == 3
    assert corr["rows"]["rule"]["time_to_93_s_mean"] == pytest.approx(350.0 / 3)
    # ratio of pooled means: lengths 80/3 over 20
    assert corr["rows"]["rule"]["length_ratio"] == pytest.approx((80.0 / 3) / 20.0)
    # per-seed ratios pooled over both worlds: lengths 2.0 and 1.0, times 0.5 and 0.5
    cell = corr["paired"]["rule"]
    assert cell["pairs"] == 2
    assert cell["length_ratio_mean"] == pytest.approx(1.5)
    assert cell["length_ratio_se"] == pytest.approx(0.5)
    assert cell["time_ratio_mean"] == pytest.approx(0.5)
    dense = g["dense"]
    assert dense["rows"]["rule"]["failures"] == 1 and dense["rows"]["rule"]["length_ratio"] is None
    assert dense["paired"]["rule"]["pairs"] == 0
    assert dense["paired"]["rule"]["length_ratio_mean"] is None
    table = group_table(g, "frontier")
    assert (
        "| corridors | 2 | rule | 3 | 0 |" in table
        and "| 1.33 | 2 | 0.50 ± 0.00 | 1.50 ± 0.50 |" in table
    )
    assert "| dense | 1 | rule | 1 | 1 |" in table
    # one world per flavour: the per-world table says it all
    assert group_table(group_aggregate(runs, {"a1": "corridors"}), "frontier") == ""


def test_world_groups_are_the_generator_flavours(tmp_path):
    from maslam.sim.generator import generate_office
    from maslam.sim.worlds import save_world

    p = save_world(generate_office(5, target_area_m2=120.0, flavour="dense"), tmp_path / "o.yaml")
    assert world_groups(["env2", str(p)], ["env2", "o"]) == {"env2": "corridors", "o": "dense"}


def test_plot_ratios_writes_a_png(runs, tmp_path):
    p = paired_ratios(runs, methods=["frontier", "ma-slam"])
    out = plot_ratios(p, tmp_path / "fig" / "ratios.png", baseline="frontier")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bare = plot_ratios(p, tmp_path / "bare.png", baseline="frontier", margins=None)
    assert bare.stat().st_size > 0
    # a folder of floor plans: more worlds than fit side by side -> time above length
    cell = next(iter(p.values()))
    many = {f"houseexpo-{k:02d}-0123456789": cell for k in range(12)}
    big = plot_ratios(many, tmp_path / "many.png", baseline="frontier")
    from PIL import Image

    w_few, h_few = Image.open(out).size
    w_many, h_many = Image.open(big).size
    assert h_many == 2 * h_few and w_many >= w_few


def write_coverage(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    body = "".join(f"{t},{length},{c}\n" for t, length, c in rows)
    path.write_text("time_s,length_m,coverage\n" + body)
    return path


def test_reach_levels_take_the_first_sample_at_or_above(tmp_path):
    csv = write_coverage(
        tmp_path / "coverage.csv",
        [(0.1, 0.0, 0.1), (5.0, 2.0, 0.3), (9.0, 4.0, 0.52), (12.0, 6.0, 0.49), (20.0, 9.0, 0.8)],
    )
    got = reach_levels(csv, levels=(0.1, 0.3, 0.5, 0.75, 0.93))
    assert got == [
        [0.1, 0.1, 0.0],
        [0.3, 5.0, 2.0],
        [0.5, 9.0, 4.0],  # the first crossing, not the dip after it
        [0.75, 20.0, 9.0],
        [0.93, None, None],  # never reached
    ]
    assert reach_levels(tmp_path / "missing.csv") is None


def test_reach_table_means_over_the_runs_that_reached_a_level():
    def rec(method, seed, reach):
        return {"world": "env2", "method": method, "seed": seed, "reach": reach}

    runs = [
        rec("frontier", 0, [[0.5, 100.0, 20.0], [0.93, 300.0, 60.0]]),
        rec("frontier", 1, [[0.5, 200.0, 40.0], [0.93, None, None]]),
        rec("ma-slam", 0, [[0.5, 50.0, 10.0], [0.93, 150.0, 30.0]]),
        rec("ma-slam", 1, None),  # no coverage.csv: reaches nothing
    ]
    t = reach_table(runs, levels=(0.5, 0.93))
    f, m = t["env2"]["frontier"], t["env2"]["ma-slam"]
    assert f["0.50"] == {"n": 2, "time_s_mean": 150.0, "length_m_mean": 30.0}
    assert f["0.93"] == {"n": 1, "time_s_mean": 300.0, "length_m_mean": 60.0}
    assert m["0.50"]["n"] == 1 and m["0.93"]["length_m_mean"] == 30.0
    md = reach_markdown(t)
    assert "| world | method | 50 % | 93 % |" in md
    assert "| env2 | frontier | 30 m / 150 s | 60 m / 300 s |" in md
    empty = reach_table([rec("frontier", 0, [[0.5, None, None]])], levels=(0.5,))
    assert empty["env2"]["frontier"]["0.50"] == {"n": 0, "time_s_mean": None, "length_m_mean": None}
    assert "| env2 | frontier | — |" in reach_markdown(empty)


def test_plot_reach_writes_a_png(tmp_path):
    reach = [[q, 100 * q, 20 * q] for q in (0.25, 0.5, 0.75, 0.93)]
    runs = [
        {"world": w, "method": meth, "seed": 0, "reach": reach}
        for w in ("env2", "env3")
        for meth in ("frontier", "ma-slam")
    ]
    runs.append({"world": "env3", "method": "ma-slam", "seed": 1, "reach": None})
    runs.append({"world": "env4", "method": "frontier", "seed": 0, "reach": None})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a world without data: an empty panel, no warning
        path = plot_reach(runs, tmp_path / "r" / "reach.png")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_reach_pools_worlds_by_flavour_beyond_the_column_limit(tmp_path):
    worlds = [f"w{k}" for k in range(10)]
    groups = {w: ("corridors" if k < 6 else "dense") for k, w in enumerate(worlds[:9])}
    runs = [{"world": w, "method": "frontier", "seed": 0, "reach": None} for w in worlds]
    pooled, cols = reach_columns(runs, worlds, groups, max_columns=8)
    assert cols == ["corridors (6 worlds)", "dense (3 worlds)", "other (1 world)"]
    assert [r["world"] for r in pooled].count("corridors (6 worlds)") == 6
    assert runs[0]["world"] == "w0"  # the caller's runs are not changed
    # few worlds, or no flavours: one column per world
    assert reach_columns(runs[:8], worlds[:8], groups)[1] == worlds[:8]
    assert reach_columns(runs, worlds, {})[1] == worlds
    reach = [[q, 100 * q, 20 * q] for q in (0.25, 0.5, 0.93)]
    for r in runs:
        r["reach"] = reach
    path = plot_reach(runs, tmp_path / "reach.png", groups=groups)
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_aggregate_orders_by_first_appearance():
    agg = aggregate([m("env4", "ma-slam", 0, 10.0, 1.0), m("env4", "frontier", 0, 20.0, 2.0)])
    assert agg["baseline"] == "ma-slam" and agg["worlds"] == ["env4"] and agg["overall"] == {}
    assert agg["table"]["env4"]["frontier"]["time_ratio"] == pytest.approx(2.0)


def test_failures_table_lists_the_runs_short_of_93_percent():
    short = m("env2", "ma-slam", 1, None, None) | {
        "stop_completeness": 0.869,
        "stop_completeness_aligned": 0.951,
        "map_turn_deg": -12.96,
        "stop_reason": "natural stop",
    }
    old = m("env3", "frontier", 4, None, None) | {"stop_completeness": 0.5}  # before the keys
    text = failures_markdown([m("env2", "frontier", 0, 100.0, 20.0), short, old])
    assert "| env2 | ma-slam | 1 | 86.9 % | 95.1 % | -13.0 | natural stop |" in text
    assert "| env3 | frontier | 4 | 50.0 % | n/a | n/a |  |" in text
    assert "| env2 | frontier | 0 " not in text  # it reached 93 %
    assert failures_markdown([m("env2", "frontier", 0, 100.0, 20.0)]) == ""


def test_parse_seeds():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("1,3") == [1, 3]
    assert parse_seeds(" 0-1, 7 ") == [0, 1, 7]
    assert parse_seeds("5") == [5]
    for bad in ("", "a", "1-", "3-1", "1,,2", "-1", "0-2,1", "1.5"):
        with pytest.raises(EvalError, match="--seeds"):
            parse_seeds(bad)


def test_parse_names():
    assert parse_names("env2, env3", "worlds") == ["env2", "env3"]
    for bad in ("", "env2,", "env2,env2"):
        with pytest.raises(EvalError, match="--worlds"):
            parse_names(bad, "worlds")


def test_a_world_folder_expands_into_its_world_files(tmp_path):
    plans = tmp_path / "plans"
    plans.mkdir()
    for name in ("b.json", "a.yaml", "LICENSE", "notes.txt"):
        (plans / name).write_text("{}")
    (plans / "sub").mkdir()
    (plans / "sub" / "c.json").write_text("{}")  # not recursive
    got = expand_worlds(["env2", str(plans)])
    assert got == ["env2", str(plans / "a.yaml"), str(plans / "b.json")]
    assert world_labels(got) == ["env2", "a", "b"]
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "LICENSE").write_text("")
    with pytest.raises(EvalError, match="holds no world files"):
        expand_worlds([str(empty)])


def test_runs_are_interleaved(tmp_path):
    specs = plan_runs(["env2", "env3"], ["env2", "env3"], [0, 1], ["a", "b"], tmp_path)
    assert [(s.label, s.seed, s.method) for s in specs[:4]] == [
        ("env2", 0, "a"),
        ("env2", 0, "b"),
        ("env2", 1, "a"),
        ("env2", 1, "b"),
    ]
    assert specs[0].out == tmp_path / "a" / "env2-0"


def test_a_method_can_bring_its_own_weights(tmp_path, monkeypatch):
    weights = tmp_path / "w" / "model.zip"
    weights.parent.mkdir()
    weights.write_bytes(b"")
    spec_name = f"ma-slam@{weights}"
    check_methods(["frontier", "ma-slam", spec_name])  # two ma-slam variants side by side
    with pytest.raises(EvalError, match="no weights file"):
        check_methods([f"ma-slam@{tmp_path / 'missing.zip'}"])
    with pytest.raises(EvalError, match="takes no weights"):
        check_methods([f"frontier@{weights}"])
    for name in ("a b.zip", "a_b.zip"):
        (tmp_path / name).write_bytes(b"")
    with pytest.raises(EvalError, match="share the folder"):
        check_methods([f"ma-slam@{tmp_path / 'a b.zip'}", f"ma-slam@{tmp_path / 'a_b.zip'}"])
    spec = plan_runs(["env4"], ["env4"], [0], [spec_name], tmp_path)[0]
    assert spec.out.parent.parent == tmp_path and "/" not in spec.out.parent.name
    assert spec.out.parent.name.startswith("ma-slam@")
    # the worker runs the explorer by its name, with decision.weights set for this run
    seen = {}

    def fake_run(cfg, **kw):
        seen.update(kw, weights=cfg.decision.weights)
        return {"method": kw["method"]}

    import maslam.eval.run_explore as run_explore
    from maslam.eval.config import MaslamConfig

    monkeypatch.setattr(run_explore, "run_explore_command", fake_run)
    _run_one(MaslamConfig(), spec, "fast", 5.0, 30)
    assert seen["method"] == "ma-slam" and seen["weights"] == str(weights)
    # a finished run of the variant resumes under its own name
    spec.out.mkdir(parents=True)
    (spec.out / "metrics.json").write_text(
        json.dumps({"method": "ma-slam", "seed": 0, "mode": "fast"})
    )
    assert _read_done(spec, "fast", 5.0)["method"] == "ma-slam"


def test_resume_skips_partial_and_refuses_other_settings(tmp_path):
    spec = RunSpec("env4", "env4", "frontier", 0, tmp_path)
    assert _read_done(spec, "fast", 5.0) is None  # nothing there yet
    rec = {"method": "frontier", "seed": 0, "mode": "fast", "partial": True}
    (tmp_path / "metrics.json").write_text(json.dumps(rec))
    assert _read_done(spec, "fast", 5.0) is None  # interrupted: run again
    rec["partial"] = False
    (tmp_path / "metrics.json").write_text(json.dumps(rec))
    assert _read_done(spec, "fast", 5.0)["seed"] == 0
    with pytest.raises(EvalError, match="mode 'fast'"):
        _read_done(spec, "physics", 5.0)
    (tmp_path / "bench.json").write_text(json.dumps({"mode": "fast", "max_time_s": 5.0}))
    with pytest.raises(EvalError, match="max_time_s"):
        _read_done(spec, "fast", 1800.0)


def test_resume_accepts_runs_that_went_at_least_as_far(tmp_path):
    spec = RunSpec("env4", "env4", "frontier", 0, tmp_path)
    rec = {"method": "frontier", "seed": 0, "mode": "fast", "partial": False}
    (tmp_path / "metrics.json").write_text(json.dumps(rec))

    def marker(stop):
        body = {"mode": "fast", "max_time_s": 5.0, "stop_at_completeness": stop}
        (tmp_path / "bench.json").write_text(json.dumps(body))

    marker(None)  # ran to the limit: serves any stop
    assert _read_done(spec, "fast", 5.0, 0.93)["seed"] == 0
    assert _read_done(spec, "fast", 5.0, None)["seed"] == 0
    marker(0.95)
    assert _read_done(spec, "fast", 5.0, 0.93)["seed"] == 0
    with pytest.raises(EvalError, match=r"stop_at_completeness 0\.95"):
        _read_done(spec, "fast", 5.0, 0.97)
    marker(0.93)  # stopped early: not a run to the limit
    with pytest.raises(EvalError, match="stop_at_completeness"):
        _read_done(spec, "fast", 5.0, None)


def bench(out: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [*MASLAM, "bench", "explore", "--out", str(out), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def test_tiny_run_end_to_end_and_resume(tmp_path):
    # env4: the smallest built-in world; 5 s of robot time is a fraction of a second
    args = ("--worlds", "env4", "--seeds", "0", "--methods", "frontier", "--mode", "fast")
    out = tmp_path / "bench"
    r = bench(out, *args, "--max-time", "5")
    assert r.returncode == 0, r.stderr[-2000:]
    last = json.loads(r.stdout.strip().splitlines()[-1])
    assert last["bench"] == "explore" and last["mode"] == "fast"
    cell = last["worlds"]["env4"]["frontier"]
    assert cell["n"] == 1 and cell["failures"] == 1  # 5 s cannot reach 93 %
    assert "| env4 | frontier | 1 | 1 |" in r.stdout
    assert "[1/1] frontier env4 seed 0" in r.stderr
    run_dir = out / "frontier" / "env4-0"
    metrics = run_dir / "metrics.json"
    assert json.loads(metrics.read_text())["mode"] == "fast"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["args"]["max_time_s"] == 5.0 and summary["args"]["seeds"] == [0]
    assert summary["runs"][0]["resumed"] is False
    assert summary["args"]["ray_threads"] == 1  # benchmark default unless the user sets it
    results = (out / "results.md").read_text()
    assert "| env4 | frontier |" in results
    # the failed run is listed with its completeness in both frames
    got = json.loads(metrics.read_text())
    assert 0.0 < got["stop_completeness_aligned"] < 0.93
    assert abs(got["map_turn_deg"]) < 5.0  # 5 s of fast mode cannot turn a map far
    row = summary["runs"][0]
    assert row["stop_completeness_aligned"] == got["stop_completeness_aligned"]
    assert "Runs short of 93 %" in results
    assert f"| env4 | frontier | 0 | {100 * got['stop_completeness']:.1f} % |" in results
    mtime = metrics.stat().st_mtime_ns
    again = bench(out, *args, "--max-time", "5")
    assert again.returncode == 0, again.stderr[-2000:]
    assert metrics.stat().st_mtime_ns == mtime  # read, not run again
    assert json.loads((out / "summary.json").read_text())["runs"][0]["resumed"] is True
    assert "(resumed)" in again.stderr
    assert json.loads(again.stdout.strip().splitlines()[-1]) == last


def test_two_methods_write_the_paired_table_and_figure(tmp_path):
    out = tmp_path / "bench"
    args = ("--worlds", "env4", "--seeds", "0", "--mode", "fast", "--max-time", "5")
    r = bench(out, *args, "--methods", "frontier,boundary-gain")
    assert r.returncode == 0, r.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    cell = summary["paired"]["env4"]["boundary-gain"]
    assert cell["seeds"] == [] and cell["length_ratio_mean"] is None  # 5 s: neither at 93 %
    assert "| env4 | boundary-gain | 0 | — | — |" in (out / "results.md").read_text()
    assert (out / "ratios.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "reach.png").read_bytes()[:4] == b"\x89PNG"
    early = summary["reach"]["env4"]["frontier"]["0.25"]
    run = next(r for r in summary["runs"] if r["method"] == "frontier")
    first = next(x for x in run["reach"] if x[0] == 0.05)
    assert first[1] is not None and 0 < first[1] <= 5.0  # 5 % within the 5 s it ran
    assert early["n"] == (1 if run["stop_completeness"] >= 0.25 else 0)
    assert "Path length and robot time to each completeness" in (out / "results.md").read_text()
    # how the run drove (eval/drive_stats.py): never at 93 %, so its whole path, on its legs
    drive = summary["drive"]["env4"]["frontier"]
    assert drive["n"] == 1 and drive["legs_arrived"] >= 1
    on_legs = sum(drive[f"driven_m_{o}"] for o in (*DRIVE_OUTCOMES, "other"))
    assert on_legs + drive["between_m"] == pytest.approx(run["stop_length_m"], abs=0.05)
    assert "How the path to 93 % was driven" in (out / "results.md").read_text()
    one = tmp_path / "one"
    assert bench(one, *args, "--methods", "frontier").returncode == 0
    assert not (one / "ratios.png").exists()  # nothing to compare with one method


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--worlds", "env2,env9"], "env1, env2, env3, env4"),
        (["--methods", "frontier,nope"], "frontier"),
        (["--workers", "0"], "--workers"),
        (["--stop-at", "0.5"], "--stop-at"),
    ],
)
def test_bad_input_is_one_line(tmp_path, args, needle):
    r = bench(tmp_path / "o", *args)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("maslam: error")]
    assert len(err) == 1 and needle in err[0], r.stderr
    assert not (tmp_path / "o").exists()
