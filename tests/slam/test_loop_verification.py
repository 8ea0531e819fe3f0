"""Loop-closure verification: a closure that moves the estimate onto another copy of
a repetitive place is rejected when the estimate itself also fits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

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


# A loop candidate recorded in the simulator (fast mode, frontier explorer, generated
# corridor office 2817, seed 1): the keyframe's 180-degree scan, the candidate's submap
# (its +-15 keyframes, in the candidate's frame), the graph's guess of the relative pose
# (0.005 m from the truth), the true relative pose, the travel from the candidate
# keyframe to this one (12.2 m) and the search radius then (3.2 m). The robot stands
# just north of the candidate's room, facing a wall 0.9 m ahead that the submap never
# saw; the wide-gate loop ICP lays that wall on the room's own north wall 1.5 m south,
# where the long side walls fit too.
WRONG_CLOSURE = Path(__file__).parent / "data" / "wrong_closure_corridor_office.npz"


def _recorded_closure() -> dict[str, np.ndarray]:
    with np.load(WRONG_CLOSURE) as z:
        return {k: z[k] for k in z.files}


def test_a_closure_one_room_over_passes_the_geometric_checks_but_not_the_drift_limit():
    z = _recorded_closure()
    target = PointMap(z["submap"])
    between, radius = float(z["path_between_m"]), float(z["search_radius_m"])
    off = SlamPipeline(loop_max_correction_m=None)
    ok, res = off._verify_loop(z["scan"], target, z["guess"], radius, between)
    # Without the limit the closure is accepted, 1.5 m from the truth: fit, degeneracy,
    # ambiguity and consistency checks all pass (the truth itself does not fit the
    # submap, so the consistency re-check sees no second fit).
    assert ok
    assert np.hypot(*(res.pose[:2] - z["truth"][:2])) > 1.2
    assert res.inlier_ratio >= off.loop_min_inlier and res.rmse <= off.loop_max_rmse
    p = SlamPipeline()
    ok, res = p._verify_loop(z["scan"], target, z["guess"], radius, between)
    assert not ok
    assert p.stats["loop_closures_implausible"] == 1
    # The graph's guess was right: the true correction is far inside the limit.
    true_shift = np.hypot(*pose2.between(z["guess"], z["truth"])[:2])
    assert true_shift < 0.1 * p.loop_correction_limit(between)
    # The same closure between keyframes 60 m of path apart would be plausible drift.
    ok, _ = SlamPipeline()._verify_loop(z["scan"], target, z["guess"], radius, 60.0)
    assert ok


def test_the_correction_limit_grows_with_the_path_between_the_keyframes():
    p = SlamPipeline(loop_max_correction_m=0.5, loop_max_correction_per_m=0.02)
    assert p.loop_correction_limit(10.0) == pytest.approx(0.7)
    assert p.loop_correction_limit(50.0) == pytest.approx(1.5)
    # Intel lab: the first closure corrects 0.87 m of front-end drift; its candidate
    # keyframe is about 67 m of path back.
    assert p.loop_correction_limit(67.0) > 0.87
    assert SlamPipeline(loop_max_correction_m=None).loop_correction_limit(10.0) == float("inf")
