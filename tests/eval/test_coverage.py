import numpy as np
import pytest

from maslam.eval.coverage import CoverageLog, CoverageScorer, aligned_coverage
from maslam.eval.errors import EvalError
from maslam.slam import pose2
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


def turned_run(turn_rad: float):
    """A run in ``world()`` whose SLAM map and trajectory are right in shape and turned by
    ``turn_rad`` about the start (the SLAM frame's origin): the map knows exactly the
    room's cells as SLAM drew them."""
    truth, mask = world()
    start = np.array([4.0, 2.0, 0.3])
    turn = np.array([0.0, 0.0, turn_rad])
    # ground truth: a loop inside the room (world frame), 0.1 s apart
    u = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    gt = np.column_stack([4.0 + 1.4 * np.cos(u), 2.0 + 0.6 * np.sin(u), u + np.pi / 2])
    times = (np.arange(len(gt)) * 100_000_000).astype(np.int64)
    est = pose2.compose(turn, pose2.compose(pose2.inverse(start), gt))  # SLAM frame, turned
    slam = OccupancyGrid(np.full((100, 100), -1, np.int8), 0.1, np.array([-5.0, -5.0, 0.0]))
    jj, ii = np.mgrid[0:100, 0:100]
    centres = slam.cell_to_world(np.column_stack([ii.ravel(), jj.ravel()]))
    # a world point p appears on the turned map at turn . start^-1 . p
    p_w = pose2.transform_points(pose2.compose(start, pose2.inverse(turn)), centres)
    ij = truth.world_to_cell(p_w)
    inside = truth.in_bounds(ij)
    known = np.zeros(len(centres), bool)
    known[inside] = mask[ij[inside, 1], ij[inside, 0]]
    slam.data.ravel()[known] = 0
    return truth, mask, slam, times, pose2.compose(start, est), gt, start


def test_aligned_coverage_scores_a_turned_map_where_its_trajectory_fits():
    truth, mask, slam, times, est_world, gt, start = turned_run(np.radians(12.0))
    anchored = CoverageScorer(truth, mask, start).coverage(slam)
    cov, fit = aligned_coverage(truth, mask, slam, times, est_world, times, gt, start)
    assert anchored < 0.9  # in the start frame the turned map misses the room's ends
    assert cov > 0.97
    assert np.degrees(fit[2]) == pytest.approx(-12.0, abs=0.1)


def test_aligned_coverage_equals_anchored_for_a_map_that_is_not_turned():
    truth, mask, slam, times, est_world, gt, start = turned_run(0.0)
    anchored = CoverageScorer(truth, mask, start).coverage(slam)
    cov, fit = aligned_coverage(truth, mask, slam, times, est_world, times, gt, start)
    assert anchored > 0.97
    assert cov == pytest.approx(anchored, abs=1e-9)
    assert np.abs(fit).max() < 1e-6


def test_aligned_coverage_needs_two_matched_times():
    truth, mask, slam, times, est_world, gt, start = turned_run(0.0)
    with pytest.raises(EvalError, match="match a ground-truth time"):
        aligned_coverage(truth, mask, slam, times[:1], est_world[:1], times, gt, start)
