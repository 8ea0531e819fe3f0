"""``maslam bench compare``: two bench folders paired run by run."""

import json
import subprocess
import sys

import pytest

from maslam.eval.bench_compare import compare_markdown, compare_runs, load_bench_runs, same_run
from maslam.eval.errors import EvalError


def _metrics(world, seed, length, time, *, reached=True, partial=False):
    return {
        "world": world,
        "method": "frontier",
        "seed": seed,
        "time_to_93_s": time if reached else None,
        "length_to_93_m": length if reached else None,
        "stop_time_s": time,
        "stop_length_m": length,
        "stop_completeness": 0.931 if reached else 0.8,
        "partial": partial,
    }


def _write(root, method, m):
    d = root / method / f"{m['world']}-{m['seed']}"
    d.mkdir(parents=True)
    (d / "metrics.json").write_text(json.dumps(m))


@pytest.fixture
def two_batches(tmp_path):
    """A: seeds 0-3 of env2 for two methods. B: the same, except ma-slam seed 1 is 10 m
    longer, seed 2 fails, seed 3 is missing and seed 4 is new."""
    a, b = tmp_path / "a", tmp_path / "b"
    for s in range(4):
        _write(a, "frontier", _metrics("env2", s, 200.0 + s, 900.0 + s))
        _write(b, "frontier", _metrics("env2", s, 200.0 + s, 900.0 + s))
        _write(a, "ma-slam", _metrics("env2", s, 190.0 + s, 800.0))
    _write(b, "ma-slam", _metrics("env2", 0, 190.0, 800.0))
    _write(b, "ma-slam", _metrics("env2", 1, 201.0, 830.0))
    _write(b, "ma-slam", _metrics("env2", 2, 192.0, 800.0, reached=False))
    _write(b, "ma-slam", _metrics("env2", 4, 194.0, 800.0))
    return a, b


def test_pairs_same_and_moved_runs(two_batches):
    a, b = two_batches
    res = compare_runs(load_bench_runs(a), load_bench_runs(b))
    fr, ms = res["cells"]["frontier"]["env2"], res["cells"]["ma-slam"]["env2"]
    assert (fr["pairs"], fr["same"], fr["d_length_m"], fr["d_time_s"]) == (4, 4, 0.0, 0.0)
    assert (ms["pairs"], ms["same"], ms["failures_a"], ms["failures_b"]) == (3, 1, 0, 1)
    # paired over seeds 0 and 1 only (seed 2 failed in B): +0 and +10 m, +0 and +30 s
    assert ms["reached_both"] == 2
    assert ms["d_length_m"] == pytest.approx(5.0) and ms["d_length_se_m"] == pytest.approx(5.0)
    assert ms["d_time_s"] == pytest.approx(15.0)
    assert (res["pairs"], res["same"], res["only_a"], res["only_b"]) == (7, 5, 1, 1)
    # the failure sorts before the 10 m move
    assert [(r["seed"], r["d_length_m"]) for r in res["moved"]] == [(2, None), (1, 10.0)]


def test_tolerance_and_missing_values():
    a = _metrics("env3", 0, 100.0, 500.0)
    b = dict(a, length_to_93_m=100.0 + 1e-3, stop_length_m=100.0 + 1e-3)
    assert not same_run(a, b)
    assert same_run(a, b, tol=1e-2)
    assert not same_run(a, _metrics("env3", 0, 100.0, 500.0, reached=False), tol=1e3)
    with pytest.raises(EvalError, match="tol"):
        compare_runs({}, {}, tol=-1.0)


def test_markdown_names_the_moved_runs(two_batches):
    a, b = two_batches
    text = compare_markdown(compare_runs(load_bench_runs(a), load_bench_runs(b)), show=1)
    assert "| ma-slam | env2 | 3 | 1 | 0 / 1 |" in text
    assert "+5.0 ± 5.0" in text
    assert "1 of 2" in text and "| ma-slam | env2 | 2 |" in text
    assert "| ma-slam | env2 | 1 |" not in text  # only the first moved run shown


def test_partial_runs_and_empty_folders(tmp_path):
    _write(tmp_path / "x", "frontier", _metrics("env2", 0, 1.0, 1.0, partial=True))
    with pytest.raises(EvalError, match="no finished runs"):
        load_bench_runs(tmp_path / "x")
    with pytest.raises(EvalError, match="neither a directory nor a file"):
        load_bench_runs(tmp_path / "nope")


def test_cli_last_line_is_json_and_errors_are_one_line(two_batches, tmp_path):
    a, b = two_batches
    cmd = [sys.executable, "-m", "maslam.eval.cli", "bench", "compare"]
    r = subprocess.run([*cmd, str(a), str(b)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    last = json.loads(r.stdout.strip().splitlines()[-1])
    assert last["bench"] == "compare" and last["moved"] == 2 and last["same"] == 5
    r = subprocess.run([*cmd, str(a), str(tmp_path / "missing")], capture_output=True, text=True)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "missing" in r.stderr


def test_summary_json_stands_in_for_the_folder(two_batches, tmp_path):
    a, b = two_batches
    runs = load_bench_runs(a)
    rows = [dict(m, dir=f"out/{k[0]}/{k[1]}-{k[2]}") for k, m in runs.items()]
    (tmp_path / "summary.json").write_text(json.dumps({"bench": "explore", "runs": rows}))
    from_file = load_bench_runs(tmp_path / "summary.json")
    assert from_file.keys() == runs.keys()
    assert compare_runs(from_file, load_bench_runs(b))["same"] == 5
    # a folder whose run folders are gone is read through its summary.json
    assert load_bench_runs(tmp_path).keys() == runs.keys()
    (tmp_path / "bad.json").write_text(json.dumps({"runs": [{"world": "env2"}]}))
    with pytest.raises(EvalError, match="without world, seed or dir"):
        load_bench_runs(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text("[1, 2]")
    with pytest.raises(EvalError, match="no 'runs' list"):
        load_bench_runs(tmp_path / "other.json")


def test_the_documented_reference_batch_loads():
    from pathlib import Path

    ref = Path(__file__).resolve().parents[2] / "docs" / "reference" / "bench_explore_issue8.json"
    if not ref.is_file():
        pytest.skip(f"{ref} not in this checkout")
    runs = load_bench_runs(ref)
    assert {(k[0], k[1]) for k in runs} == {
        (m, w) for m in ("frontier", "ma-slam") for w in ("env2", "env3", "env4")
    }
    assert sorted({k[2] for k in runs}) == list(range(30)) and len(runs) == 180
    assert all(same_run(m, m) and m["length_to_93_m"] > 0 for m in runs.values())


def test_plot_compare_writes_a_png(two_batches, tmp_path):
    from maslam.eval.bench_compare import plot_compare

    a, b = two_batches
    out = plot_compare(load_bench_runs(a), load_bench_runs(b), tmp_path / "f" / "cmp.png")
    assert out.is_file() and out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    failed = {("m", "env2", 0): _metrics("env2", 0, 1.0, 1.0, reached=False)}
    with pytest.raises(EvalError, match="nothing to plot"):
        plot_compare(failed, failed, tmp_path / "none.png")


def test_a_world_file_whose_name_is_not_its_stem_pairs_with_its_summary(tmp_path):
    # a HouseExpo plan: the benchmark labels it by the file's stem ("0a47"), its run
    # writes the world's own name ("houseexpo-0a47") into metrics.json
    folder = tmp_path / "batch"
    m = _metrics("houseexpo-0a47", 1, 70.0, 380.0)
    d = folder / "frontier" / "0a47-1"
    d.mkdir(parents=True)
    (d / "metrics.json").write_text(json.dumps(m))
    summary = tmp_path / "summary.json"
    run = {**m, "world": "0a47", "dir": str(d)}
    summary.write_text(json.dumps({"runs": [run]}))
    assert set(load_bench_runs(folder)) == {("frontier", "0a47", 1)}
    res = compare_runs(load_bench_runs(summary), load_bench_runs(folder))
    assert (res["pairs"], res["same"]) == (1, 1)
