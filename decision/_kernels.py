"""Compiled grid loops of the explorers (numba, cached on disk)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def grow_labels(labels: np.ndarray, passable: np.ndarray, steps: int) -> np.ndarray:
    """Grow the labelled cells (``> 0``) up to ``steps`` 4-connected steps through
    ``passable`` cells; each reached cell takes the label of the source that reaches it
    first (breadth-first, sources in raster order), 0 elsewhere.

    The reached set equals ``scipy.ndimage.binary_dilation(labels > 0, 4-connected,
    iterations=steps, mask=passable)``.
    """
    h, w = labels.shape
    out = np.zeros((h, w), dtype=np.int32)
    dist = np.full((h, w), -1, dtype=np.int64)
    queue = np.empty(h * w, dtype=np.int64)
    head = 0
    tail = 0
    for j in range(h):
        for i in range(w):
            if labels[j, i] > 0:
                out[j, i] = labels[j, i]
                dist[j, i] = 0
                queue[tail] = j * w + i
                tail += 1
    while head < tail:
        k = queue[head]
        head += 1
        j, i = k // w, k % w
        d = dist[j, i]
        if d >= steps:
            continue
        for n in range(4):
            nj = j + (1 if n == 0 else -1 if n == 1 else 0)
            ni = i + (1 if n == 2 else -1 if n == 3 else 0)
            if 0 <= nj < h and 0 <= ni < w and dist[nj, ni] < 0 and passable[nj, ni]:
                dist[nj, ni] = d + 1
                out[nj, ni] = out[j, i]
                queue[tail] = nj * w + ni
                tail += 1
    return out


@njit(cache=True, nogil=True)
def count_seen_unknown(
    px: float,
    py: float,
    steps: np.ndarray,
    dirs: np.ndarray,
    ranges: np.ndarray,
    ox: float,
    oy: float,
    c: float,
    s: float,
    res: float,
    width: int,
    height: int,
    unknown: np.ndarray,
    stamp: np.ndarray,
    tag: int,
) -> int:
    """The number of distinct unknown cells that beams from ``(px, py)`` (world m) cross
    before their first wall: beam ``b`` runs along ``dirs[b]`` (unit vectors) and is
    sampled at the increasing distances ``steps`` (m) below ``ranges[b]`` (m).

    Samples map to cells as :meth:`maslam.slam.grid.OccupancyGrid.world_to_cell` does
    (origin ``(ox, oy)``, ``c``/``s`` the cosine and sine of its yaw, resolution ``res``)
    with the same arithmetic, so the count equals the vectorised sampling's. ``unknown``
    is the grid's flat unknown mask; ``stamp`` (flat, one entry per cell) marks the cells
    counted with ``tag``, which must differ from every value already in it.
    """
    n = 0
    for b in range(dirs.shape[0]):
        r = ranges[b]
        ux = dirs[b, 0]
        uy = dirs[b, 1]
        for k in range(steps.shape[0]):
            t = steps[k]
            if not t < r:
                break
            dx = (px + t * ux) - ox
            dy = (py + t * uy) - oy
            fi = np.floor((c * dx + s * dy) / res)
            fj = np.floor((-s * dx + c * dy) / res)
            if fi < 0 or fi >= width or fj < 0 or fj >= height:
                continue
            idx = int(fj) * width + int(fi)
            if stamp[idx] != tag:
                stamp[idx] = tag
                if unknown[idx]:
                    n += 1
    return n


@njit(cache=True, nogil=True)
def near_reachable(
    reachable: np.ndarray,
    cells: np.ndarray,
    xy: np.ndarray,
    r: int,
    ox: float,
    oy: float,
    c: float,
    s: float,
    res: float,
    radius2: float,
) -> np.ndarray:
    """Per point ``xy[k]`` (world m) in cell ``cells[k]`` (``[i, j]``): a ``reachable``
    cell (``(H, W)`` bool) within ``r`` cells of it whose centre lies within
    ``sqrt(radius2)`` m. Cell centres are computed as
    :meth:`maslam.slam.grid.OccupancyGrid.cell_to_world` does (origin ``(ox, oy)``,
    ``c``/``s`` cosine and sine of its yaw, resolution ``res``), with the same arithmetic.
    """
    h, w = reachable.shape
    n = cells.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        i = cells[k, 0]
        j = cells[k, 1]
        i0 = max(0, i - r)
        i1 = min(w, i + r + 1)
        j0 = max(0, j - r)
        j1 = min(h, j + r + 1)
        px = xy[k, 0]
        py = xy[k, 1]
        found = False
        for jj in range(j0, j1):
            for ii in range(i0, i1):
                if not reachable[jj, ii]:
                    continue
                u = (ii + 0.5) * res
                v = (jj + 0.5) * res
                dx = (ox + c * u - s * v) - px
                dy = (oy + s * u + c * v) - py
                if dx * dx + dy * dy <= radius2:
                    found = True
                    break
            if found:
                break
        out[k] = found
    return out
