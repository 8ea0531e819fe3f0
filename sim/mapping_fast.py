"""A small vectorised log-odds occupancy mapper for the fast mode and its benchmark.

Not the SLAM mapper (that lives in ``maslam.slam``): this one trusts the poses it is
given. Each beam is sampled every ``step_cells`` cells (0.75) from the sensor to its end point; the
sampled cells before the end get the *free* update and the end cell the *occupied*
update (once per scan and cell: duplicate samples collapse; a cell that is both
passed and hit in one scan gets both updates). Beams without a return
clear free space up to ``max_range`` (``clear_no_return=True``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.slam.grid import OccupancyGrid
from maslam.slam.scan import LaserScan

L_FREE = -0.4
L_OCC = 0.85
L_MIN, L_MAX = -2.0, 3.5


class FastMapper:
    """Log-odds grid with the same frame as ``like`` (a ground-truth grid, typically)."""

    def __init__(
        self,
        like: OccupancyGrid,
        *,
        max_range: float = 8.0,
        clear_no_return: bool = True,
        l_free: float = L_FREE,
        l_occ: float = L_OCC,
        step_cells: float = 0.75,
    ) -> None:
        self.resolution = like.resolution
        self.origin = like.origin.copy()
        self.logodds = np.zeros(like.shape, dtype=np.float32)
        self.touched = np.zeros(like.shape, dtype=bool)
        self.max_range = float(max_range)
        self.clear_no_return = clear_no_return
        self.l_free, self.l_occ = float(l_free), float(l_occ)
        self._c = math.cos(self.origin[2])
        self._s = math.sin(self.origin[2])
        # free-space samples every ``step_cells`` cells along each beam
        n = math.ceil(self.max_range / self.resolution / step_cells) + 1
        self._t = np.arange(n) * step_cells

    def integrate(self, pose: ArrayLike, scan: LaserScan) -> None:
        """Add one scan taken at sensor pose ``[x, y, yaw]`` (grid world frame)."""
        p = np.asarray(pose, dtype=np.float64).reshape(3)
        r = scan.ranges.astype(np.float64)
        fin = np.isfinite(r) & (r >= scan.range_min)
        hit = fin & (r <= min(scan.range_max, self.max_range))
        use = hit | (~fin & self.clear_no_return)
        if not use.any():
            return
        a = scan.angles()[use] + (p[2] - self.origin[2])
        rr = np.where(hit[use], r[use], self.max_range)
        is_hit = hit[use]
        res = self.resolution
        dx, dy = p[0] - self.origin[0], p[1] - self.origin[1]
        ux = (self._c * dx + self._s * dy) / res
        uy = (-self._s * dx + self._c * dy) / res
        ca, sa = np.cos(a), np.sin(a)
        rc = rr / res  # ranges in cells
        h, w = self.logodds.shape
        t = self._t[: int(np.searchsorted(self._t, rc.max())) + 1]
        m = t[:, None] < rc[None, :]  # samples strictly before the end point
        xs = (ux + t[:, None] * ca[None, :])[m]
        ys = (uy + t[:, None] * sa[None, :])[m]
        ok = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
        free_idx = ys[ok].astype(np.int64) * w + xs[ok].astype(np.int64)
        ex = np.floor(ux + rc[is_hit] * ca[is_hit]).astype(np.int64)
        ey = np.floor(uy + rc[is_hit] * sa[is_hit]).astype(np.int64)
        ok = (ex >= 0) & (ex < w) & (ey >= 0) & (ey < h)
        occ_idx = ey[ok] * w + ex[ok]
        flat = self.logodds.reshape(-1)
        tf = self.touched.reshape(-1)
        flat[free_idx] = np.maximum(flat[free_idx] + self.l_free, L_MIN)
        flat[occ_idx] = np.minimum(flat[occ_idx] + self.l_occ, L_MAX)
        tf[free_idx] = True
        tf[occ_idx] = True

    def to_grid(self) -> OccupancyGrid:
        """The map as an OccupancyGrid: untouched cells -1, others ``100 * p(occupied)``."""
        p = 1.0 / (1.0 + np.exp(-self.logodds))
        data = np.where(self.touched, np.round(100.0 * p), -1).astype(np.int8)
        return OccupancyGrid(data, self.resolution, self.origin.copy())

    def known_mask(self) -> NDArray[np.bool_]:
        return self.touched.copy()

    def explored_area_m2(self) -> float:
        """Area (m^2) of the cells seen so far (touched by a beam)."""
        return float(np.count_nonzero(self.touched)) * self.resolution**2
