"""Compiled grid loops of the frontier explorer (numba, cached on disk)."""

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
