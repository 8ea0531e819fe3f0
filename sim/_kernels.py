"""Compiled inner loop of the exact shape lidar (numba, cached on disk).

:class:`maslam.sim.raycast.ShapeRaycaster` selects the shapes near the sensor; this
kernel intersects every beam with them, one beam and shape at a time, with the same
arithmetic as a vectorised slab test (so the ranges are the same to float precision)
and none of its ``(beams, shapes)`` temporaries. Units: metres, radians, world frame.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
            if ux == 0.0:
                inside = abs(ox[k]) <= hx[k]
                lo_x = -inf if inside else inf
                hi_x = inf if inside else -inf
            else:
                ix = 1.0 / ux
                t1 = (-hx[k] - ox[k]) * ix
                t2 = (hx[k] - ox[k]) * ix
                lo_x = min(t1, t2)
                hi_x = max(t1, t2)
            if uy == 0.0:
                inside = abs(oy[k]) <= hy[k]
                lo_y = -inf if inside else inf
                hi_y = inf if inside else -inf
            else:
                iy = 1.0 / uy
                t1 = (-hy[k] - oy[k]) * iy
                t2 = (hy[k] - oy[k]) * iy
                lo_y = min(t1, t2)
                hi_y = max(t1, t2)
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
