"""Compiled inner loops of the grid planner (numba, cached on disk).

They see plain arrays in cell units: ``trav`` is the costmap's ``(H, W)`` traversable
mask indexed ``[j, i]``; frames and metres are the caller's
(:mod:`maslam.planning.costmap`, :mod:`maslam.planning.grid_search`).
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _free(trav: np.ndarray, i: int, j: int) -> bool:
    h, w = trav.shape
    return 0 <= i < w and 0 <= j < h and trav[j, i]


@njit(cache=True, nogil=True)
def walk_clear(trav: np.ndarray, u0: float, v0: float, u1: float, v1: float) -> bool:
    """Whether every cell the segment ``(u0, v0) -> (u1, v1)`` (cell units) passes
    through is traversable: exact traversal (Amanatides-Woo); where the segment passes
    exactly through a grid corner, both side cells must be traversable too."""
    i, j = int(np.floor(u0)), int(np.floor(v0))
    i_end, j_end = int(np.floor(u1)), int(np.floor(v1))
    du, dv = u1 - u0, v1 - v0
    si = 1 if du > 0 else -1
    sj = 1 if dv > 0 else -1
    t_du = abs(1.0 / du) if du != 0 else np.inf
    t_dv = abs(1.0 / dv) if dv != 0 else np.inf
    t_u = (((i + 1 - u0) if du > 0 else (u0 - i)) * t_du) if du != 0 else np.inf
    t_v = (((j + 1 - v0) if dv > 0 else (v0 - j)) * t_dv) if dv != 0 else np.inf
    n = abs(i_end - i) + abs(j_end - j) + 2
    for _ in range(n):
        if not _free(trav, i, j):
            return False
        if i == i_end and j == j_end:
            return True
        if t_u < t_v - 1e-9:
            if t_u > 1.0:
                return True
            i += si
            t_u += t_du
        elif t_v < t_u - 1e-9:
            if t_v > 1.0:
                return True
            j += sj
            t_v += t_dv
        else:
            if t_u > 1.0:
                return True
            if not (_free(trav, i + si, j) and _free(trav, i, j + sj)):
                return False
            i += si
            j += sj
            t_u += t_du
            t_v += t_dv
    return True


@njit(cache=True, nogil=True)
def grid_dijkstra(
    trav: np.ndarray, si: int, sj: int, res: float, goal_i: int, goal_j: int, limit: float
):
    """Shortest 8-connected path costs (m) from cell ``(si, sj)`` over traversable cells.

    A step to an orthogonal neighbour costs ``res``, a diagonal one ``res * sqrt(2)``
    and needs both orthogonal cells beside it traversable (no clipped corners). The
    sweep stops when the goal cell (``goal_i >= 0``) is settled or costs exceed
    ``limit``. Returns ``(dist (H, W), pred (H, W))``: ``inf`` / ``-1`` where not
    settled, ``pred`` the flat index ``j * W + i`` of each cell's predecessor.
    """
    h, w = trav.shape
    dist = np.full((h, w), np.inf)
    pred = np.full((h, w), -1, dtype=np.int64)
    done = np.zeros((h, w), dtype=np.bool_)
    if not _free(trav, si, sj):
        return dist, pred
    diag = res * math.sqrt(2.0)
    dist[sj, si] = 0.0
    heap = [(0.0, sj * w + si)]
    while len(heap) > 0:
        d, k = heapq.heappop(heap)
        j, i = k // w, k % w
        if done[j, i]:
            continue
        done[j, i] = True
        if (i == goal_i and j == goal_j) or d > limit:
            break
        for dj in range(-1, 2):
            for di in range(-1, 2):
                if di == 0 and dj == 0:
                    continue
                ni, nj = i + di, j + dj
                if not _free(trav, ni, nj) or done[nj, ni]:
                    continue
                if di != 0 and dj != 0:
                    if not (trav[j, ni] and trav[nj, i]):
                        continue
                    nd = d + diag
                else:
                    nd = d + res
                if nd < dist[nj, ni]:
                    dist[nj, ni] = nd
                    pred[nj, ni] = k
                    heapq.heappush(heap, (nd, nj * w + ni))
    for j in range(h):
        for i in range(w):
            if not done[j, i]:
                dist[j, i] = np.inf
                pred[j, i] = -1
    return dist, pred
