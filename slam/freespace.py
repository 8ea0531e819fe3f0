"""Free-space consistency of a scan laid on a submap (a loop-closure check).

A scan registered onto the wrong copy of a repetitive place (a parallel wall one room
over, a door further down a corridor) can fit the submap's walls well: the fit's
inlier ratio and RMSE do not tell it from the right place. What does is what the two
views say about *empty* space. Laid at the right pose, the scan's beams stop at the
submap's walls and its walls lie where the submap saw nothing or a wall. Laid one
room over, some of its beams run through walls the submap has, and some of its walls
stand where the submap's own beams passed.

:func:`free_space_conflict` measures both on a small grid, in the submap's frame:

* ``see_through``: the share of the scan's beams that cross a cell holding a submap
  point, walked from ``start_m`` past the sensor to ``margin_m`` short of the beam's end;
* ``in_free``: the share of the scan's points that lie in a cell some submap beam
  crossed (walked the same way).

Cells within ``near_m`` of the other view's own points do not count either way, so a
wall both views see (grazing beams, a wall seen thicker from one side) is no conflict.
Beams without a return carry no point and are not used.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from maslam.slam import _kernels, pose2
from maslam.slam.errors import SlamError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FreeSpaceConflict:
    """How much a scan laid on a submap contradicts what the submap saw as empty."""

    see_through: float  # share of the scan's beams that pass through a submap wall
    in_free: float  # share of the scan's points inside the submap's observed free space
    beams: int  # scan beams long enough to be walked

    @property
    def worst(self) -> float:
        """The larger of the two shares (what a closure check compares with its limit)."""
        return max(self.see_through, self.in_free)


def free_space_conflict(
    scan_points: FloatArray,
    scan_pose: FloatArray,
    submap_origins: FloatArray,
    submap_clouds: Sequence[FloatArray],
    *,
    cell_m: float = 0.1,
    margin_m: float = 0.3,
    near_m: float = 0.35,
    start_m: float = 0.2,
    min_views: int = 3,
) -> FreeSpaceConflict:
    """The free-space conflict of a scan at ``scan_pose`` with a submap (module docstring).

    Args:
        scan_points: (M, 2) end points of the scan's beams, in its sensor frame (m); the
            sensor is at the frame's origin.
        scan_pose: [x, y, yaw] of the scan's sensor in the submap's frame (m, rad).
        submap_origins: (K, 2) the sensor position of each submap scan, submap frame (m).
        submap_clouds: K arrays (M_k, 2) of each submap scan's end points, submap frame.
        cell_m: grid cell (m). margin_m: a beam is walked to this short of its end (m).
        near_m: cells within this of the other view's points never conflict (m).
        start_m: a beam is walked from this far past its sensor (m).
        min_views: a submap cell counts as wall (as free) only when at least this many
            of the submap's scans have a point in it (walk a beam through it): one scan
            alone may have caught a person walking by.
    """
    src = np.ascontiguousarray(scan_points, dtype=np.float64).reshape(-1, 2)
    origins = np.ascontiguousarray(submap_origins, dtype=np.float64).reshape(-1, 2)
    if len(submap_clouds) != len(origins):
        raise SlamError(
            f"free_space_conflict: {len(origins)} submap origins for {len(submap_clouds)} clouds"
        )
    if min(cell_m, margin_m, near_m) <= 0 or start_m < 0:
        raise SlamError("free_space_conflict: cell_m, margin_m and near_m must be > 0")
    if len(src) == 0 or len(origins) == 0:
        return FreeSpaceConflict(0.0, 0.0, 0)
    clouds = [np.asarray(c, dtype=np.float64).reshape(-1, 2) for c in submap_clouds]
    owner = np.concatenate([np.full(len(c), k, dtype=np.int64) for k, c in enumerate(clouds)])
    tgt = np.ascontiguousarray(np.vstack(clouds))
    pose = np.asarray(scan_pose, dtype=np.float64)
    placed = np.ascontiguousarray(pose2.transform_points(pose, src))
    here = pose[None, :2].copy()

    every = np.vstack([placed, tgt, origins, here])
    lo = every.min(axis=0) - cell_m
    shape = tuple((np.ceil((every.max(axis=0) + cell_m - lo) / cell_m)).astype(int) + 1)
    lx, ly = float(lo[0]), float(lo[1])

    # the scan's beams through the submap's walls, away from the scan's own walls
    near_scan = np.zeros(shape, dtype=np.bool_)
    _kernels.stamp_near(near_scan, placed, lx, ly, cell_m, near_m)
    counts = np.zeros(shape, dtype=np.int32)
    _kernels.count_views(counts, np.full(shape, -1, dtype=np.int64), tgt, owner, lx, ly, cell_m)
    walls = (counts >= min_views) & ~near_scan
    owner0 = np.zeros(len(placed), dtype=np.int64)
    unused = np.full((1, 1), -1, dtype=np.int64)
    crossing = _kernels.march_beams(
        walls.astype(np.int32),
        unused,
        here,
        owner0,
        placed,
        lx,
        ly,
        cell_m,
        start_m,
        margin_m,
        False,
    )
    walked = int(np.count_nonzero(np.hypot(*(placed - here).T) > start_m + margin_m))

    # the scan's points in the submap's observed free space, away from the submap's walls
    passes = np.zeros(shape, dtype=np.int32)
    last = np.full(shape, -1, dtype=np.int64)
    _kernels.march_beams(passes, last, origins, owner, tgt, lx, ly, cell_m, start_m, margin_m, True)
    near_tgt = np.zeros(shape, dtype=np.bool_)
    _kernels.stamp_near(near_tgt, tgt, lx, ly, cell_m, near_m)
    free = (passes >= min_views) & ~near_tgt
    ij = np.floor((placed - lo) / cell_m).astype(np.int64)
    inside = free[ij[:, 0], ij[:, 1]]
    return FreeSpaceConflict(
        see_through=crossing / walked if walked else 0.0,
        in_free=float(np.count_nonzero(inside)) / len(placed),
        beams=walked,
    )
