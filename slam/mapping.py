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

from maslam.slam import _kernels, pose2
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
        self.L = np.zeros((0, 0), dtype=np.float64)
        self.seen = np.zeros((0, 0), dtype=np.int32)  # how many scans observed each cell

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
        nl = np.zeros((nj1 - nj0 + 1, ni1 - ni0 + 1), dtype=np.float64)
        ns = np.zeros(nl.shape, dtype=np.int32)
        if w:
            nl[self.j0 - nj0 : self.j0 - nj0 + h, self.i0 - ni0 : self.i0 - ni0 + w] = self.L
            ns[self.j0 - nj0 : self.j0 - nj0 + h, self.i0 - ni0 : self.i0 - ni0 + w] = self.seen
        self.L, self.seen, self.i0, self.j0 = nl, ns, ni0, nj0

    def integrate(
        self,
        pose: FloatArray,
        ranges: FloatArray,
        angles: FloatArray,
        hit: NDArray[np.bool_],
        sign: int = 1,
    ) -> None:
        """Ray-cast one scan from sensor pose ``pose`` (world frame).

        ``ranges``/``angles`` per beam (m, rad, sensor frame); ``hit[k]`` is False for a
        beam that saw nothing within range (free space along it, no end point).
        ``sign=-1`` removes a scan added before at the same pose exactly: the log-odds
        are summed without clamping (they are clamped when read), so updates commute
        and a moved keyframe can be taken out and put back in.
        """
        if len(ranges) == 0:
            return
        res = self.res
        ang = angles + pose[2]
        c, s = np.cos(ang), np.sin(ang)
        ox, oy = pose[0] / res, pose[1] / res
        rc = np.ascontiguousarray(ranges, dtype=np.float64) / res
        # cells the scan can touch: the sensor's and every beam's end (a superset)
        ei, ej = np.floor(ox + rc * c), np.floor(oy + rc * s)
        imin, imax = int(min(ei.min(), np.floor(ox))), int(max(ei.max(), np.floor(ox)))
        jmin, jmax = int(min(ej.min(), np.floor(oy))), int(max(ej.max(), np.floor(oy)))
        self._ensure(imin, imax, jmin, jmax)
        # one update per cell and scan, samples every half cell stopping a cell short of
        # the end (so a grazing beam does not clear the wall cell a neighbour ends in)
        _kernels.integrate_scan(
            self.L,
            self.seen,
            jmin - self.j0,
            imin - self.i0,
            jmax - jmin + 1,
            imax - imin + 1,
            imin,
            jmin,
            ox,
            oy,
            c,
            s,
            rc,
            np.ascontiguousarray(hit, dtype=np.bool_),
            self.l_free,
            self.l_occ,
            int(sign),
        )

    def to_grid(self) -> OccupancyGrid:
        """The grid as an :class:`OccupancyGrid` (``-1`` never observed, ``0..100``)."""
        if self.L.size == 0:
            return OccupancyGrid(np.full((1, 1), -1, np.int8), self.res)
        p = 1.0 - 1.0 / (1.0 + np.exp(np.clip(self.L, self.l_min, self.l_max)))
        data = np.rint(p * 100.0).astype(np.int8)
        data[self.seen <= 0] = -1
        origin = np.array([self.i0 * self.res, self.j0 * self.res, 0.0])
        return OccupancyGrid(data, self.res, origin)


class KeyframeMapper:
    """Occupancy map built from keyframe scans, re-rasterised lazily after pose changes.

    When the back-end moves keyframes, only those that moved more than
    ``move_threshold_m`` / ``move_threshold_rad`` from where they were rasterised are
    taken out of the grid and put back at their new pose, at the next :meth:`grid`
    call; if more than ``full_rebuild_fraction`` of them moved, the grid is rebuilt.
    """

    def __init__(
        self,
        resolution: float = 0.1,
        *,
        max_range_m: float = 8.0,
        move_threshold_m: float = 0.03,
        move_threshold_rad: float = 0.005,
        full_rebuild_fraction: float = 0.5,
    ) -> None:
        self.resolution = float(resolution)
        self.max_range = float(max_range_m)
        self.move_m = move_threshold_m
        self.move_rad = move_threshold_rad
        self.full_fraction = full_rebuild_fraction
        self._grid = LogOddsGrid(resolution)
        self._beams: dict[int, tuple[FloatArray, FloatArray, NDArray[np.bool_]]] = {}
        self._keys: list[int] = []
        self._poses = np.zeros((0, 3))  # latest estimates, in self._keys order
        self._raster = np.zeros((0, 3))  # poses the grid currently holds them at
        self._index: dict[int, int] = {}
        self._cache: OccupancyGrid | None = None
        self.rebuilds = 0
        self.partial_updates = 0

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
        p = np.asarray(pose, dtype=np.float64).reshape(1, 3)
        if key in self._index:
            raise ValueError(f"keyframe {key} already mapped")
        self._index[key] = len(self._keys)
        self._keys.append(key)
        self._beams[key] = b
        self._poses = np.vstack([self._poses, p])
        self._raster = np.vstack([self._raster, p])
        self._grid.integrate(p[0], *b)
        self._cache = None

    def update_poses(self, poses: dict[int, FloatArray] | FloatArray) -> bool:
        """New estimates for keyframes (a dict, or an array ``(K, 3)`` for keys ``0..K-1``).

        Returns True when the map changes (some keyframe moved beyond the thresholds).
        """
        if isinstance(poses, dict):
            for k, p in poses.items():
                if k in self._index:
                    self._poses[self._index[k]] = p
        else:
            arr = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
            n = min(len(arr), len(self._keys))
            if self._keys[:n] == list(range(n)):
                self._poses[:n] = arr[:n]
            else:
                for k in range(len(arr)):
                    if k in self._index:
                        self._poses[self._index[k]] = arr[k]
        moved = self._moved()
        if moved.any():
            self._cache = None
        return bool(moved.any())

    def _moved(self) -> NDArray[np.bool_]:
        d = np.hypot(*(self._poses[:, :2] - self._raster[:, :2]).T)
        a = np.abs(pose2.wrap_angle(self._poses[:, 2] - self._raster[:, 2]))
        return (d > self.move_m) | (a > self.move_rad)

    def rebuild(self) -> None:
        """Re-rasterise every keyframe at its current pose."""
        self._grid = LogOddsGrid(self.resolution)
        for k, idx in self._index.items():
            self._grid.integrate(self._poses[idx], *self._beams[k])
        self._raster = self._poses.copy()
        self.rebuilds += 1
        self._cache = None

    def _refresh(self) -> None:
        moved = np.flatnonzero(self._moved())
        if len(moved) == 0:
            return
        if len(moved) > self.full_fraction * len(self._keys):
            self.rebuild()
            return
        for idx in moved:
            b = self._beams[self._keys[idx]]
            self._grid.integrate(self._raster[idx], *b, sign=-1)
            self._grid.integrate(self._poses[idx], *b)
            self._raster[idx] = self._poses[idx]
        self.partial_updates += 1

    def grid(self) -> OccupancyGrid:
        """The current map (moved keyframes re-rasterised first)."""
        if self._cache is None:
            self._refresh()
            self._cache = self._grid.to_grid()
        return self._cache
