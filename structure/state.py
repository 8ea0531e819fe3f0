"""Per-run state of the structured map: the visited ROI map M_v and the exclusion set Q.

Both survive the SLAM grid growing or moving its origin between decisions:

* M_v lives on a *world-anchored ROI lattice*: the first grid a state sees fixes the
  lattice (its origin, yaw, resolution and ROI size); later grids are partitioned on the
  same lattice (their origin offset, rounded to whole cells, sets how many unknown
  cells pad their low side) so a visited ROI keeps its index. The lattice grows as needed.
* Q is a list of world points (m) proven unreachable; a point is excluded when it lies
  within ``exclusion_radius_m`` (inclusive) of any point of Q. Q only grows during a run.
"""

from __future__ import annotations

import logging
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from maslam.structure.config import StructureParams
from maslam.structure.errors import StructureError

log = logging.getLogger(__name__)


def _as_points(xy: ArrayLike, what: str) -> NDArray[np.float64]:
    p = np.asarray(xy, dtype=np.float64)
    if p.ndim == 1 and p.shape == (2,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 2:
        raise StructureError(f"{what}: expected world points (2,) or (N, 2), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise StructureError(f"{what}: points must be finite")
    return p


class ExclusionSet:
    """The set Q of unreachable world points (m), matched within ``radius_m``."""

    def __init__(self, radius_m: float = 0.5) -> None:
        if not (math.isfinite(radius_m) and radius_m > 0):
            raise StructureError(f"exclusion radius must be > 0 m, got {radius_m}")
        self.radius_m = float(radius_m)
        self._points = np.zeros((0, 2))
        self._tree: cKDTree | None = None

    @property
    def points(self) -> NDArray[np.float64]:
        """The points of Q, ``(M, 2)`` world metres (a copy)."""
        return self._points.copy()

    def __len__(self) -> int:
        return len(self._points)

    def exclude(self, xy: ArrayLike) -> None:
        """Add one ``(2,)`` or several ``(N, 2)`` unreachable world points to Q."""
        p = _as_points(xy, "ExclusionSet.exclude")
        if len(p):
            self._points = np.vstack([self._points, p])
            self._tree = None
            log.debug("Q: %d point(s) added, %d in total", len(p), len(self._points))

    def is_excluded(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """For each point ``(N, 2)`` (or one ``(2,)``): within ``radius_m`` of a point of Q."""
        p = _as_points(xy, "ExclusionSet.is_excluded")
        if len(self._points) == 0 or len(p) == 0:
            return np.zeros(len(p), dtype=bool)
        if self._tree is None:
            self._tree = cKDTree(self._points)
        d, _ = self._tree.query(p, k=1, distance_upper_bound=self.radius_m * (1 + 1e-12))
        return np.isfinite(d)

    def clear(self) -> None:
        self._points = np.zeros((0, 2))
        self._tree = None


class StructureState:
    """What persists over one exploration run: M_v (world-anchored) and Q.

    ``window``: optional fixed world box ``(x_min, y_min, x_max, y_max)`` (m, grid axes)
    that every observation of the run covers (see :mod:`maslam.structure.frame`).
    """

    def __init__(
        self,
        params: StructureParams | None = None,
        *,
        window: tuple[float, float, float, float] | None = None,
    ) -> None:
        self.params = params if params is not None else StructureParams()
        self.exclusion = ExclusionSet(self.params.exclusion_radius_m)
        self.window = window
        self._anchor: NDArray[np.float64] | None = None  # x, y, yaw of the lattice
        self._resolution: float | None = None
        self._n: int | None = None
        self._visited = np.zeros((0, 0), dtype=bool)  # [J, I] rows along y
        self._v0 = np.zeros(2, dtype=np.int64)  # lattice index (I, J) of _visited[0, 0]

    # ------------------------------------------------------------------- Q
    def exclude(self, xy: ArrayLike) -> None:
        """Add unreachable world points to Q (shortcut of ``self.exclusion.exclude``)."""
        self.exclusion.exclude(xy)

    def is_excluded(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Shortcut of ``self.exclusion.is_excluded``."""
        return self.exclusion.is_excluded(xy)

    # ------------------------------------------------------------------ M_v
    @property
    def anchored(self) -> bool:
        return self._anchor is not None

    @property
    def visited_count(self) -> int:
        """Number of ROIs visited so far in the run."""
        return int(np.count_nonzero(self._visited))

    def reset(self) -> None:
        """Forget M_v, the lattice and Q (a new run)."""
        self.__init__(self.params, window=self.window)  # type: ignore[misc]

    def lattice_offset(
        self, origin: NDArray[np.float64], resolution: float, n: int
    ) -> tuple[int, int]:
        """Offset (cells, along the grid axes) of a grid origin from the lattice anchor.

        The first call anchors the lattice at ``origin``. Raises :class:`StructureError`
        when the resolution, ROI size or yaw differ from the anchored ones.
        """
        if self._anchor is None:
            self._anchor = np.asarray(origin, dtype=np.float64).copy()
            self._resolution = float(resolution)
            self._n = int(n)
            return (0, 0)
        if abs(resolution - float(self._resolution)) > 1e-9 * resolution or n != self._n:
            raise StructureError(
                f"StructureState: grid resolution/ROI size changed from {self._resolution} m/"
                f"{self._n} to {resolution} m/{n}; use a new StructureState for a new map"
            )
        dyaw = math.remainder(float(origin[2] - self._anchor[2]), math.tau)
        if abs(dyaw) > 1e-6:
            raise StructureError(
                f"StructureState: grid origin yaw changed by {dyaw:.3g} rad; M_v cannot be "
                "carried over (use a new StructureState)"
            )
        c, s = math.cos(self._anchor[2]), math.sin(self._anchor[2])
        dx, dy = origin[0] - self._anchor[0], origin[1] - self._anchor[1]
        u, v = (c * dx + s * dy) / resolution, (-s * dx + c * dy) / resolution
        du, dv = round(u), round(v)
        if abs(u - du) > 1e-3 or abs(v - dv) > 1e-3:
            log.warning(
                "grid origin moved by a fraction of a cell (%.3f, %.3f cells); M_v snapped to "
                "the nearest cell",
                u,
                v,
            )
        return (int(du), int(dv))

    def accumulate(self, index0: tuple[int, int], seen: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """OR ``seen`` (ROI rows x cols; lattice index ``index0`` = (I, J) at [0, 0]) into M_v
        and return M_v over the same window (a new array)."""
        rows, cols = seen.shape
        i0, j0 = int(index0[0]), int(index0[1])
        self._grow(i0, j0, i0 + cols, j0 + rows)
        a, b = j0 - int(self._v0[1]), i0 - int(self._v0[0])
        view = self._visited[a : a + rows, b : b + cols]
        view |= seen
        return view.copy()

    def _grow(self, i_lo: int, j_lo: int, i_hi: int, j_hi: int) -> None:
        h, w = self._visited.shape
        if h == 0:
            self._visited = np.zeros((j_hi - j_lo, i_hi - i_lo), dtype=bool)
            self._v0 = np.array([i_lo, j_lo], dtype=np.int64)
            return
        ci, cj = int(self._v0[0]), int(self._v0[1])
        ni, nj = min(ci, i_lo), min(cj, j_lo)
        xi, xj = max(ci + w, i_hi), max(cj + h, j_hi)
        if (ni, nj, xi, xj) == (ci, cj, ci + w, cj + h):
            return
        grown = np.zeros((xj - nj, xi - ni), dtype=bool)
        grown[cj - nj : cj - nj + h, ci - ni : ci - ni + w] = self._visited
        self._visited = grown
        self._v0 = np.array([ni, nj], dtype=np.int64)
