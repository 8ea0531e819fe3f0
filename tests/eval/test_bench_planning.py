"""``maslam bench planning`` on a saved map (a run's map.yaml)."""

from __future__ import annotations

import numpy as np
import pytest

from maslam.eval.bench_planning import run_bench
from maslam.eval.errors import EvalError
from maslam.slam.grid import OccupancyGrid


def _two_rooms(path):
    """Two 4 m x 4 m rooms joined by a 1 m door, and a small closed box on the side
    (a second, smaller free component)."""
    d = np.zeros((50, 100), dtype=np.int8)
    d[[0, 40, -1], :] = 100
    d[:, [0, 40, 80, -1]] = 100
    d[15:25, 40] = 0  # the door
    d[40:, :] = 100
    d[42:48, 85:95] = 0  # a pocket behind the walls
    return OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0])).save(path / "map.yaml")


def test_bench_planning_runs_on_a_saved_map(tmp_path) -> None:
    yaml_path = _two_rooms(tmp_path)
    rows, summary = run_bench([str(yaml_path)], pairs=12, seed=0, planner="grid", min_dist_m=2.0)
    assert rows[0]["world"] == str(yaml_path) and rows[0]["pairs"] == 12
    assert summary["success_rate"] == 1.0 and summary["invalid_paths"] == 0
    # the string-pulled grid path is never longer than the 8-connected reference
    assert 0.8 < summary["grid_length_ratio_mean"] <= 1.0 + 1e-9


def test_bench_planning_says_when_a_map_has_no_free_space(tmp_path) -> None:
    d = np.full((20, 20), 100, dtype=np.int8)
    path = OccupancyGrid(d, 0.1, np.zeros(3)).save(tmp_path / "map.yaml")
    with pytest.raises(EvalError, match="no traversable cell"):
        run_bench([str(path)], pairs=2)
