"""Vectorised numpy ray casting on an occupancy grid (the fast mode's lidar).

Each beam is marched in fixed steps of half a cell; the first occupied cell it lands in
is then intersected exactly (slab test against that cell's square) and, when the cell
just before that entry point is occupied too, the beam steps back cell by cell (at most
3), so walls whose faces lie on cell edges give exact ranges. A beam can still miss an
isolated occupied cell whose corner it clips by less than half a cell. Beams are
marched in range chunks and only the beams without a hit go on to the next chunk.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.sim import _kernels
from maslam.slam.errors import InputError
from maslam.slam.grid import OccupancyGrid

_STEP_CELLS = 0.5
_CHUNK_CELLS = 24.0


class GridRaycaster:
    """Precomputed occupancy of one grid; :meth:`cast` returns ranges for a pose.

    The occupied mask (cells ``>= grid.occupied_threshold``) is copied at construction:
    build a new caster after editing the grid. Unknown cells are transparent.
    """

    def __init__(self, grid: OccupancyGrid, *, pad_m: float = 8.5) -> None:
        self.grid = grid
        occ = grid.occupied_mask()
        # Free padding on every side: beams up to ``pad_m`` long from a sensor inside
        # the map never leave the array, so no index clipping is needed for them.
        self._pad = math.ceil(pad_m / grid.resolution) + 2
        self._occ = np.pad(occ, self._pad, constant_values=False)
        self._flat = self._occ.ravel()
        self._w = occ.shape[1] + 2 * self._pad
        self._h = occ.shape[0] + 2 * self._pad
        self._inner = (occ.shape[1], occ.shape[0])
        self._res = grid.resolution
        self._c = math.cos(grid.origin[2])
        self._s = math.sin(grid.origin[2])

    def cast(self, pose: ArrayLike, angles: ArrayLike, max_range: float) -> NDArray[np.float32]:
        """Ranges (m, float32) of beams at ``angles`` (rad, sensor frame) from ``pose``.

        ``pose`` is the sensor pose ``[x, y, yaw]`` in the grid's world frame. A beam
        that hits nothing within ``max_range`` returns ``inf``; a sensor inside an
        occupied cell returns 0 on every beam.
        """
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        if p.shape != (3,):
            raise InputError(f"raycast pose must be [x, y, yaw], got shape {p.shape}")
        a = np.asarray(angles, dtype=np.float64).reshape(-1)
        g = self.grid
        dx, dy = p[0] - g.origin[0], p[1] - g.origin[1]
        # sensor position in cell units of the padded array
        ux = (self._c * dx + self._s * dy) / self._res + self._pad
        uy = (-self._s * dx + self._c * dy) / self._res + self._pad
        th = a + (p[2] - g.origin[2])
        cx, cy = np.cos(th), np.sin(th)
        n = a.size
        out = np.full(n, np.inf, dtype=np.float64)
        t_max = max_range / self._res
        i0, j0 = math.floor(ux), math.floor(uy)
        if 0 <= i0 < self._w and 0 <= j0 < self._h and self._occ[j0, i0]:
            return np.zeros(n, dtype=np.float32)
        inside = (
            self._pad <= ux < self._pad + self._inner[0]
            and self._pad <= uy < self._pad + self._inner[1]
        )
        clip = not (inside and t_max + 2 <= self._pad)
        active = np.arange(n)
        ts_all = np.arange(1, math.ceil(t_max / _STEP_CELLS) + 2) * _STEP_CELLS
        per_chunk = int(_CHUNK_CELLS / _STEP_CELLS)
        w, h = self._w, self._h
        for c0 in range(0, ts_all.size, per_chunk):
            if active.size == 0:
                break
            ts = ts_all[c0 : c0 + per_chunk]
            ax, ay = cx[active], cy[active]
            xs = ux + ts[:, None] * ax[None, :]
            ys = uy + ts[:, None] * ay[None, :]
            ii = xs.astype(np.int64)  # samples left of 0 truncate into the padding
            jj = ys.astype(np.int64)
            if clip:
                np.clip(ii, 0, w - 1, out=ii)
                np.clip(jj, 0, h - 1, out=jj)
            hit = self._flat[jj * w + ii]
            any_hit = hit.any(axis=0)
            if not any_hit.any():
                continue
            cols = np.flatnonzero(any_hit)
            k = hit[:, cols].argmax(axis=0)
            hi_cell = ii[k, cols].astype(np.float64)
            hj_cell = jj[k, cols].astype(np.float64)
            bx, by = ax[cols], ay[cols]
            with np.errstate(divide="ignore", invalid="ignore"):
                tx = np.where(bx > 0, hi_cell, hi_cell + 1.0)
                ty = np.where(by > 0, hj_cell, hj_cell + 1.0)
                ex = np.where(np.abs(bx) > 1e-12, (tx - ux) / bx, -np.inf)
                ey = np.where(np.abs(by) > 1e-12, (ty - uy) / by, -np.inf)
            t_hit = np.clip(np.maximum(ex, ey), ts[k] - _STEP_CELLS, ts[k])
            # The ray may have entered another occupied cell just before this one
            # (between two samples): step back cell by cell while the cell before the
            # entry point is occupied.
            for _ in range(3):
                tb = t_hit - 1e-7
                bi = np.floor(ux + tb * bx).astype(np.int64)
                bj = np.floor(uy + tb * by).astype(np.int64)
                if clip:
                    np.clip(bi, 0, w - 1, out=bi)
                    np.clip(bj, 0, h - 1, out=bj)
                back = self._flat[bj * w + bi] & (tb > 0)
                if not back.any():
                    break
                fi, fj = bi[back].astype(np.float64), bj[back].astype(np.float64)
                fx, fy = bx[back], by[back]
                with np.errstate(divide="ignore", invalid="ignore"):
                    ex = np.where(
                        np.abs(fx) > 1e-12, (np.where(fx > 0, fi, fi + 1.0) - ux) / fx, -np.inf
                    )
                    ey = np.where(
                        np.abs(fy) > 1e-12, (np.where(fy > 0, fj, fj + 1.0) - uy) / fy, -np.inf
                    )
                t_hit[back] = np.maximum(np.maximum(ex, ey), 0.0)
            out[active[cols]] = t_hit * self._res
            active = active[~any_hit]
        out[out > max_range] = np.inf
        return out.astype(np.float32)


_CACHE: dict[int, tuple[weakref.ref[OccupancyGrid], int, GridRaycaster]] = {}
_CACHE_SIZE = 8


def raycaster_for(grid: OccupancyGrid) -> GridRaycaster:
    """The cached :class:`GridRaycaster` of ``grid`` (rebuilt when ``grid.data`` is replaced)."""
    hit = _CACHE.get(id(grid))
    if hit is not None and hit[0]() is grid and hit[1] == id(grid.data):
        return hit[2]
    rc = GridRaycaster(grid)
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[id(grid)] = (weakref.ref(grid), id(grid.data), rc)
    return rc


def raycast_grid(
    grid: OccupancyGrid, pose: ArrayLike, angles: ArrayLike, max_range: float
) -> NDArray[np.float32]:
    """Ranges (m) from ``pose`` ``[x, y, yaw]`` (grid world frame) along ``angles`` (rad).

    Returns float32 ``(B,)``; ``inf`` where nothing occupied lies within ``max_range``.
    The grid's occupied mask is cached per grid object (see :class:`GridRaycaster`).
    """
    return raycaster_for(grid).cast(pose, angles, max_range)


class ShapeRaycaster:
    """Exact 2D ray casting against boxes and circles (the physics world's own shapes).

    ``boxes`` ``(K, 5)`` ``[cx, cy, sx, sy, yaw]`` (centre, full sizes, yaw; m, rad) and
    ``circles`` ``(C, 3)`` ``[cx, cy, r]``: the same static bodies the pybullet world is
    built from, so for a lidar below the walls' top and above the robot (every wall is
    a full-height prism) the ranges equal pybullet's ``rayTestBatch`` to float
    precision, at a fraction of its cost: per scan, only the shapes within
    ``max_range`` of the sensor are tested, by a compiled slab test per ray and box
    (:mod:`maslam.sim._kernels`). A sensor inside a shape sees it at range 0.
    """

    def __init__(self, boxes: ArrayLike, circles: ArrayLike | None = None) -> None:
        b = np.asarray(boxes, dtype=np.float64).reshape(-1, 5)
        c = np.zeros((0, 3)) if circles is None else np.asarray(circles, dtype=np.float64)
        c = c.reshape(-1, 3)
        if not (np.all(np.isfinite(b)) and np.all(np.isfinite(c))):
            raise InputError("ShapeRaycaster: shapes must be finite")
        if np.any(b[:, 2:4] < 0) or np.any(c[:, 2] < 0):
            raise InputError("ShapeRaycaster: sizes and radii must be >= 0")
        self._centre = b[:, :2].copy()
        self._half = 0.5 * b[:, 2:4]
        self._cos = np.cos(b[:, 4])
        self._sin = np.sin(b[:, 4])
        self._bound = np.hypot(self._half[:, 0], self._half[:, 1])  # circumradius
        self._circles = c.copy()

    @property
    def n_shapes(self) -> int:
        return len(self._centre) + len(self._circles)

    def cast(self, pose: ArrayLike, angles: ArrayLike, max_range: float) -> NDArray[np.float32]:
        """Ranges (m, float32) of beams at ``angles`` (rad, sensor frame) from ``pose``
        ``[x, y, yaw]`` (world frame); ``inf`` where nothing lies within ``max_range``."""
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InputError(f"raycast pose must be finite [x, y, yaw], got {pose!r}")
        th = np.ascontiguousarray(p[2] + np.asarray(angles, dtype=np.float64).reshape(-1))
        rel = self._centre - p[:2]
        near = np.hypot(rel[:, 0], rel[:, 1]) <= max_range + self._bound
        cb, sb = self._cos[near], self._sin[near]
        ox = -(rel[near, 0] * cb + rel[near, 1] * sb)  # sensor in each box's frame
        oy = -(-rel[near, 0] * sb + rel[near, 1] * cb)
        cc = self._circles
        near_c = np.hypot(cc[:, 0] - p[0], cc[:, 1] - p[1]) <= max_range + cc[:, 2]
        return _kernels.cast_shapes(
            float(p[0]),
            float(p[1]),
            th,
            ox,
            oy,
            cb,
            sb,
            self._half[near, 0].copy(),
            self._half[near, 1].copy(),
            np.ascontiguousarray(cc[near_c]),
            float(max_range),
        )
