"""Free-space consistency of a loop closure: a scan laid on the wrong copy of a
repetitive place fits walls, but its walls stand where the submap saw empty space."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from maslam.slam import pose2
from maslam.slam.config import SlamConfig
from maslam.slam.errors import MaslamError, SlamError
from maslam.slam.freespace import free_space_conflict
from maslam.slam.pipeline import SlamPipeline
from maslam.slam.registration import PointMap, voxel_downsample

ANGLES = np.linspace(-np.pi / 2, np.pi / 2, 360)


def _two_rooms() -> np.ndarray:
    """Two 4 m x 4 m rooms side by side (x 0-4 and 4-8), a 1 m door in the shared wall."""
    return np.asarray(
        [
            [0, 0, 8, 0],
            [0, 4, 8, 4],
            [0, 0, 0, 4],
            [8, 0, 8, 4],
            [4, 0, 4, 1.5],
            [4, 2.5, 4, 4],
        ],
        dtype=np.float64,
    )


def _scan(raycast, segs: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """End points (sensor frame) of a 180-degree scan from ``pose``."""
    r = raycast(segs, pose, ANGLES, 8.0).astype(np.float64)
    ok = np.isfinite(r)
    return np.column_stack([r[ok] * np.cos(ANGLES[ok]), r[ok] * np.sin(ANGLES[ok])])


def _submap(raycast, segs: np.ndarray, poses: list[np.ndarray]):
    origins = np.array([p[:2] for p in poses])
    clouds = [pose2.transform_points(p, _scan(raycast, segs, p)) for p in poses]
    return origins, clouds


def test_a_scan_at_its_true_pose_has_no_conflict_and_one_room_over_has_many(raycast_fn):
    segs = _two_rooms()
    # the submap: the west room, seen from eight poses inside it, facing east and west
    # (a cell is free only where the beams of three of its scans passed)
    poses = [np.array([x, y, a]) for x in (1.0, 3.0) for y in (1.0, 3.0) for a in (0.0, np.pi)]
    origins, clouds = _submap(raycast_fn, segs, poses)
    truth = np.array([1.5, 2.2, 0.4])
    scan = _scan(raycast_fn, segs, truth)
    right = free_space_conflict(scan, truth, origins, clouds)
    assert right.points == len(scan) > 300
    assert right.in_free < 0.01
    # the scan faces east: laid 1.5 m west, its east wall stands in the middle of the
    # room the submap saw empty
    west = free_space_conflict(scan, truth - np.array([1.5, 0.0, 0.0]), origins, clouds)
    assert west.in_free > 0.15
    # a small error is not a conflict: cells near the submap's points never count
    nudged = free_space_conflict(scan, truth + np.array([0.05, -0.05, 0.01]), origins, clouds)
    assert nudged.in_free < 0.01


def test_free_space_needs_several_submap_scans_to_agree(raycast_fn):
    segs = _two_rooms()
    west = [np.array([1.0, y, np.pi]) for y in (1.5, 2.0, 2.5)]
    origins, clouds = _submap(raycast_fn, segs, west)  # three scans facing west
    scan = _scan(raycast_fn, segs, np.array([1.0, 2.0, 0.0]))  # the east half, unseen
    # laid 0.6 m west, the scan's east walls land where the submap never looked
    shifted = free_space_conflict(scan, np.array([0.4, 2.0, 0.0]), origins, clouds)
    assert shifted.in_free < 0.05
    # turned round at x = 3.5, its wall 3 m ahead lands at x = 0.5, which they saw empty
    turned = free_space_conflict(scan, np.array([3.5, 2.0, np.pi]), origins, clouds)
    assert turned.in_free > 0.15
    # ... but only if enough of them agree: one scan's view (a person walking by) is not
    assert (
        free_space_conflict(scan, np.array([3.5, 2.0, np.pi]), origins, clouds, min_views=4).in_free
        == 0.0
    )
    one = free_space_conflict(scan, np.array([3.5, 2.0, np.pi]), origins[:1], clouds[:1])
    assert one.in_free == 0.0


def test_bad_arguments_are_clear_errors():
    with pytest.raises(SlamError, match="2 submap origins for 1 clouds"):
        free_space_conflict(np.zeros((3, 2)), np.zeros(3), np.zeros((2, 2)), [np.ones((4, 2))])
    with pytest.raises(SlamError, match="must be > 0"):
        free_space_conflict(
            np.ones((3, 2)), np.zeros(3), np.zeros((1, 2)), [np.ones((4, 2))], cell_m=0.0
        )
    with pytest.raises(SlamError, match="min_views >= 1"):
        free_space_conflict(
            np.ones((3, 2)), np.zeros(3), np.zeros((1, 2)), [np.ones((4, 2))], min_views=0
        )
    empty = free_space_conflict(np.zeros((0, 2)), np.zeros(3), np.zeros((1, 2)), [np.ones((4, 2))])
    assert empty.in_free == 0.0 and empty.points == 0
    with pytest.raises(MaslamError, match="loop_free_space_max"):
        SlamPipeline(loop_free_space_max=1.5)
    with pytest.raises(ValueError):
        SlamConfig(loop_free_space_max=0.0)


# A wrong closure recorded on session 44's corridor bed: generated office c41023, ma-slam,
# seed 0, physics, replayed from its ros1 recording. Keyframe 536 (at 319 s) against
# candidate keyframe 218 (120 s, 54 m of path back): the keyframe's scan (sensor frame),
# the sensor positions and end points of the candidate's +-15 keyframes (the candidate's
# frame), the graph's guess (0.28 m off) and the true relative pose. The loop ICP lays
# the scan 1.6 m from the truth on a parallel stretch of wall; the fit passes every
# geometric check, and without the free-space check a second closure confirmed it,
# which bent the map.
BED_CLOSURE = Path(__file__).parent / "data" / "wrong_closure_corridor_bed_c41023.npz"


def _bed_closure():
    with np.load(BED_CLOSURE) as z:
        d = {k: z[k].astype(np.float64) for k in z.files}
    sizes = d.pop("cloud_sizes").astype(np.int64)
    d["clouds"] = np.split(d["clouds"], np.cumsum(sizes)[:-1])
    d["target"] = PointMap(voxel_downsample(np.vstack(d["clouds"]), 0.05))
    return d


def test_a_recorded_closure_one_room_over_fails_only_the_free_space_check():
    z = _bed_closure()
    between, radius = float(z["path_between_m"]), float(z["search_radius_m"])
    submap = (z["origins"], z["clouds"])
    off = SlamPipeline(loop_free_space_max=None)  # the check off
    ok, res = off._verify_loop(z["scan"], z["target"], z["guess"], radius, between, submap=submap)
    assert ok, "every other check passes this wrong closure"
    assert np.hypot(*(res.pose[:2] - z["truth"][:2])) > 1.2
    wrong = free_space_conflict(z["scan"], res.pose, *submap)
    right = free_space_conflict(z["scan"], z["truth"], *submap)
    assert wrong.in_free > 0.1 and right.in_free == 0.0
    on = SlamPipeline()  # on by default
    ok, _ = on._verify_loop(z["scan"], z["target"], z["guess"], radius, between, submap=submap)
    assert not ok
    assert on.stats["loop_closures_free_space"] == 1
    # without the submap's beams the check cannot run, and the closure passes
    ok, _ = on._verify_loop(z["scan"], z["target"], z["guess"], radius, between)
    assert ok and on.stats["loop_closures_free_space"] == 1


def test_the_config_reaches_the_pipeline():
    from maslam.slam.replay import pipeline_from_config

    assert pipeline_from_config(SlamConfig()).loop_free_space_max == 0.08
    assert pipeline_from_config(SlamConfig(loop_free_space_max=0.2)).loop_free_space_max == 0.2
    assert pipeline_from_config(SlamConfig(loop_free_space_max=None)).loop_free_space_max is None
