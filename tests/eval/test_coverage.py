import numpy as np
import pytest

from maslam.eval.coverage import CoverageLog, CoverageScorer
from maslam.eval.errors import EvalError
from maslam.slam.grid import OccupancyGrid


def world():
    d = np.full((20, 40), 100, np.int8)
    d[1:-1, 1:-1] = 0
    truth = OccupancyGrid(d, 0.1, np.array([2.0, 1.0, 0.0]))
    return truth, d == 0


def test_coverage_counts_known_explorable_cells_in_slam_frame():
    truth, mask = world()
    start = np.array([3.0, 2.0, np.pi / 2])  # SLAM frame = this pose in the world
    sc = CoverageScorer(truth, mask, start)
    assert sc.area_m2 == pytest.approx(18 * 38 * 0.01)
    # A SLAM grid that knows everything within its extent, in the SLAM frame.
    slam = OccupancyGrid(np.zeros((100, 100), np.int8), 0.1, np.array([-5.0, -5.0, 0.0]))
    assert sc.coverage(slam) == pytest.approx(1.0)
    # Unknown for SLAM x < 0 (the world's y < 2 rows, robot faces +y): world rows j<10.
    slam.data[:, :50] = -1
    j_rows = np.nonzero(mask)[0]
    expected = np.mean(truth.origin[1] + (j_rows + 0.5) * 0.1 >= 2.0)
    assert sc.coverage(slam) == pytest.approx(expected, abs=0.03)
    assert 0.3 < sc.coverage(slam) < 0.7


def test_coverage_outside_grid_is_unknown():
    truth, mask = world()
    sc = CoverageScorer(truth, mask, np.zeros(3))
    tiny = OccupancyGrid(np.zeros((2, 2), np.int8), 0.1, np.array([100.0, 100.0, 0.0]))
    assert sc.coverage(tiny) == 0.0


def test_coverage_log_thresholds():
    log = CoverageLog()
    for t, c in [(0, 0.1), (10, 0.5), (20, 0.8), (30, 0.95)]:
        log.add(t, t * 0.4, c)
    assert log.first_reaching(0.75) == (20.0, 8.0)
    assert log.first_reaching(0.93) == (30.0, 12.0)
    assert log.first_reaching(0.99) == (None, None)
    with pytest.raises(EvalError):
        log.add(5, 1, 0.99)
