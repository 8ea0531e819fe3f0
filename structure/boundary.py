"""Dynamic boundary-point processing (paper III-C.3) and the direct-extraction baseline.

From candidate world points ``L'`` (boundary ROIs, or full-resolution frontier cells for
the baseline) to the representative list ``L``:

1. density screening: ``N(l, R)`` = points of ``L'`` within ``R`` (m, inclusive, ``l``
   itself counted); feasible if ``|N(l, R)| >= k``;
2. ``L_b`` = feasible points not within ``exclusion_radius_m`` of a point of Q;
3. ``L_c`` = MeanShift(``L_b``), bandwidth estimated on a random subsample of
   ``bandwidth_samples`` points (the estimate is O(n^2)) and floored at ``min_bandwidth_m``;
   seeds on the bandwidth grid (``bin_seeding``), see :mod:`maslam.structure.meanshift`;
4. ``L`` = for each centroid (strongest first) its nearest point of ``L_b``, duplicates
   removed. A single feasible point is its own cluster; no feasible point gives empty L.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.spatial import cKDTree

from maslam.slam.grid import OccupancyGrid
from maslam.structure.config import StructureParams
from maslam.structure.meanshift import estimate_bandwidth, mean_shift
from maslam.structure.state import StructureState

_EMPTY = np.zeros((0, 2))


@dataclass(frozen=True, eq=False)
class BoundarySets:
    """The intermediate sets, all world metres: ``candidates`` L' ``(N, 2)``, their
    ``neighbour_counts`` ``(N,)`` and ``excluded`` ``(N,)`` flags, ``feasible`` L_b,
    ``centroids`` L_c, ``points`` L, and the MeanShift ``bandwidth`` (m, 0 if not run)."""

    candidates: NDArray[np.float64]
    neighbour_counts: NDArray[np.int64]
    excluded: NDArray[np.bool_]
    feasible: NDArray[np.float64]
    centroids: NDArray[np.float64]
    points: NDArray[np.float64]
    bandwidth: float


def _screen(
    lp: NDArray[np.float64], p: StructureParams, state: StructureState | None
) -> tuple[NDArray[np.int64], NDArray[np.bool_], NDArray[np.bool_]]:
    """Steps 1-2 for points ``lp`` ``(N, 2)``, N > 0: ``(neighbour counts, excluded,
    kept)``, ``kept`` the mask of ``L_b``."""
    counts = np.asarray(
        cKDTree(lp).query_ball_point(lp, p.feasibility_radius_m, return_length=True),
        dtype=np.int64,
    )
    excluded = (
        state.is_excluded(lp)
        if state is not None and len(state.exclusion)
        else np.zeros(len(lp), bool)
    )
    return counts, excluded, (counts >= p.min_neighbours) & ~excluded


def screened_points(
    candidates: NDArray[np.float64],
    params: StructureParams | None = None,
    state: StructureState | None = None,
) -> NDArray[np.float64]:
    """``L_b`` of candidate points ``(N, 2)`` (world m): steps 1-2 only, without the
    MeanShift (:attr:`BoundarySets.feasible` of :func:`process_boundary_points`)."""
    p = params if params is not None else StructureParams()
    lp = np.asarray(candidates, dtype=np.float64).reshape(-1, 2)
    if len(lp) == 0:
        return _EMPTY
    return lp[_screen(lp, p, state)[2]]


def process_boundary_points(
    candidates: NDArray[np.float64],
    params: StructureParams | None = None,
    state: StructureState | None = None,
) -> BoundarySets:
    """Screening, exclusion, MeanShift and nearest proxies of candidate points ``(N, 2)``."""
    p = params if params is not None else StructureParams()
    lp = np.asarray(candidates, dtype=np.float64).reshape(-1, 2)
    n = len(lp)
    if n == 0:
        z = np.zeros(0, dtype=np.int64)
        return BoundarySets(lp, z, z.astype(bool), _EMPTY, _EMPTY, _EMPTY, 0.0)
    counts, excluded, kept = _screen(lp, p, state)
    lb = lp[kept]
    if len(lb) == 0:
        return BoundarySets(lp, counts, excluded, _EMPTY, _EMPTY, _EMPTY, 0.0)
    if len(lb) == 1:
        return BoundarySets(lp, counts, excluded, lb, lb.copy(), lb.copy(), 0.0)
    bw = estimate_bandwidth(
        lb,
        quantile=p.bandwidth_quantile,
        n_samples=p.bandwidth_samples,
        seed=p.bandwidth_seed,
        backend=p.meanshift_backend,
    )
    bw = max(bw, p.min_bandwidth_m)
    lc = mean_shift(
        lb,
        bw,
        bin_seeding=p.bin_seeding,
        max_iter=p.meanshift_max_iter,
        backend=p.meanshift_backend,
    )
    if len(lc) == 0:  # no seed had a point within the bandwidth: every point is a seed
        lc = mean_shift(lb, bw, bin_seeding=False, max_iter=p.meanshift_max_iter)
    _, idx = cKDTree(lb).query(lc, k=1)
    _, first = np.unique(idx, return_index=True)
    points = lb[idx[np.sort(first)]]
    return BoundarySets(lp, counts, excluded, lb, lc, points, float(bw))


def enclosed_unknown(grid: OccupancyGrid, max_area_m2: float) -> NDArray[np.bool_]:
    """Unknown cells in small enclosed pockets: 8-connected unknown components of less
    than ``max_area_m2`` that do not touch the grid's edge.

    Such pockets are typically the inside of a wall or of furniture, whose faces the
    lidar hits but whose inside it never sees: a free cell next to one is not a place
    from which anything new can be seen. (A real unexplored room is a large component.)
    """
    free = grid.free_mask()
    unknown = ~free & ~grid.occupied_mask()
    if max_area_m2 <= 0 or not unknown.any():
        return np.zeros_like(unknown)
    labels, n = ndimage.label(unknown, structure=np.ones((3, 3), dtype=bool))
    area = np.bincount(labels.ravel(), minlength=n + 1) * grid.cell_area_m2
    small = area < max_area_m2
    small[0] = False
    edge = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    small[edge] = False
    return small[labels]


def frontier_mask(
    grid: OccupancyGrid, connectivity: int = 8, *, min_unknown_m2: float = 0.0
) -> NDArray[np.bool_]:
    """Full-resolution frontier cells: free cells with an unknown 4- or 8-neighbour.

    Unknown = neither free nor occupied (as in the ROI counts); outside the grid counts
    as unknown, so free cells on the grid's edge are frontier cells. With
    ``min_unknown_m2`` > 0, unknown cells of enclosed pockets smaller than that
    (:func:`enclosed_unknown`) do not make frontiers.
    """
    free = grid.free_mask()
    unknown = ~free & ~grid.occupied_mask()
    if min_unknown_m2 > 0:
        unknown &= ~enclosed_unknown(grid, min_unknown_m2)
    u = np.pad(unknown, 1, constant_values=True)
    h, w = free.shape
    near = u[0:h, 1 : w + 1] | u[2 : h + 2, 1 : w + 1] | u[1 : h + 1, 0:w] | u[1 : h + 1, 2 : w + 2]
    if connectivity == 8:
        near |= u[0:h, 0:w] | u[0:h, 2 : w + 2] | u[2 : h + 2, 0:w] | u[2 : h + 2, 2 : w + 2]
    return free & near


def frontier_clusters(
    grid: OccupancyGrid, *, min_unknown_m2: float = 0.0
) -> tuple[NDArray[np.int32], NDArray[np.float64]]:
    """8-connected clusters of the frontier cells: ``(labels, sizes_m)``.

    ``labels`` has the grid's shape (0: not a frontier cell, k: cluster k);
    ``sizes_m[k - 1]`` is cluster k's size, its cell count times the resolution (m).
    ``min_unknown_m2``: see :func:`frontier_mask`.
    """
    fm = frontier_mask(grid, min_unknown_m2=min_unknown_m2)
    labels, n = ndimage.label(fm, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel(), minlength=n + 1)[1:] * grid.resolution
    return labels, np.asarray(sizes, dtype=np.float64).reshape(n)


def frontier_points(
    grid: OccupancyGrid, connectivity: int = 8, *, min_unknown_m2: float = 0.0
) -> NDArray[np.float64]:
    """World coordinates ``(M, 2)`` (m) of the centres of the frontier cells
    (``min_unknown_m2``: see :func:`frontier_mask`)."""
    j, i = np.nonzero(frontier_mask(grid, connectivity, min_unknown_m2=min_unknown_m2))
    return grid.cell_to_world(np.column_stack([i, j]))


def _direct_points(grid: OccupancyGrid, p: StructureParams) -> NDArray[np.float64]:
    """The direct extraction's candidate cells L': frontier cells by
    ``p.frontier_connectivity``, pockets under ``p.direct_min_unknown_m2`` left out."""
    return frontier_points(grid, p.frontier_connectivity, min_unknown_m2=p.direct_min_unknown_m2)


def direct_boundary_sets(
    grid: OccupancyGrid,
    params: StructureParams | None = None,
    state: StructureState | None = None,
) -> BoundarySets:
    """The direct-extraction baseline: frontier cells (those next to enclosed pockets
    under ``direct_min_unknown_m2`` left out) + the same screening and MeanShift."""
    p = params if params is not None else StructureParams()
    return process_boundary_points(_direct_points(grid, p), p, state)


def direct_boundary_cells(
    grid: OccupancyGrid,
    params: StructureParams | None = None,
    state: StructureState | None = None,
) -> NDArray[np.float64]:
    """The direct set's screened frontier cells not in Q (its ``L_b``), ``(M, 2)`` world
    metres, without its MeanShift."""
    p = params if params is not None else StructureParams()
    return screened_points(_direct_points(grid, p), p, state)


def direct_boundary_points(
    grid: OccupancyGrid,
    params: StructureParams | None = None,
    state: StructureState | None = None,
) -> NDArray[np.float64]:
    """``L`` of the direct-extraction baseline, ``(K, 2)`` world metres."""
    return direct_boundary_sets(grid, params, state).points
