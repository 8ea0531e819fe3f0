"""The fixed-size observation grid (F x G) and its exact world <-> action transform.

**Mapping (our choice; the paper's maps were small enough to be F x G ROIs already).**
The ROI grid is pooled by an integer factor ``s`` (ROIs per observation cell edge), the
same on both axes so shapes keep their aspect ratio:

* default: the whole ROI grid of the current map, ``s = max(1, ceil(rows / F),
  ceil(cols / G))``, placed at observation cell (0, 0) (the map's origin corner) and
  padded with "unknown" (M_d = -1, M_v = M_p = 0) up to F x G;
* ``window=(x_min, y_min, x_max, y_max)`` (m, along the grid axes -- the world axes for
  the usual yaw-0 grid): the observation covers that fixed box for the whole run (its low
  corner snapped down to the ROI lattice), whatever the grid's current extent.

Pooling takes the maximum of each ``s x s`` block: M_d keeps 1 (wall) over 0 (free) over
-1 (unknown) so thin walls survive; M_v is "any ROI visited". With ``s = 1`` the channels
are the ROI maps themselves. The observation is row-major like the grid: row ``f`` along
y, column ``g`` along x.

**Action transform.** A normalised action ``a = (x', y')`` in ``[-1, 1]^2``: ``x'`` runs
along the columns (G, the grid's x axis), ``y'`` along the rows (F, y); ``-1`` is the
outer edge of cell 0 and ``+1`` the outer edge of the last cell:
``world = origin + R(yaw) [(x' + 1) / 2 * G * cell_m, (y' + 1) / 2 * F * cell_m]``,
and :meth:`ObservationFrame.world_to_obs` is its exact inverse (no clipping either way).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.structure.errors import StructureError
from maslam.structure.partition import RoiLattice


@dataclass(frozen=True, eq=False)
class ObservationFrame:
    """Where the F x G observation lies in the world.

    ``origin``: world pose ``[x, y, yaw]`` of the outer corner of observation cell
    (row 0, col 0); ``cell_m``: its edge (m) = ``scale * n * r``; ``rows``/``cols``: F, G;
    ``scale``: ROIs per cell edge; ``roi_offset``: ROI index ``(p, q)`` of the first ROI
    of cell (0, 0) in the current ROI grid (may be negative or beyond it with a window).
    """

    origin: NDArray[np.float64]
    cell_m: float
    rows: int
    cols: int
    scale: int
    roi_offset: tuple[int, int]

    @property
    def size_m(self) -> tuple[float, float]:
        """Extent ``(width along x, height along y)`` in metres."""
        return (self.cols * self.cell_m, self.rows * self.cell_m)

    def _to_world(self, u: NDArray, v: NDArray) -> NDArray[np.float64]:
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        return np.column_stack([self.origin[0] + c * u - s * v, self.origin[1] + s * u + c * v])

    def _to_local(self, xy: ArrayLike) -> tuple[NDArray, NDArray, bool]:
        p = np.asarray(xy, dtype=np.float64)
        single = p.ndim == 1
        p = p.reshape(-1, 2)
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        dx, dy = p[:, 0] - self.origin[0], p[:, 1] - self.origin[1]
        return c * dx + s * dy, -s * dx + c * dy, single

    def obs_to_world(self, a: ArrayLike) -> NDArray[np.float64]:
        """Normalised action ``(2,)`` or ``(N, 2)`` ``[x', y']`` to world ``[x, y]`` (m)."""
        q = np.asarray(a, dtype=np.float64)
        single = q.ndim == 1
        q = q.reshape(-1, 2)
        if not np.all(np.isfinite(q)):
            raise StructureError(f"obs_to_world: action must be finite, got {q.tolist()}")
        w, h = self.size_m
        out = self._to_world((q[:, 0] + 1.0) * 0.5 * w, (q[:, 1] + 1.0) * 0.5 * h)
        return out[0] if single else out

    def world_to_obs(self, xy: ArrayLike) -> NDArray[np.float64]:
        """World ``[x, y]`` (m) to the normalised ``[x', y']`` (inverse of obs_to_world)."""
        u, v, single = self._to_local(xy)
        w, h = self.size_m
        out = np.column_stack([2.0 * u / w - 1.0, 2.0 * v / h - 1.0])
        return out[0] if single else out

    def world_to_cell(self, xy: ArrayLike) -> NDArray[np.int64]:
        """World points to observation cells ``[g (col), f (row)]`` (not clipped)."""
        u, v, single = self._to_local(xy)
        out = np.column_stack([np.floor(u / self.cell_m), np.floor(v / self.cell_m)])
        out = out.astype(np.int64)
        return out[0] if single else out

    def cell_to_world(self, gf: ArrayLike) -> NDArray[np.float64]:
        """Observation cells ``[g, f]`` to the world coordinates of their centres."""
        q = np.asarray(gf, dtype=np.float64)
        single = q.ndim == 1
        q = q.reshape(-1, 2) + 0.5
        out = self._to_world(q[:, 0] * self.cell_m, q[:, 1] * self.cell_m)
        return out[0] if single else out


def make_frame(
    lattice: RoiLattice,
    rows: int,
    cols: int,
    window: tuple[float, float, float, float] | None = None,
    *,
    centre: ArrayLike | None = None,
    centre_scale: int = 2,
) -> ObservationFrame:
    """The observation frame of ``lattice`` (whole map), of a fixed world ``window``, or
    centred on the world point ``centre`` (m) at exactly ``centre_scale`` ROIs per cell.

    With ``centre`` the window is ``centre_scale * cols`` x ``centre_scale * rows`` ROIs
    along the lattice's axes, its corner on the ROI lattice, and ``centre`` within half
    an ROI of its middle (``window`` must then be ``None``).
    """
    if centre is not None:
        if window is not None:
            raise StructureError("make_frame: give a window or a centre, not both")
        if centre_scale < 1:
            raise StructureError(f"centre_scale must be >= 1, got {centre_scale}")
        p = np.asarray(centre, dtype=np.float64).reshape(-1)
        if p.shape[0] < 2 or not np.all(np.isfinite(p[:2])):
            raise StructureError(f"make_frame: centre must be 2 finite numbers, got {centre!r}")
        u, v = _lattice_uv(lattice, p[None, :2])
        p0 = round(float(u[0]) - 0.5 * centre_scale * cols)
        q0 = round(float(v[0]) - 0.5 * centre_scale * rows)
        return _frame(lattice, rows, cols, centre_scale, p0, q0)
    if window is None:
        r_rows, r_cols = lattice.shape
        p0 = q0 = 0
    else:
        w = np.asarray(window, dtype=np.float64).reshape(-1)
        if w.shape != (4,) or not np.all(np.isfinite(w)) or w[2] <= w[0] or w[3] <= w[1]:
            raise StructureError(
                f"window must be finite (x_min, y_min, x_max, y_max) with max > min, got {window}"
            )
        u, v = _lattice_uv(lattice, np.array([[w[0], w[1]], [w[2], w[3]]]))
        p0, q0 = math.floor(u.min() + 1e-9), math.floor(v.min() + 1e-9)
        r_cols = max(1, math.ceil(u.max() - 1e-9) - p0)
        r_rows = max(1, math.ceil(v.max() - 1e-9) - q0)
    scale = max(1, math.ceil(r_rows / rows), math.ceil(r_cols / cols))
    return _frame(lattice, rows, cols, scale, p0, q0)


def _lattice_uv(lattice: RoiLattice, xy: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """World points ``(N, 2)`` (m) in the lattice's axes (yaw of the grid), in ROI units
    from its origin corner."""
    c, s = math.cos(lattice.origin[2]), math.sin(lattice.origin[2])
    d = xy - lattice.origin[:2]
    return (c * d[:, 0] + s * d[:, 1]) / lattice.roi_m, (-s * d[:, 0] + c * d[:, 1]) / lattice.roi_m


def _frame(
    lattice: RoiLattice, rows: int, cols: int, scale: int, p0: int, q0: int
) -> ObservationFrame:
    """The frame of ``rows x cols`` cells of ``scale`` ROIs whose first ROI is ``(p0, q0)``."""
    roi_m = lattice.roi_m
    c, s = math.cos(lattice.origin[2]), math.sin(lattice.origin[2])
    u0, v0 = p0 * roi_m, q0 * roi_m
    origin = np.array(
        [
            lattice.origin[0] + c * u0 - s * v0,
            lattice.origin[1] + s * u0 + c * v0,
            lattice.origin[2],
        ]
    )
    return ObservationFrame(
        origin=origin,
        cell_m=scale * roi_m,
        rows=rows,
        cols=cols,
        scale=scale,
        roi_offset=(p0, q0),
    )


def pool(roi_map: NDArray, frame: ObservationFrame, fill: float) -> NDArray:
    """Max-pool an ROI map ``(rows, cols)`` into the frame's ``(F, G)``; outside is ``fill``."""
    s = frame.scale
    big_r, big_c = frame.rows * s, frame.cols * s
    canvas = np.full((big_r, big_c), fill, dtype=roi_map.dtype)
    p0, q0 = frame.roi_offset
    h, w = roi_map.shape
    # overlap of the ROI map [0, h) x [0, w) with the canvas window [q0, q0+big_r) x ...
    qa, qb = max(0, q0), min(h, q0 + big_r)
    pa, pb = max(0, p0), min(w, p0 + big_c)
    if qb > qa and pb > pa:
        canvas[qa - q0 : qb - q0, pa - p0 : pb - p0] = roi_map[qa:qb, pa:pb]
    if s == 1:
        return canvas
    return canvas.reshape(frame.rows, s, frame.cols, s).max(axis=(1, 3))
