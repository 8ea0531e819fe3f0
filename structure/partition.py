"""Discretised map partitioning (paper eq. M_d), boundary ROIs and the pose mask M_p.

The grid is split into ``n x n`` ROIs. Cell classes follow the grid's own thresholds:
occupied ``v >= grid.occupied_threshold``, free ``0 <= v < grid.free_threshold``, and
every other cell (``-1`` and the "uncertain" values in between) counts as unknown, so
``C_o + C_f + C_u = n^2`` in every ROI.

**Partial ROIs / sizes that are not a multiple of n.** The grid is padded with unknown
cells up to whole ROIs (on the high side, and on the low side by the lattice offset when
a :class:`~maslam.structure.state.StructureState` anchors the lattice to an earlier grid).
A partial ROI at the border is therefore classified with its missing cells counted as
unknown -- which is what they are: nobody has seen past the edge of a SLAM grid. Nothing
is cropped, so every known cell belongs to exactly one ROI.

ROI maps are ``[row, col]`` arrays, row ``q`` along the grid's y axis and column ``p``
along x, like ``OccupancyGrid.data``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.slam.grid import OccupancyGrid


@dataclass(frozen=True, eq=False)
class RoiLattice:
    """Geometry of the ROI partition of one grid.

    ``origin``: world pose ``[x, y, yaw]`` of the outer corner of ROI ``(row 0, col 0)``
    (the grid origin moved back by the low-side padding); ``roi_m = n * resolution``;
    ``pad_lo = (cols, rows)`` of unknown padding before the grid's first column/row;
    ``index0 = (I, J)`` world-lattice index of ROI (0, 0) (used by M_v); ``shape`` the ROI
    rows and columns.
    """

    n: int
    resolution: float
    origin: NDArray[np.float64]
    pad_lo: tuple[int, int]
    index0: tuple[int, int]
    shape: tuple[int, int]

    @property
    def roi_m(self) -> float:
        return self.n * self.resolution

    def roi_to_world(self, pq: ArrayLike, anchor: str = "centre") -> NDArray[np.float64]:
        """ROI indices ``(K, 2)`` as ``[p (col), q (row)]`` to world points ``(K, 2)``.

        ``anchor="corner"`` is the paper's formula ``x = x_origin + n p r``,
        ``y = y_origin + n q r``; ``"centre"`` adds half an ROI on each axis.
        """
        q = np.asarray(pq, dtype=np.float64).reshape(-1, 2)
        off = 0.5 if anchor == "centre" else 0.0
        u = (q[:, 0] + off) * self.roi_m
        v = (q[:, 1] + off) * self.roi_m
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        return np.column_stack([self.origin[0] + c * u - s * v, self.origin[1] + s * u + c * v])

    def world_to_roi(self, xy: ArrayLike) -> NDArray[np.int64]:
        """World points ``(K, 2)`` to ROI indices ``[p, q]`` (not clipped)."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        dx, dy = p[:, 0] - self.origin[0], p[:, 1] - self.origin[1]
        u = (c * dx + s * dy) / self.roi_m
        v = (-s * dx + c * dy) / self.roi_m
        return np.column_stack([np.floor(u), np.floor(v)]).astype(np.int64)


def make_lattice(grid: OccupancyGrid, n: int, offset: tuple[int, int] = (0, 0)) -> RoiLattice:
    """The lattice of ``grid`` whose origin lies ``offset`` cells (along the grid axes) from
    the anchor of the world-anchored lattice (``(0, 0)``: the grid's own origin)."""
    di, dj = offset
    pi, pj = di % n, dj % n
    rows = -(-(grid.height + pj) // n)
    cols = -(-(grid.width + pi) // n)
    c, s = math.cos(grid.origin[2]), math.sin(grid.origin[2])
    u, v = -pi * grid.resolution, -pj * grid.resolution
    origin = np.array(
        [grid.origin[0] + c * u - s * v, grid.origin[1] + s * u + c * v, grid.origin[2]]
    )
    return RoiLattice(
        n=n,
        resolution=grid.resolution,
        origin=origin,
        pad_lo=(pi, pj),
        index0=((di - pi) // n, (dj - pj) // n),
        shape=(rows, cols),
    )


def roi_counts(
    grid: OccupancyGrid, lattice: RoiLattice
) -> tuple[NDArray[np.int32], NDArray[np.int32], NDArray[np.int32]]:
    """Per-ROI counts ``(C_o, C_f, C_u)``, each ``(rows, cols)`` int32; padding is unknown."""
    n = lattice.n
    rows, cols = lattice.shape
    pi, pj = lattice.pad_lo
    d = grid.data
    # one code per cell: occupied 1, free 2**shift, unknown/padding 0; a block sum then
    # holds C_o in its low ``shift`` bits and C_f above them (C_o <= n^2 < 2**shift)
    shift = (n * n).bit_length()
    code_t = np.uint8 if shift < 8 else np.uint32
    acc_t = np.uint16 if n * n * ((1 << shift) + 1) < (1 << 16) else np.uint64
    code = np.zeros((rows * n, cols * n), dtype=code_t)
    inner = code[pj : pj + grid.height, pi : pi + grid.width]
    inner[...] = (d >= grid.occupied_threshold).view(np.uint8)
    free_cells = ((d >= 0) & (d < grid.free_threshold)).view(np.uint8).astype(code_t)
    inner += free_cells << code_t(shift)
    s = code.reshape(rows * n, cols, n).sum(axis=2, dtype=acc_t)
    s = s.reshape(rows, n, cols).sum(axis=1, dtype=acc_t)
    occ = (s & acc_t((1 << shift) - 1)).astype(np.int32)
    free = (s >> acc_t(shift)).astype(np.int32)
    unk = (n * n - occ - free).astype(np.int32)
    return occ, free, unk


def classify(
    c_o: NDArray[np.int32],
    c_f: NDArray[np.int32],
    c_u: NDArray[np.int32],
    n: int,
    alpha: float,
    beta: float,
) -> NDArray[np.int8]:
    """Paper eq. (M_d): 1 if ``C_o >= alpha n^2``; 0 if ``C_f >= beta C_u``; else -1."""
    occupied = c_o >= alpha * n * n
    free = c_f >= beta * c_u
    return np.where(occupied, 1, np.where(free, 0, -1)).astype(np.int8)


def boundary_mask(
    c_o: NDArray[np.int32], c_f: NDArray[np.int32], c_u: NDArray[np.int32]
) -> NDArray[np.bool_]:
    """Boundary ROIs: no occupied cell, at least one free and at least one unknown cell."""
    return (c_o == 0) & (c_f > 0) & (c_u > 0)


def chebyshev_mask(shape: tuple[int, int], centre_pq: tuple[int, int], radius: int) -> NDArray:
    """``(rows, cols)`` bool: cells ``[q, p]`` with ``max(|p - p_r|, |q - q_r|) <= radius``.

    The centre may lie outside the map (the mask is then the part of the square inside).
    """
    rows, cols = shape
    p_r, q_r = centre_pq
    in_cols = np.abs(np.arange(cols) - p_r) <= radius
    in_rows = np.abs(np.arange(rows) - q_r) <= radius
    return in_rows[:, None] & in_cols[None, :]
