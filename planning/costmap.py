"""The inflated costmap: which cells the robot's centre may occupy, and exact segment checks.

A cell is *traversable* when its centre lies at least ``robot_radius_m + margin_m`` from
every occupied cell's edge (Euclidean distance transform between cell centres minus half a
cell, metres; an obstacle may fill its whole cell), it is not occupied
itself, and it is known (unless ``unknown_traversable``). Unknown cells are not inflated:
a target next to unknown space (every exploration boundary point is) stays traversable.
Cells with an occupancy between the grid's free and occupied thresholds count as free.

Geometry is done in the *grid frame*: metres along the grid's columns (``u``) and rows
(``v``) from the outer corner of cell ``(0, 0)``; :meth:`Costmap.to_local` and
:meth:`Costmap.to_world` convert from and to the world frame. A segment is valid when every
cell it passes through (exact grid traversal, not sampling) is traversable.
"""

from __future__ import annotations

import math
import zlib
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from maslam.planning import _kernels
from maslam.planning.errors import PlanningError
from maslam.slam.grid import OccupancyGrid

_FOUR = np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)

# Clearance fields of the last few occupied masks, keyed by their content: one decision
# inflates the same map several times (explorer, planner, fallback margins), and the
# distance transform is the costly part. Exact: a hit needs the identical mask.
_CLEARANCE_CACHE: OrderedDict[tuple, tuple[bytes, NDArray[np.float64]]] = OrderedDict()
_CLEARANCE_CACHE_SIZE = 4


def _clearance(occupied: NDArray[np.bool_], resolution: float) -> NDArray[np.float64]:
    """Distance (m) from each cell centre to the nearest occupied cell's edge (read-only)."""
    packed = np.packbits(occupied).tobytes()
    key = (occupied.shape, resolution, zlib.crc32(packed))
    hit = _CLEARANCE_CACHE.get(key)
    if hit is not None and hit[0] == packed:
        _CLEARANCE_CACHE.move_to_end(key)
        return hit[1]
    if occupied.any():
        # to the occupied cell's edge, not its centre: the obstacle may fill the cell
        edt = ndimage.distance_transform_edt(~occupied) * resolution
        clearance = np.where(occupied, 0.0, edt - 0.5 * resolution)
    else:
        clearance = np.full(occupied.shape, np.inf)
    clearance.flags.writeable = False
    _CLEARANCE_CACHE[key] = (packed, clearance)
    while len(_CLEARANCE_CACHE) > _CLEARANCE_CACHE_SIZE:
        _CLEARANCE_CACHE.popitem(last=False)
    return clearance


def segment_clear(
    traversable: NDArray[np.bool_], resolution: float, a: ArrayLike, b: ArrayLike
) -> bool:
    """Whether every cell of the boolean mask ``traversable`` (resolution m/cell, grid
    frame with its origin at the mask's corner) on the segment ``a -> b`` (m) is true:
    :meth:`Costmap.segment_valid_local` without the costmap (for callbacks that must not
    hold it, such as OMPL's motion validator)."""
    return bool(
        _kernels.walk_clear(
            traversable,
            float(a[0]) / resolution,
            float(a[1]) / resolution,
            float(b[0]) / resolution,
            float(b[1]) / resolution,
        )
    )


@dataclass(eq=False)
class Costmap:
    """An :class:`OccupancyGrid` with its clearance field and traversable mask.

    Build it with :meth:`from_grid`. Arrays are indexed ``[j (row, y), i (col, x)]`` like
    the grid. ``clearance_m`` is the distance (m) from each cell centre to the nearest
    occupied cell's edge (centre distance minus half a cell; ``inf`` when nothing is
    occupied); it is read-only, shared by the costmaps of the same occupied mask.
    """

    grid: OccupancyGrid
    robot_radius_m: float
    margin_m: float
    unknown_traversable: bool
    occupied: NDArray[np.bool_]
    unknown: NDArray[np.bool_]
    clearance_m: NDArray[np.float64]
    traversable: NDArray[np.bool_]
    cache: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def labels(self) -> NDArray[np.int32]:
        """4-connected components of the traversable cells (0: not traversable), computed
        on first use."""
        lab = self.cache.get("labels")
        if lab is None:
            lab, _ = ndimage.label(self.traversable, structure=_FOUR)
            lab = lab.astype(np.int32)
            self.cache["labels"] = lab
        return lab

    @classmethod
    def from_grid(
        cls,
        grid: OccupancyGrid,
        *,
        robot_radius_m: float = 0.25,
        margin_m: float = 0.05,
        unknown_traversable: bool = False,
    ) -> Costmap:
        """Inflate ``grid``'s occupied cells by ``robot_radius_m + margin_m`` (m)."""
        if not (math.isfinite(robot_radius_m) and robot_radius_m > 0):
            raise PlanningError(f"robot_radius_m must be > 0 m, got {robot_radius_m}")
        if not (math.isfinite(margin_m) and margin_m >= 0):
            raise PlanningError(f"margin_m must be >= 0 m, got {margin_m}")
        occupied = grid.occupied_mask()
        unknown = grid.unknown_mask()
        clearance = _clearance(occupied, grid.resolution)
        inflation = robot_radius_m + margin_m
        trav = (clearance >= inflation - 1e-9) & ~occupied
        if not unknown_traversable:
            trav &= ~unknown
        return cls(
            grid=grid,
            robot_radius_m=float(robot_radius_m),
            margin_m=float(margin_m),
            unknown_traversable=bool(unknown_traversable),
            occupied=occupied,
            unknown=unknown,
            clearance_m=clearance,
            traversable=trav,
        )

    # --------------------------------------------------------------- properties
    @property
    def resolution(self) -> float:
        return self.grid.resolution

    @property
    def inflation_m(self) -> float:
        """Required clearance of the robot's centre from occupied cells' edges (m)."""
        return self.robot_radius_m + self.margin_m

    @property
    def shape(self) -> tuple[int, int]:
        return self.grid.shape

    @property
    def extent_m(self) -> tuple[float, float]:
        """Grid-frame size ``(u_max, v_max)`` in metres."""
        return (self.grid.width * self.resolution, self.grid.height * self.resolution)

    # ------------------------------------------------------------------ frames
    def to_local(self, xy: ArrayLike) -> NDArray[np.float64]:
        """World points ``(M, 2)`` (m) to grid-frame points ``(M, 2)`` (m)."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        ox, oy, oth = self.grid.origin
        c, s = math.cos(oth), math.sin(oth)
        dx, dy = p[:, 0] - ox, p[:, 1] - oy
        return np.column_stack([c * dx + s * dy, -s * dx + c * dy])

    def to_world(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Grid-frame points ``(M, 2)`` (m) to world points ``(M, 2)`` (m)."""
        q = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        ox, oy, oth = self.grid.origin
        c, s = math.cos(oth), math.sin(oth)
        return np.column_stack([ox + c * q[:, 0] - s * q[:, 1], oy + s * q[:, 0] + c * q[:, 1]])

    def local_cells(self, uv: ArrayLike) -> NDArray[np.int64]:
        """Grid-frame points ``(M, 2)`` (m) to cells ``(M, 2)`` ``[i, j]`` (not clipped)."""
        q = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
        return np.floor(q / self.resolution).astype(np.int64)

    def cell_centres_local(self, ij: ArrayLike) -> NDArray[np.float64]:
        """Cells ``(M, 2)`` ``[i, j]`` to grid-frame centres ``(M, 2)`` (m)."""
        return (np.asarray(ij, dtype=np.float64).reshape(-1, 2) + 0.5) * self.resolution

    # ------------------------------------------------------------------ checks
    def _lookup(self, mask: NDArray[np.bool_], ij: NDArray[np.int64]) -> NDArray[np.bool_]:
        h, w = mask.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        out = np.zeros(len(ij), dtype=bool)
        out[inside] = mask[ij[inside, 1], ij[inside, 0]]
        return out

    def cells_traversable(self, ij: ArrayLike) -> NDArray[np.bool_]:
        """Whether cells ``(M, 2)`` ``[i, j]`` are traversable (out of bounds: no)."""
        return self._lookup(self.traversable, np.asarray(ij, dtype=np.int64).reshape(-1, 2))

    def points_valid(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Whether world points ``(M, 2)`` (m) lie in traversable cells."""
        return self.cells_traversable(self.grid.world_to_cell(xy))

    def segment_cells_local(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.int64]:
        """Every cell ``[i, j]`` the grid-frame segment ``a -> b`` (m) passes through.

        Exact traversal: the segment is cut at every grid line it crosses and the cell of
        each piece's midpoint is taken, so no cell is skipped however short the piece. A
        segment through a grid corner exactly also gets the two cells it only touches
        there (a supercover, as the grid planner, which never cuts a corner).
        """
        a = np.asarray(a, dtype=np.float64).reshape(2) / self.resolution
        b = np.asarray(b, dtype=np.float64).reshape(2) / self.resolution
        d = b - a
        ts = [np.array([0.0, 1.0])]
        for k in (0, 1):
            if d[k] != 0.0:
                lo, hi = sorted((a[k], b[k]))
                lines = np.arange(math.floor(lo) + 1, math.ceil(hi), dtype=np.float64)
                if lines.size:
                    ts.append((lines - a[k]) / d[k])
        t = np.sort(np.concatenate(ts))
        mid = 0.5 * (t[:-1] + t[1:])
        pts = a + mid[:, None] * d
        cells = np.floor(pts).astype(np.int64)
        if len(ts) == 3:  # both axes crossed: a crossing exactly through a grid corner
            tx, ty = ts[1], np.sort(ts[2])
            k = np.clip(np.searchsorted(ty, tx), 1, len(ty) - 1) if len(ty) > 1 else None
            near = (
                np.minimum(np.abs(ty[k - 1] - tx), np.abs(ty[k] - tx))
                if k is not None
                else np.abs(ty[0] - tx)
            )
            corner_t = tx[near < 1e-9]
            if corner_t.size:
                c = np.rint(a + corner_t[:, None] * d).astype(np.int64)
                around = np.array([[-1, -1], [0, -1], [-1, 0], [0, 0]], dtype=np.int64)
                cells = np.vstack([cells, (c[:, None, :] + around[None]).reshape(-1, 2)])
        return cells

    def segment_valid_local(self, a: ArrayLike, b: ArrayLike) -> bool:
        """Whether every cell on the grid-frame segment ``a -> b`` (m) is traversable.

        Exact cell traversal (compiled, :func:`maslam.planning._kernels.walk_clear`):
        the same cells as :meth:`segment_cells_local`; a segment through a grid corner
        also needs the two cells beside that corner.
        """
        return segment_clear(self.traversable, self.resolution, a, b)

    def segment_valid(self, a: ArrayLike, b: ArrayLike) -> bool:
        """Whether every cell on the world segment ``a -> b`` (m) is traversable."""
        q = self.to_local(np.vstack([np.asarray(a, float)[:2], np.asarray(b, float)[:2]]))
        return self.segment_valid_local(q[0], q[1])

    def segment_hits_occupied_local(self, a: ArrayLike, b: ArrayLike) -> bool:
        """Whether the grid-frame segment passes through an occupied or out-of-map cell,
        ignoring the cell of ``a`` (used for the escape from the inflation zone)."""
        cells = self.segment_cells_local(a, b)
        start = self.local_cells(a)[0]
        keep = np.any(cells != start, axis=1)
        cells = cells[keep]
        if cells.size == 0:
            return False
        inside = self._lookup(np.ones(self.shape, dtype=bool), cells)
        return bool((~inside).any() or self._lookup(self.occupied, cells).any())

    def path_valid(self, path: ArrayLike) -> bool:
        """Whether every segment of the world polyline ``(N, 2)`` (m) is valid."""
        q = self.to_local(path)
        if len(q) == 1:
            return bool(self.cells_traversable(self.local_cells(q)).all())
        return all(self.segment_valid_local(q[k], q[k + 1]) for k in range(len(q) - 1))

    # --------------------------------------------------------------- helpers
    def nearest_traversable(self) -> NDArray[np.int64]:
        """``(2, H, W)`` row/column indices of the nearest traversable cell of every cell."""
        if "nearest" not in self.cache:
            if not self.traversable.any():
                raise PlanningError("the costmap has no traversable cell")
            _, idx = ndimage.distance_transform_edt(~self.traversable, return_indices=True)
            self.cache["nearest"] = idx
        return self.cache["nearest"]

    def clearance_at_local(self, uv: ArrayLike) -> NDArray[np.float64]:
        """Clearance (m) of the cells holding grid-frame points ``(M, 2)`` (0 outside)."""
        ij = self.local_cells(uv)
        h, w = self.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        out = np.zeros(len(ij))
        out[inside] = self.clearance_m[ij[inside, 1], ij[inside, 0]]
        return out

    def clearance_gradient(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Finite-difference gradient ``(d/du, d/dv)`` of the (capped) clearance field."""
        if "grad" not in self.cache:
            c = np.minimum(self.clearance_m, 10.0)
            gv, gu = np.gradient(c)
            self.cache["grad"] = (gu, gv)
        return self.cache["grad"]
