"""Deterministic shortest paths on the traversable cells (compiled grid Dijkstra).

The graph joins each traversable cell to its 8 neighbours (edge length: the distance between
the cell centres); a diagonal step needs both orthogonal neighbours traversable, so a path
never clips an inflated corner. The result is the optimal 8-connected path, the reference
that the sampling planners are measured against, and the planner of last resort.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from maslam.planning import _kernels
from maslam.planning.costmap import Costmap


def grid_shortest_path(
    cm: Costmap, start_ij: NDArray[np.int64], goal_ij: NDArray[np.int64]
) -> NDArray[np.int64] | None:
    """Cells ``(K, 2)`` ``[i, j]`` of the shortest 8-connected path, or ``None``.

    Both cells must be traversable; ``None`` when no path joins them.
    """
    t = cm.traversable
    si, sj = int(start_ij[0]), int(start_ij[1])
    gi, gj = int(goal_ij[0]), int(goal_ij[1])
    h, w = t.shape
    if not (0 <= si < w and 0 <= sj < h and 0 <= gi < w and 0 <= gj < h):
        return None
    if not (t[sj, si] and t[gj, gi]):
        return None
    if (si, sj) == (gi, gj):
        return np.asarray([[si, sj]], dtype=np.int64)
    # A bounded search first (most queries are local), the full one if it falls short.
    eu = cm.resolution * math.hypot(gi - si, gj - sj)
    dist, pred = _kernels.grid_dijkstra(t, si, sj, cm.resolution, gi, gj, 2.0 * eu + 5.0)
    if not np.isfinite(dist[gj, gi]):
        dist, pred = _kernels.grid_dijkstra(t, si, sj, cm.resolution, gi, gj, np.inf)
    if not np.isfinite(dist[gj, gi]):
        return None
    flat = pred.ravel()
    chain = [gj * w + gi]
    start = sj * w + si
    while chain[-1] != start:
        chain.append(int(flat[chain[-1]]))
    chain.reverse()
    jj, ii = np.divmod(np.asarray(chain, dtype=np.int64), w)
    return np.column_stack([ii, jj]).astype(np.int64)


def path_cost_field(cm: Costmap, start_ij: NDArray[np.int64]) -> NDArray[np.float64]:
    """Shortest 8-connected path cost (m) from cell ``start_ij`` ``[i, j]`` to every cell
    (``inf`` where none, and everywhere when the start cell is not traversable): one
    Dijkstra sweep, e.g. for an explorer that scores many candidate targets at once."""
    dist, _ = _kernels.grid_dijkstra(
        cm.traversable, int(start_ij[0]), int(start_ij[1]), cm.resolution, -1, -1, np.inf
    )
    return dist


def polyline_length(path: NDArray[np.float64]) -> float:
    """Length (m) of a polyline ``(N, 2)``."""
    if len(path) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))


def string_pull_local(cm: Costmap, pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Shortcut a valid grid-frame polyline ``(N, 2)`` (m): from each kept vertex jump to
    the farthest vertex that is directly reachable by a valid segment."""
    if len(pts) <= 2:
        return pts
    out = [pts[0]]
    i = 0
    n = len(pts)
    while i < n - 1:
        # Coarse-to-fine: take the farthest j found by extending while valid, doubling.
        step = 1
        j = i + 1
        while True:
            k = min(i + step * 2, n - 1)
            if k == j or not cm.segment_valid_local(pts[i], pts[k]):
                break
            j = k
            step *= 2
            if j == n - 1:
                break
        # linear refine past j
        while j + 1 < n and cm.segment_valid_local(pts[i], pts[j + 1]):
            j += 1
        out.append(pts[j])
        i = j
    return np.asarray(out)
