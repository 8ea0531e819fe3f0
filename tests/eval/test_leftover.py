"""What a run left behind: the clairvoyant rest at completeness levels (eval.leftover_at)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from maslam.eval.bench_explore import leftover_markdown, leftover_table
from maslam.eval.coverage import CoverageLog, CoverageScorer
from maslam.eval.errors import EvalError
from maslam.eval.leftover import LeftoverProbe, leftover_metrics
from maslam.sim.generator import generate_office
from maslam.sim.worlds import save_world
from maslam.slam.grid import OccupancyGrid


@pytest.fixture(scope="module")
def office():
    return generate_office(1, target_area_m2=40, flavour="rooms")


def _known_west_of(world, x_m):
    """The truth with every cell east of ``x_m`` unknown (a SLAM map in the world frame)."""
    g = world.grid
    data = g.data.copy()
    ii = np.arange(g.data.shape[1])
    x = g.origin[0] + (ii + 0.5) * g.resolution
    data[:, x > x_m] = -1
    return OccupancyGrid(data, g.resolution, g.origin)


def test_a_level_is_planned_once_when_first_reached(office):
    scorer = CoverageScorer(office.grid, office.explorable_mask, np.zeros(3))
    probe = LeftoverProbe(office, [0.75, 0.5], coverage=0.93)
    assert probe.levels == (0.5, 0.75) and probe.pending
    start = np.asarray(office.start[:2], dtype=np.float64)
    cells = office.grid.cell_to_world(np.argwhere(office.explorable_mask)[:, ::-1])
    half = _known_west_of(office, float(np.median(cells[:, 0])))
    cov = scorer.coverage(half)
    assert 0.3 < cov < 0.75
    probe.sample(0.3, scorer, half, start, 10.0, 5.0)  # below every level: nothing
    assert probe.rows == []
    probe.sample(cov, scorer, half, start, 20.0, 8.0)
    assert [r["level"] for r in probe.rows] == [0.5]
    rest_half = probe.rows[0]["rest_route_m"]
    assert rest_half > 0 and probe.rows[0]["rest_sees"] >= 0.93
    assert probe.rows[0]["length_m"] == 8.0 and probe.rows[0]["planned_to"] == 0.93
    probe.sample(cov, scorer, half, start, 21.0, 9.0)  # 50 % is done, 75 % not reached
    assert len(probe.rows) == 1
    # more of the map known: the next level, planned from that map
    more = _known_west_of(office, float(np.quantile(cells[:, 0], 0.9)))
    probe.sample(0.8, scorer, more, start, 30.0, 12.0)
    assert [r["level"] for r in probe.rows] == [0.5, 0.75] and not probe.pending
    assert probe.rows[1]["completeness"] == 0.8 and probe.rows[1]["time_s"] == 30.0
    assert probe.rows[1]["rest_route_m"] != rest_half
    probe.sample(0.9, scorer, more, start, 40.0, 15.0)
    assert len(probe.rows) == 2


def test_levels_reached_at_once_share_one_plan_and_a_known_map_leaves_nothing(office):
    scorer = CoverageScorer(office.grid, office.explorable_mask, np.zeros(3))
    probe = LeftoverProbe(office, [0.5, 0.75])
    truth = OccupancyGrid(office.grid.data.copy(), office.grid.resolution, office.grid.origin)
    assert scorer.known_mask(truth).all()
    probe.sample(scorer.coverage(truth), scorer, truth, np.asarray(office.start[:2]), 5.0, 1.0)
    assert [r["level"] for r in probe.rows] == [0.5, 0.75]
    assert probe.rows[0]["rest_route_m"] == probe.rows[1]["rest_route_m"] == 0.0


def test_bad_levels_raise(office):
    with pytest.raises(EvalError, match="at least one"):
        LeftoverProbe(office, [])
    with pytest.raises(EvalError, match=r"must lie in \(0, 0.93\)"):
        LeftoverProbe(office, [0.5, 0.95])
    with pytest.raises(EvalError, match="coverage"):
        LeftoverProbe(office, [0.5], coverage=1.0)


def test_the_driven_rest_is_read_off_the_coverage_log():
    log_ = CoverageLog()
    for t, length, c in [(0, 0, 0.1), (10, 20, 0.5), (20, 45, 0.8), (30, 70, 0.93)]:
        log_.add(t, length, c)
    rows = [{"level": 0.5, "length_m": 20.0, "rest_route_m": 30.0, "planned_to": 0.93}]
    out = leftover_metrics(rows, log_)
    assert out[0]["driven_rest_m"] == pytest.approx(50.0)
    assert "driven_rest_m" not in rows[0]  # a copy
    rows[0]["planned_to"] = 0.95  # never reached
    assert leftover_metrics(rows, log_)[0]["driven_rest_m"] is None


def test_the_bench_table_pools_runs_per_level():
    def run(method, seed, length, rest, driven):
        row = {"level": 0.75, "length_m": length, "rest_route_m": rest, "driven_rest_m": driven}
        return {"world": "w", "method": method, "seed": seed, "leftover": [row]}

    runs = [
        run("a", 0, 100.0, 40.0, 60.0),
        run("a", 1, 110.0, 60.0, 90.0),
        run("b", 0, 90.0, 50.0, None),
        {"world": "w", "method": "c", "seed": 0},  # not probed
    ]
    t = leftover_table(runs)
    a = t["w"]["a"]["0.75"]
    assert a["n"] == 2 and a["length_m_mean"] == pytest.approx(105.0)
    assert a["rest_route_m_mean"] == pytest.approx(50.0)
    assert a["driven_rest_m_mean"] == pytest.approx(75.0)
    assert a["driven_over_planned"] == pytest.approx(150.0 / 100.0)
    b = t["w"]["b"]["0.75"]
    assert b["driven_rest_m_mean"] is None and b["driven_over_planned"] is None
    assert "c" not in t["w"]
    md = leftover_markdown(t)
    assert "| w | a | 75 % | 2 | 105.0 m | 50.0 m | 75.0 m | 1.50 |" in md
    assert "| w | b | 75 % | 1 | 90.0 m | 50.0 m | - m | - |" in md
    assert leftover_table([{"world": "w", "method": "a", "seed": 0}]) == {}
    assert leftover_markdown({}) == ""


@pytest.mark.slow
def test_a_probed_run_is_the_same_run_with_its_leftover_recorded(tmp_path):
    world = tmp_path / "small.yaml"
    save_world(generate_office(3, target_area_m2=60, flavour="rooms"), world)

    def explore(out, **env):
        cmd = [sys.executable, "-m", "maslam.eval.cli", "explore", "--world", str(world)]
        cmd += ["--mode", "fast", "--out", str(out), "--max-time", "600", "--stop-at", "0.93"]
        r = subprocess.run(
            cmd, capture_output=True, text=True, timeout=300, env={**os.environ, **env}
        )
        assert r.returncode == 0, r.stderr[-2000:]
        return json.loads((out / "metrics.json").read_text())

    plain = explore(tmp_path / "plain")
    probed = explore(tmp_path / "probed", MASLAM__EVAL__LEFTOVER_AT="[0.5, 0.75]")
    assert "leftover" not in plain
    assert probed["length_to_93_m"] == plain["length_to_93_m"]
    rows = probed["leftover"]
    assert [r["level"] for r in rows] == [0.5, 0.75]
    assert rows[0]["length_m"] <= rows[1]["length_m"] <= probed["length_to_93_m"]
    for r in rows:
        assert r["completeness"] >= r["level"] and r["rest_route_m"] >= 0
        assert r["driven_rest_m"] == pytest.approx(probed["length_to_93_m"] - r["length_m"])
