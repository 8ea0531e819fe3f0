"""Deterministic shortest paths on the traversable cells (scipy Dijkstra).

The graph joins each traversable cell to its 8 neighbours (edge length: the distance between
the cell centres); a diagonal step needs both orthogonal neighbours traversable, so a path
never clips an inflated corner. The result is the optimal 8-connected path, the reference
that the sampling planners are measured against, and the planner of last resort.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from maslam.planning.costmap import Costmap


def _graph(cm: Costmap) -> tuple[csr_matrix, NDArray[np.int64]]:
    """The (cached) undirected cell graph and the node id of each cell (-1: none)."""
    if "graph" in cm.cache:
        return cm.cache["graph"]
    t = cm.traversable
    node = np.full(t.shape, -1, dtype=np.int64)
    node[t] = np.arange(int(t.sum()))
    res = cm.resolution
    rows: list[NDArray[np.int64]] = []
    cols: list[NDArray[np.int64]] = []
    costs: list[NDArray[np.float64]] = []

    def add(mask: NDArray[np.bool_], a: NDArray[np.int64], b: NDArray[np.int64], c: float):
        rows.append(a[mask])
        cols.append(b[mask])
        costs.append(np.full(int(mask.sum()), c))

    # right (i+1), up (j+1), up-right, up-left
    add(t[:, :-1] & t[:, 1:], node[:, :-1], node[:, 1:], res)
    add(t[:-1, :] & t[1:, :], node[:-1, :], node[1:, :], res)
    d = res * math.sqrt(2.0)
    ur = t[:-1, :-1] & t[1:, 1:] & t[:-1, 1:] & t[1:, :-1]
    add(ur, node[:-1, :-1], node[1:, 1:], d)
    add(ur, node[:-1, 1:], node[1:, :-1], d)
    n = int(t.sum())
    r = np.concatenate(rows) if rows else np.zeros(0, np.int64)
    c = np.concatenate(cols) if cols else np.zeros(0, np.int64)
    v = np.concatenate(costs) if costs else np.zeros(0)
    g = coo_matrix((v, (r, c)), shape=(n, n)).tocsr()
    cm.cache["graph"] = (g, node)
    return g, node


def grid_shortest_path(
    cm: Costmap, start_ij: NDArray[np.int64], goal_ij: NDArray[np.int64]
) -> NDArray[np.int64] | None:
    """Cells ``(K, 2)`` ``[i, j]`` of the shortest 8-connected path, or ``None``.

    Both cells must be traversable; ``None`` when no path joins them.
    """
    g, node = _graph(cm)
    s = int(node[start_ij[1], start_ij[0]])
    e = int(node[goal_ij[1], goal_ij[0]])
    if s < 0 or e < 0:
        return None
    if s == e:
        return np.asarray([start_ij], dtype=np.int64)
    # A bounded search first (most queries are local), the full one if it falls short.
    eu = cm.resolution * float(np.hypot(*(np.asarray(goal_ij) - np.asarray(start_ij))))
    dist, pred = dijkstra(
        g, directed=False, indices=s, return_predecessors=True, limit=2.0 * eu + 5.0
    )
    if not np.isfinite(dist[e]):
        dist, pred = dijkstra(g, directed=False, indices=s, return_predecessors=True)
    if not np.isfinite(dist[e]):
        return None
    chain = [e]
    while chain[-1] != s:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    ids = np.asarray(chain, dtype=np.int64)
    flat = np.flatnonzero(cm.traversable.ravel())[ids]
    jj, ii = np.divmod(flat, cm.traversable.shape[1])
    return np.column_stack([ii, jj]).astype(np.int64)


def path_cost_field(cm: Costmap, start_ij: NDArray[np.int64]) -> NDArray[np.float64]:
    """Shortest 8-connected path cost (m) from cell ``start_ij`` ``[i, j]`` to every cell
    (``inf`` where none, and everywhere when the start cell is not traversable): one
    Dijkstra sweep, e.g. for an explorer that scores many candidate targets at once."""
    g, node = _graph(cm)
    out = np.full(cm.traversable.shape, np.inf)
    s = int(node[start_ij[1], start_ij[0]])
    if s >= 0:
        out[cm.traversable] = dijkstra(g, directed=False, indices=s)
    return out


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
