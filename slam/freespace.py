"""Free-space consistency of a scan laid on a submap (a loop-closure check).

A scan registered onto the wrong copy of a repetitive place (a parallel wall one room
over, a door further down a corridor) can fit the submap's walls well: the fit's inlier
ratio and RMSE do not tell it from the right place. What does is what the submap says
about *empty* space. Laid at the right pose, the scan's walls stand where the submap
saw a wall or saw nothing. Laid one room over, some of them stand where the submap's
own beams passed.

:func:`free_space_conflict` measures that on a small grid in the submap's frame: the
share of the scan's points that lie in a cell the beams of at least ``min_views`` of
the submap's scans walked through (each beam walked from ``start_m`` past its sensor to
``margin_m`` short of its end), and that lie more than ``near_m`` from every submap
point. Cells near a submap point never count, so a wall both views see (grazing beams,
a wall seen thicker from one side) is no conflict. Asking several scans to agree on
the free space keeps one scan's view of a person walking by, or a door that has since
closed, from counting. Beams without a return carry no point and are not used.

Tried and not kept: the other direction, the share of the scan's beams that run
through submap walls. It also fires on correct closures when the submap holds a wall
beside the sensor that the scan sees only at a grazing angle (docs/slam.md, "Wrong
closures that fit walls but not free space").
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

    in_free: float  # share of the scan's points inside the submap's observed free space
    points: int  # scan points tested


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
        scan_points: (M, 2) end points of the scan's beams, in its sensor frame (m).
        scan_pose: [x, y, yaw] of the scan's sensor in the submap's frame (m, rad).
        submap_origins: (K, 2) the sensor position of each submap scan, submap frame (m).
        submap_clouds: K arrays (M_k, 2) of each submap scan's end points, submap frame.
        cell_m: grid cell (m). margin_m: a beam is walked to this short of its end (m).
        near_m: cells within this of a submap point never conflict (m).
        start_m: a beam is walked from this far past its sensor (m).
        min_views: a cell is free only when the beams of at least this many of the
            submap's scans walked through it.
    """
    src = np.ascontiguousarray(scan_points, dtype=np.float64).reshape(-1, 2)
    origins = np.ascontiguousarray(submap_origins, dtype=np.float64).reshape(-1, 2)
    if len(submap_clouds) != len(origins):
        raise SlamError(
            f"free_space_conflict: {len(origins)} submap origins for {len(submap_clouds)} clouds"
        )
    if min(cell_m, margin_m, near_m) <= 0 or start_m < 0 or min_views < 1:
        raise SlamError(
            "free_space_conflict: cell_m, margin_m and near_m must be > 0, start_m >= 0 "
            "and min_views >= 1"
        )
    if len(src) == 0 or len(origins) == 0:
        return FreeSpaceConflict(0.0, len(src))
    clouds = [np.asarray(c, dtype=np.float64).reshape(-1, 2) for c in submap_clouds]
    owner = np.concatenate([np.full(len(c), k, dtype=np.int64) for k, c in enumerate(clouds)])
    tgt = np.ascontiguousarray(np.vstack(clouds))
    placed = pose2.transform_points(np.asarray(scan_pose, dtype=np.float64), src)

    every = np.vstack([placed, tgt, origins])
    lo = every.min(axis=0) - cell_m
    shape = tuple((np.ceil((every.max(axis=0) + cell_m - lo) / cell_m)).astype(int) + 1)
    lx, ly = float(lo[0]), float(lo[1])
    passes = np.zeros(shape, dtype=np.int32)  # how many submap scans walked each cell
    last = np.full(shape, -1, dtype=np.int64)
    _kernels.march_beams(passes, last, origins, owner, tgt, lx, ly, cell_m, start_m, margin_m)
    near = np.zeros(shape, dtype=np.bool_)
    _kernels.stamp_near(near, tgt, lx, ly, cell_m, near_m)
    free = (passes >= min_views) & ~near
    ij = np.floor((placed - lo) / cell_m).astype(np.int64)
    return FreeSpaceConflict(
        in_free=float(np.count_nonzero(free[ij[:, 0], ij[:, 1]])) / len(placed),
        points=len(placed),
    )
