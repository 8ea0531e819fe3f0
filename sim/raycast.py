"""Ray casting on an occupancy grid (the fast mode's lidar).

Each beam walks the grid cell by cell (exact traversal, Amanatides and Woo 1987, one
compiled call per scan: :func:`maslam.sim._kernels.cast_grid`) and stops where it
enters the first occupied cell: the range is exact for the grid's square cells, corner
clips included. (Before session 5 the beams were marched in half-cell numpy steps;
that missed cells whose corner a beam clipped, about 0.5 % of beams in env2-4, and
was 5-10x slower.)
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.sim import _kernels
from maslam.slam.errors import InputError
from maslam.slam.grid import OccupancyGrid


class GridRaycaster:
    """Precomputed occupancy of one grid; :meth:`cast` returns ranges for a pose.

    The occupied mask (cells ``>= grid.occupied_threshold``) is copied at construction:
    build a new caster after editing the grid. Unknown cells are transparent.
    """

    def __init__(self, grid: OccupancyGrid, *, pad_m: float = 8.5) -> None:
        self.grid = grid
        occ = grid.occupied_mask()
        # Free padding on every side (the traversal treats cells outside the array as
        # free anyway): a sensor up to ``pad_m`` outside the map still sits in the array.
        self._pad = math.ceil(pad_m / grid.resolution) + 2
        self._occ = np.pad(occ, self._pad, constant_values=False)
        self._w = occ.shape[1] + 2 * self._pad
        self._h = occ.shape[0] + 2 * self._pad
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
        n = a.size
        t_max = max_range / self._res
        i0, j0 = math.floor(ux), math.floor(uy)
        if 0 <= i0 < self._w and 0 <= j0 < self._h and self._occ[j0, i0]:
            return np.zeros(n, dtype=np.float32)
        out = _kernels.cast_grid(self._occ, ux, uy, th, t_max)
        out = out * self._res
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
