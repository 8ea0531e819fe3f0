"""``maslam bench structure`` helpers: the shipped SLAM map, early-stopping sweeps, the
backend choice and the JSON keys (numpy backend and tiny grids keep it fast)."""

import json

import numpy as np
import pytest

from maslam.eval import bench_structure as bs
from maslam.structure import StructuredMap, StructureParams, direct_boundary_sets
from maslam.structure.errors import StructureError


def test_shipped_slam_map_loads_with_pose_in_known_free_space():
    grid, pose = bs.load_520()
    assert grid.resolution == pytest.approx(0.1)
    i, j = grid.world_to_cell(pose[:2])[0]
    assert grid.in_bounds([[i, j]])[0]
    assert grid.free_mask()[j, i]
    known_m2 = np.count_nonzero(grid.data >= 0) * grid.resolution**2
    assert 400.0 < known_m2 < 650.0  # env1: a ~520 m^2 building
    # a real SLAM map at the exploration's stop still has frontier cells (unlike a sweep)
    assert len(direct_boundary_sets(grid).candidates) > 0
    StructuredMap.from_grid(grid, pose)  # valid input for the structured map


def test_sweep_stops_once_every_fraction_has_its_snapshot():
    grid, start = bs.synthetic_office()
    kw = dict(spacing_m=3.0, beams=90)
    full, _ = bs.explore_snapshots(grid, start, [0.3], **kw)
    early, _ = bs.explore_snapshots(grid, start, [0.3], stop_at_last_fraction=True, **kw)
    assert len(full) == 2 and len(early) == 1
    assert early[0][0] == pytest.approx(full[0][0])
    assert np.array_equal(early[0][1].data, full[0][1].data)
    assert np.count_nonzero(full[-1][1].data >= 0) > np.count_nonzero(early[0][1].data >= 0)
    assert len(direct_boundary_sets(early[0][1]).candidates) > 0  # a partial state: frontier


def test_compare_reports_both_methods_with_the_given_backend():
    grid, start = bs.synthetic_office()
    (snap,), _ = bs.explore_snapshots(
        grid, start, [0.3], spacing_m=3.0, beams=90, stop_at_last_fraction=True
    )
    r = bs.compare(snap[1], snap[2], StructureParams(meanshift_backend="numpy"), repeats=1)
    assert r["ratio"] == pytest.approx(r["direct_ms"] / r["structured_ms"])
    for m in ("structured", "direct"):
        assert r[f"{m}_candidates"] >= r[f"{m}_feasible"] >= r[f"{m}_L"] >= 0
    assert r["direct_candidates"] > r["structured_candidates"] > 0


def test_unknown_backend_is_one_clear_error():
    with pytest.raises(StructureError, match="--backend"):
        bs._params("torch")


def test_run_bench_json_keys_and_plot(tmp_path, monkeypatch):
    monkeypatch.setattr(bs, "load_curve_world", lambda: (*bs.synthetic_office(), "office"))
    real = bs.explore_snapshots
    monkeypatch.setattr(
        bs,
        "explore_snapshots",
        lambda gt, start, fr, **kw: real(gt, start, [0.3, 0.6], spacing_m=3.0, beams=90),
    )
    out = bs.run_bench(1, tmp_path / "t.png", None, backend="numpy", other_repeats=0)
    json.dumps(out)  # one JSON object
    assert out["backend"] == "numpy" and out["map_curve"] == "office" and out["threads"] == 1
    for k in ("structured_ms_median_520", "direct_ms_median_520", "ratio_520"):
        assert out[k] > 0
    assert out["ratio_kth"] is None and out["structured_ms_median_kth"] is None
    assert out["ratio_520_sklearn"] is None  # the other backend was skipped
    assert out["ratio_520"] == pytest.approx(
        out["direct_ms_median_520"] / out["structured_ms_median_520"], rel=0.02, abs=0.01
    )
    assert (tmp_path / "t.png").stat().st_size > 10_000


def test_plot_draws_the_other_backend_and_the_acceptance_map(tmp_path):
    rows = [
        {"fraction": f, "structured_ms": 1.0 + f, "direct_ms": 5.0 + f} for f in (0.1, 0.5, 1.0)
    ]
    p = bs.plot_timing(
        rows,
        "t",
        tmp_path / "p.png",
        other_rows=rows,
        other_backend="numpy",
        acceptance={"sklearn": rows[-1], "numpy": rows[0]},
    )
    assert p.is_file() and p.stat().st_size > 10_000
