"""Loop-closure verification: a closure that moves the estimate onto another copy of
a repetitive place is rejected when the estimate itself also fits."""

from __future__ import annotations

import numpy as np

from maslam.slam import pose2
from maslam.slam.pipeline import SlamPipeline
from maslam.slam.registration import PointMap, icp_2d, voxel_downsample

ANGLES = np.linspace(-np.pi / 2, np.pi / 2, 360)


def _corridor(period_m: float = 1.0, length_m: float = 24.0) -> np.ndarray:
    """A 1.4 m wide corridor whose north wall has door jambs every ``period_m``."""
    segs = [[0.0, 0.0, length_m, 0.0]]
    x = 0.0
    while x < length_m:
        segs += [
            [x, 1.4, x + 0.6 * period_m, 1.4],
            [x + 0.6 * period_m, 1.4, x + 0.6 * period_m, 2.0],
        ]
        segs += [
            [x + 0.6 * period_m, 2.0, x + period_m, 2.0],
            [x + period_m, 2.0, x + period_m, 1.4],
        ]
        x += period_m
    return np.asarray(segs, dtype=np.float64)


def _points(raycast, segments: np.ndarray, pose: np.ndarray) -> np.ndarray:
    r = raycast(segments, pose, ANGLES, 8.0).astype(np.float64)
    ok = np.isfinite(r)
    pts = np.column_stack([r[ok] * np.cos(ANGLES[ok]), r[ok] * np.sin(ANGLES[ok])])
    return voxel_downsample(pts, 0.05)


def _target(raycast, segments: np.ndarray, poses: list[np.ndarray]) -> PointMap:
    """A submap built like the loop-closure target: scans from ``poses`` (map frame)."""
    pts = [pose2.transform_points(p, _points(raycast, segments, p)) for p in poses]
    return PointMap(voxel_downsample(np.vstack(pts), 0.05))


def test_shifted_copy_of_a_repetitive_corridor_is_rejected(raycast_fn):
    segs = _corridor()
    truth = np.array([12.0, 0.7, 0.3])
    target = _target(
        raycast_fn,
        segs,
        [np.array([x, 0.7, a]) for x, a in ((9.0, 0.0), (12.0, 0.3), (15.0, -0.2))],
    )
    src = _points(raycast_fn, segs, truth)
    # The wide-gate search slid one jamb period along the corridor and fits just as well.
    wrong = icp_2d(src, target, truth + np.array([1.0, 0.0, 0.0]), max_correspondence_m=0.5)
    assert abs(wrong.pose[0] - truth[0] - 1.0) < 0.05  # it really is another good copy
    p = SlamPipeline()
    assert wrong.inlier_ratio >= p.loop_min_inlier and wrong.rmse <= p.loop_max_rmse
    # The graph's estimate (the truth here) also fits: two good fits -> reject.
    assert not p._consistent_with_guess(src, target, wrong, truth)
    assert p.stats["loop_closures_inconsistent"] == 1


def test_a_genuine_correction_in_a_distinct_place_is_kept(raycast_fn, office):
    segs = office
    truth = np.array([1.5, 0.5, 0.2])
    target = _target(
        raycast_fn, segs, [np.array([1.0, 0.3, 0.1]), truth, np.array([2.5, 0.0, -0.1])]
    )
    src = _points(raycast_fn, segs, truth)
    drifted = pose2.compose(truth, np.array([0.35, -0.2, 0.06]))  # the graph's stale estimate
    res = icp_2d(src, target, drifted, max_correspondence_m=2.0, max_iterations=50)
    assert np.hypot(*(res.pose[:2] - truth[:2])) < 0.02  # the closure finds the truth
    p = SlamPipeline()
    assert p._consistent_with_guess(src, target, res, drifted)
    assert p.stats["loop_closures_inconsistent"] == 0
