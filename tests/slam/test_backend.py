import numpy as np
import pytest

from maslam.slam import pose2
from maslam.slam.backend import PoseGraph, optimize_g2o, read_g2o
from maslam.slam.errors import SlamError


def _square_graph(robust_outlier: bool):
    """4 x 4 m square of 16 poses, odometry with a yaw bias, one loop closure."""
    truth = []
    for side in range(4):
        for k in range(4):
            base = [(0, 0), (4, 0), (4, 4), (0, 4)][side]
            d = [(1, 0), (0, 1), (-1, 0), (0, -1)][side]
            truth.append([base[0] + d[0] * k, base[1] + d[1] * k, side * np.pi / 2])
    truth = np.array(truth)
    g = PoseGraph(robust_kernel="cauchy")
    info = np.diag([100.0, 100.0, 400.0])
    est = truth[0].copy()
    g.add_pose(0, est)
    g.add_prior(0, truth[0], np.diag([1e6] * 3))
    for i in range(1, len(truth)):
        m = pose2.between(truth[i - 1], truth[i]) + np.array([0.0, 0.0, 0.01])
        est = pose2.compose(est, m)
        g.add_pose(i, est)
        g.add_between(i - 1, i, m, info)
    g.optimize()
    before = g.estimates().copy()
    loop = pose2.between(truth[15], truth[0])
    g.add_between(15, 0, loop, np.diag([100.0, 100.0, 1e3]), robust=True)
    if robust_outlier:
        g.add_between(12, 2, np.array([3.0, -2.0, 1.0]), np.diag([1e3, 1e3, 1e4]), robust=True)
    g.optimize(extra_iterations=10)
    return truth, before, g


@pytest.mark.parametrize("outlier", [False, True])
def test_loop_closure_reduces_error_even_with_an_outlier(outlier):
    truth, before, g = _square_graph(outlier)
    after = g.estimates()
    e0 = np.hypot(*(before[:, :2] - truth[:, :2]).T).max()
    e1 = np.hypot(*(after[:, :2] - truth[:, :2]).T).max()
    assert e0 > 0.3
    assert e1 < 0.35 * e0
    cov = g.marginal_covariance(8)
    assert cov.shape == (3, 3) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_g2o_round_trip(tmp_path):
    _truth, _, g = _square_graph(False)
    path = g.write_g2o(tmp_path / "g.g2o")
    edges, poses = read_g2o(path)
    assert len(poses) == 16
    assert len(edges) == 16  # 15 sequential + 1 loop (the prior is not an edge)
    assert np.allclose(poses[8], g.estimate(8), atol=1e-6)
    opt, e0, e1 = optimize_g2o(path)
    assert opt.shape == (16, 3) and e1 <= e0


def test_bad_kernel_and_missing_file(tmp_path):
    g = PoseGraph(robust_kernel="nope")
    g.add_pose(0, np.zeros(3))
    g.add_pose(1, np.ones(3))
    with pytest.raises(SlamError, match="robust kernel"):
        g.add_between(0, 1, np.ones(3), np.eye(3), robust=True)
    with pytest.raises(SlamError, match="not found"):
        read_g2o(tmp_path / "missing.g2o")
    with pytest.raises(SlamError, match="already"):
        g.add_pose(0, np.zeros(3))


def _chain(g: PoseGraph, truth: np.ndarray, rng: np.random.Generator) -> None:
    g.add_pose(0, truth[0])
    g.add_prior(0, truth[0], np.diag([1e6] * 3))
    g.optimize()
    for i in range(1, len(truth)):
        m = pose2.between(truth[i - 1], truth[i]) + rng.normal(0.0, 0.02, 3)
        g.add_pose(i, pose2.compose(g.estimates()[-1], m))
        g.add_between(i - 1, i, m, np.diag([100.0, 100.0, 400.0]))
        g.optimize()


def test_partial_estimates_match_full_ones_in_the_tail_and_after_a_loop():
    truth, _, _ = _square_graph(False)
    full = PoseGraph()
    part = PoseGraph(tail_keys=4, full_every=50)
    _chain(full, truth, np.random.default_rng(3))
    _chain(part, truth, np.random.default_rng(3))
    assert part.partial_estimates > 0 and full.partial_estimates == 0
    a, b = full.estimates(), part.estimates()
    assert a.shape == b.shape == (16, 3)
    assert np.allclose(a[-4:], b[-4:], atol=1e-9)
    loop = pose2.between(truth[15], truth[0])
    for g in (full, part):
        g.add_between(15, 0, loop, np.diag([100.0, 100.0, 1e3]), robust=True)
        g.optimize()
    assert np.allclose(full.estimates(), part.estimates(), atol=1e-9)
    assert np.allclose(part.estimate(7), part.estimates()[7])


def _lazy_loop_graph(lazy: bool) -> PoseGraph:
    """A drifting chain of 1 m steps (measured 1.02 m) closed by a loop at key 12."""
    g = PoseGraph(tail_keys=3, full_every=100, lazy_loops=lazy)
    info = np.diag([1e4, 1e4, 1e4])
    g.add_pose(0, np.zeros(3))
    g.add_prior(0, np.zeros(3), info * 100)
    g.optimize()
    for k in range(1, 12):
        g.add_pose(k, np.array([1.02 * k, 0.0, 0.0]))
        g.add_between(k - 1, k, np.array([1.02, 0.0, 0.0]), info)
        g.optimize()
    g.add_pose(12, np.array([1.02 * 12, 0.0, 0.0]))
    g.add_between(11, 12, np.array([1.02, 0.0, 0.0]), info)
    g.add_between(0, 12, np.array([12.0, 0.0, 0.0]), info, robust=True)  # the loop
    g.optimize()
    return g


def test_current_estimates_are_fresh_and_change_nothing():
    """The output read-back gives every pose as a full read would, and leaves the stale
    cache, its flag and the read schedule as they were (looking changes no later step)."""
    eager, lazy = _lazy_loop_graph(False), _lazy_loop_graph(True)
    stale = lazy.estimates(stale_ok=True)
    full_reads = lazy.full_estimates
    now = lazy.current_estimates()
    np.testing.assert_allclose(now, eager.estimates(), atol=1e-9)
    assert np.abs(stale[5, 0] - now[5, 0]) > 1e-3  # it did read the moved older poses
    assert lazy.stale and lazy.full_estimates == full_reads
    np.testing.assert_array_equal(lazy.estimates(stale_ok=True), stale)
    # each call hands out its own copy (a caller may write to it), equal until the
    # next update
    again = lazy.current_estimates()
    again[:] = 0.0
    np.testing.assert_array_equal(lazy.current_estimates(), now)
    lazy.add_pose(13, np.array([13.0, 0.0, 0.0]))
    lazy.add_between(12, 13, np.array([1.0, 0.0, 0.0]), np.diag([1e4, 1e4, 1e4]))
    lazy.optimize()
    assert lazy.current_estimates().shape == (14, 3)


def test_lazy_loop_reads_are_stale_until_asked_for():
    eager, lazy = _lazy_loop_graph(False), _lazy_loop_graph(True)
    assert not eager.stale and lazy.stale
    stale = lazy.estimates(stale_ok=True)
    fresh = lazy.estimates()
    assert not lazy.stale
    np.testing.assert_allclose(fresh, eager.estimates(), atol=1e-9)
    # the newest (tail) poses were fresh already, the older ones moved with the loop
    np.testing.assert_allclose(stale[-3:], fresh[-3:], atol=1e-9)
    assert np.abs(stale[5, 0] - fresh[5, 0]) > 1e-3


def test_current_estimates_follow_insertion_order_for_unordered_keys():
    """Keys added out of order (5, 3, 9) come back in insertion order, as estimates()
    gives them, with a pose not yet optimised at its initial value."""
    g = PoseGraph()
    for k in (5, 3, 9):
        g.add_pose(k, np.array([float(k), 0.0, 0.0]))
    g.add_prior(5, np.array([5.0, 0.0, 0.0]), np.eye(3) * 100)
    g.add_between(5, 3, np.array([-2.1, 0.0, 0.0]), np.eye(3) * 100)
    g.add_between(3, 9, np.array([6.0, 0.0, 0.0]), np.eye(3) * 100)
    g.optimize()
    np.testing.assert_allclose(g.current_estimates(), g.estimates(), atol=1e-12)
    assert g.current_estimates()[1, 0] < 3.0  # key 3 moved with its factor
    g.add_pose(7, np.array([7.0, 1.0, 0.0]))  # buffered, not optimised yet
    np.testing.assert_array_equal(g.current_estimates()[3], [7.0, 1.0, 0.0])
