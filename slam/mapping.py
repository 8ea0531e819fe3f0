"""Log-odds occupancy mapping of keyframe scans (vectorised ray casting).

:class:`LogOddsGrid` is a growable log-odds array in the world frame (the frame of
the first pose). :class:`KeyframeMapper` keeps each keyframe's beams in its sensor
frame; new keyframes are ray-cast into the grid as they come, and when the back-end
moves keyframes (loop closures) the grid is marked stale and re-rasterised from all
keyframes once, the next time :meth:`KeyframeMapper.grid` is asked for, not on every
scan. Units: metres, radians; cells follow :class:`~maslam.slam.grid.OccupancyGrid`.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from maslam.slam import pose2
from maslam.slam.grid import OccupancyGrid

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


class LogOddsGrid:
    """A growable 2D log-odds grid; cell ``(i, j)`` covers ``origin + [i, j] * res``."""

    def __init__(
        self,
        resolution: float,
        *,
        l_occ: float = 0.85,
        l_free: float = -0.4,
        l_min: float = -4.0,
        l_max: float = 4.0,
        margin_m: float = 5.0,
    ) -> None:
        self.res = float(resolution)
        self.l_occ, self.l_free, self.l_min, self.l_max = l_occ, l_free, l_min, l_max
        self.margin = max(int(np.ceil(margin_m / self.res)), 8)
        self.i0 = 0  # world cell index of array column 0
        self.j0 = 0
        self.L = np.zeros((0, 0), dtype=np.float32)
        self.seen = np.zeros((0, 0), dtype=bool)

    def clear(self) -> None:
        self.L[:] = 0.0
        self.seen[:] = False

    def _ensure(self, imin: int, imax: int, jmin: int, jmax: int) -> None:
        h, w = self.L.shape
        if w and imin >= self.i0 and imax < self.i0 + w and jmin >= self.j0 and jmax < self.j0 + h:
            return
        if w == 0:
            ni0, nj0 = imin - self.margin, jmin - self.margin
            ni1, nj1 = imax + self.margin, jmax + self.margin
        else:
            ni0 = min(self.i0, imin - self.margin)
            nj0 = min(self.j0, jmin - self.margin)
            ni1 = max(self.i0 + w - 1, imax + self.margin)
            nj1 = max(self.j0 + h - 1, jmax + self.margin)
        nl = np.zeros((nj1 - nj0 + 1, ni1 - ni0 + 1), dtype=np.float32)
        ns = np.zeros(nl.shape, dtype=bool)
        if w:
            nl[self.j0 - nj0 : self.j0 - nj0 + h, self.i0 - ni0 : self.i0 - ni0 + w] = self.L
            ns[self.j0 - nj0 : self.j0 - nj0 + h, self.i0 - ni0 : self.i0 - ni0 + w] = self.seen
        self.L, self.seen, self.i0, self.j0 = nl, ns, ni0, nj0

    def integrate(
        self, pose: FloatArray, ranges: FloatArray, angles: FloatArray, hit: NDArray[np.bool_]
    ) -> None:
        """Ray-cast one scan from sensor pose ``pose`` (world frame).

        ``ranges``/``angles`` per beam (m, rad, sensor frame); ``hit[k]`` is False for a
        beam that saw nothing within range (free space along it, no end point).
        """
        if len(ranges) == 0:
            return
        res = self.res
        ang = angles + pose[2]
        c, s = np.cos(ang), np.sin(ang)
        ox, oy = pose[0] / res, pose[1] / res
        # samples along each beam every half cell, stopping a cell short of the end (so a
        # grazing beam does not clear the wall cell a neighbouring beam ends in)
        n = np.maximum(np.floor((ranges / res - 1.0) * 2.0).astype(np.int64), 0)
        beam = np.repeat(np.arange(len(ranges)), n)
        start = np.cumsum(n) - n
        step = (np.arange(int(n.sum())) - np.repeat(start, n)) * 0.5
        fi = np.floor(ox + step * c[beam]).astype(np.int64)
        fj = np.floor(oy + step * s[beam]).astype(np.int64)
        ex = ranges[hit] / res
        hi = np.floor(ox + ex * c[hit]).astype(np.int64)
        hj = np.floor(oy + ex * s[hit]).astype(np.int64)
        alli = np.concatenate([fi, hi, [int(np.floor(ox))]])
        allj = np.concatenate([fj, hj, [int(np.floor(oy))]])
        self._ensure(int(alli.min()), int(alli.max()), int(allj.min()), int(allj.max()))
        _h, w = self.L.shape
        free_ids = np.unique((fj - self.j0) * w + (fi - self.i0))
        hit_ids = np.unique((hj - self.j0) * w + (hi - self.i0))
        free_ids = np.setdiff1d(free_ids, hit_ids, assume_unique=True)
        flat = self.L.reshape(-1)
        seen = self.seen.reshape(-1)
        flat[free_ids] += self.l_free
        flat[hit_ids] += self.l_occ
        touched = np.concatenate([free_ids, hit_ids])
        flat[touched] = np.clip(flat[touched], self.l_min, self.l_max)
        seen[touched] = True

    def to_grid(self) -> OccupancyGrid:
        """The grid as an :class:`OccupancyGrid` (``-1`` never observed, ``0..100``)."""
        if self.L.size == 0:
            return OccupancyGrid(np.full((1, 1), -1, np.int8), self.res)
        p = 1.0 - 1.0 / (1.0 + np.exp(self.L))
        data = np.rint(p * 100.0).astype(np.int8)
        data[~self.seen] = -1
        origin = np.array([self.i0 * self.res, self.j0 * self.res, 0.0])
        return OccupancyGrid(data, self.res, origin)


class KeyframeMapper:
    """Occupancy map built from keyframe scans, re-rasterised lazily after pose changes."""

    def __init__(
        self,
        resolution: float = 0.1,
        *,
        max_range_m: float = 8.0,
        move_threshold_m: float = 0.02,
        move_threshold_rad: float = 0.005,
    ) -> None:
        self.resolution = float(resolution)
        self.max_range = float(max_range_m)
        self.move_m = move_threshold_m
        self.move_rad = move_threshold_rad
        self._grid = LogOddsGrid(resolution)
        self._beams: dict[int, tuple[FloatArray, FloatArray, NDArray[np.bool_]]] = {}
        self._poses: dict[int, FloatArray] = {}
        self._stale = False
        self._cache: OccupancyGrid | None = None
        self.rebuilds = 0

    def _beams_of(
        self,
        ranges: FloatArray,
        angles: FloatArray,
        valid: NDArray[np.bool_],
        no_return: NDArray[np.bool_],
    ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        r = np.asarray(ranges, dtype=np.float64)
        keep = valid | no_return  # no-return beams (inf / beyond range_max) clear space
        r = np.where(valid, r, np.inf)[keep]
        a = np.asarray(angles, dtype=np.float64)[keep]
        hit = r <= self.max_range
        r = np.minimum(r, self.max_range)
        return r, a, hit

    def add_keyframe(
        self,
        key: int,
        pose: FloatArray,
        ranges: FloatArray,
        angles: FloatArray,
        valid: NDArray[np.bool_],
        no_return: NDArray[np.bool_] | None = None,
    ) -> None:
        """Store keyframe ``key``'s beams (sensor frame) and ray-cast them at ``pose``.

        ``valid`` beams end in an obstacle; ``no_return`` beams (inf or beyond the
        sensor's range) only clear free space up to ``max_range_m``.
        """
        valid = np.asarray(valid, dtype=bool)
        nr = np.zeros_like(valid) if no_return is None else np.asarray(no_return, dtype=bool)
        b = self._beams_of(ranges, angles, valid, nr & ~valid)
        self._beams[key] = b
        self._poses[key] = np.asarray(pose, dtype=np.float64).copy()
        if not self._stale:
            self._grid.integrate(self._poses[key], *b)
        self._cache = None

    def update_poses(self, poses: dict[int, FloatArray] | FloatArray) -> bool:
        """New estimates for keyframes (a dict, or an array ``(K, 3)`` for keys ``0..K-1``);
        marks the map stale when any keyframe moved noticeably."""
        if isinstance(poses, dict):
            keys = [k for k in poses if k in self._poses]
            new = np.array([poses[k] for k in keys], dtype=np.float64).reshape(-1, 3)
        else:
            new = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
            keys = [k for k in range(len(new)) if k in self._poses]
            new = new[keys]
        if not keys:
            return False
        old = np.array([self._poses[k] for k in keys])
        d = np.hypot(new[:, 0] - old[:, 0], new[:, 1] - old[:, 1])
        a = np.abs(pose2.wrap_angle(new[:, 2] - old[:, 2]))
        moved = bool(np.any(d > self.move_m) or np.any(a > self.move_rad))
        for k, p in zip(keys, new, strict=True):
            self._poses[k] = p
        if moved:
            self._stale = True
            self._cache = None
        return moved

    def rebuild(self) -> None:
        """Re-rasterise every keyframe at its current pose."""
        self._grid = LogOddsGrid(self.resolution)
        for k in sorted(self._beams):
            self._grid.integrate(self._poses[k], *self._beams[k])
        self._stale = False
        self.rebuilds += 1

    def grid(self) -> OccupancyGrid:
        """The current map (rebuilt first if loop closures moved keyframes)."""
        if self._stale:
            self.rebuild()
        if self._cache is None:
            self._cache = self._grid.to_grid()
        return self._cache
