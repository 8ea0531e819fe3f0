"""Compiled inner loop of the exact shape lidar (numba, cached on disk).

:class:`maslam.sim.raycast.ShapeRaycaster` selects the shapes near the sensor; this
kernel intersects every beam with them, one beam and shape at a time, with the same
arithmetic as a vectorised slab test (so the ranges are the same to float precision)
and none of its ``(beams, shapes)`` temporaries. Units: metres, radians, world frame.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _slab(u: float, o: float, h: float) -> tuple[float, float]:
    """Ray parameters ``(t_enter, t_leave)`` of the slab ``|x| <= h`` for a ray from
    ``o`` with direction component ``u`` (parallel: inside for all t, or never)."""
    if u == 0.0:
        inside = abs(o) <= h
        return (-np.inf, np.inf) if inside else (np.inf, -np.inf)
    iu = 1.0 / u
    t1 = (-h - o) * iu
    t2 = (h - o) * iu
    return min(t1, t2), max(t1, t2)


@njit(cache=True, nogil=True, error_model="numpy")
def cast_shapes(
    px: float,
    py: float,
    th: np.ndarray,
    ox: np.ndarray,
    oy: np.ndarray,
    cb: np.ndarray,
    sb: np.ndarray,
    hx: np.ndarray,
    hy: np.ndarray,
    circles: np.ndarray,
    max_range: float,
) -> np.ndarray:
    """Range of each beam (heading ``th``, world rad) from ``(px, py)`` to the nearest shape.

    Boxes: the sensor ``(ox, oy)`` in each box's frame, the box frame's ``cos/sin``
    (``cb``, ``sb``) and half sizes ``(hx, hy)``; circles ``(C, 3)`` ``[cx, cy, r]``.
    A sensor inside a shape sees it at 0; ``inf`` where nothing lies within
    ``max_range``.
    """
    nb = th.shape[0]
    out = np.empty(nb, dtype=np.float32)
    inf = np.inf
    for b in range(nb):
        dx = np.cos(th[b])
        dy = np.sin(th[b])
        best = inf
        for k in range(ox.shape[0]):
            ux = dx * cb[k] + dy * sb[k]
            uy = -dx * sb[k] + dy * cb[k]
            lo_x, hi_x = _slab(ux, ox[k], hx[k])
            lo_y, hi_y = _slab(uy, oy[k], hy[k])
            t_in = max(lo_x, lo_y)
            t_out = min(hi_x, hi_y)
            if t_out >= t_in and t_out >= 0.0:
                t = max(t_in, 0.0)
                if t < best:
                    best = t
        for k in range(circles.shape[0]):
            rx = circles[k, 0] - px
            ry = circles[k, 1] - py
            r = circles[k, 2]
            proj = dx * rx + dy * ry
            d2 = rx * rx + ry * ry - proj * proj
            half = np.sqrt(max(r * r - d2, 0.0))
            inside = rx * rx + ry * ry <= r * r
            if d2 <= r * r and (inside or proj - half >= 0.0):
                t = 0.0 if inside else proj - half
                if t < best:
                    best = t
        out[b] = np.float32(inf) if best > max_range else np.float32(best)
    return out


@njit(cache=True, nogil=True, inline="always")
def _axis_start(u: float, c0: int, d: float) -> tuple[int, float, float]:
    """One axis of a grid traversal from ``u`` (cell units, in cell ``c0``) along the
    direction component ``d``: ``(step, t per cell, t of the first cell boundary)``."""
    if abs(d) <= 1e-12:
        return 0, np.inf, np.inf
    if d > 0:
        return 1, 1.0 / d, (c0 + 1 - u) / d
    return -1, -1.0 / d, (c0 - u) / d


@njit(cache=True, nogil=True)
def cast_grid(occ: np.ndarray, ux: float, uy: float, th: np.ndarray, t_max: float) -> np.ndarray:
    """Exact grid traversal (Amanatides-Woo) of beams from ``(ux, uy)`` (cell units).

    ``occ`` ``(H, W)`` bool, ``th`` beam angles in the grid frame (rad), ``t_max`` the
    range limit in cells. Returns the distance (cells) at which each beam enters its
    first occupied cell, ``inf`` if none within ``t_max``. Cells outside ``occ`` are
    free. The sensor's own cell is not tested (the caller handles a sensor inside an
    occupied cell).
    """
    h, w = occ.shape
    n = th.shape[0]
    out = np.full(n, np.inf)
    i0 = int(np.floor(ux))
    j0 = int(np.floor(uy))
    for b in range(n):
        dx = np.cos(th[b])
        dy = np.sin(th[b])
        i, j = i0, j0
        si, tdx, tx = _axis_start(ux, i0, dx)
        sj, tdy, ty = _axis_start(uy, j0, dy)
        while True:
            if tx < ty:
                t = tx
                tx += tdx
                i += si
            else:
                t = ty
                ty += tdy
                j += sj
            if t > t_max:
                break
            if 0 <= i < w and 0 <= j < h and occ[j, i]:
                out[b] = t
                break
    return out
