"""The Action Optimization Unit (AOU, paper section III-D).

The policy outputs a raw target anywhere in the observation window. When that target
cannot be driven to -- it lies in **unknown** space, on an **occupied** cell, in the
exclusion set **Q**, or (when a reachability mask is given) outside the robot's
**reachable** free space -- the AOU replaces it by the nearest *feasible* boundary point
of ``L`` (Euclidean distance to the raw target, world metres). A boundary point is
feasible when it is not in Q and, with a reachability mask, a reachable cell lies within
``approach_m`` of it (boundary points sit on the known/unknown interface, so the point
itself is often an unknown cell). A known-free, non-excluded, reachable raw target is
kept (unless ``snap_free``). ``L`` empty means exploration is finished: the result has
no target (``None``).

Pure numpy: no torch, no planner. :class:`ActionOptimizationUnit` wraps
:func:`optimize_action` with the counters the ablation needs and the off switch.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.decision._kernels import near_reachable
from maslam.decision.errors import DecisionError
from maslam.slam.grid import OccupancyGrid

if TYPE_CHECKING:
    from maslam.planning.costmap import Costmap

log = logging.getLogger(__name__)

#: Why the AOU kept or replaced a target.
REASONS = (
    "kept",
    "off",
    "unknown",
    "occupied",
    "excluded",
    "unreachable",
    "outside",
    "free",
    "empty",
)


@dataclass(frozen=True)
class AouResult:
    """``target``: world ``[x, y]`` (m) to navigate to, ``None`` when nothing is left
    (L empty, or no feasible point of L). ``snapped``: the AOU replaced the raw target.
    ``reason``: one of :data:`REASONS` (why the raw target was kept or replaced)."""

    target: NDArray[np.float64] | None
    raw: NDArray[np.float64]
    snapped: bool
    reason: str


def _excluded_fn(q: Any) -> Callable[[NDArray[np.float64]], NDArray[np.bool_]]:
    """``q``: None, an object with ``is_excluded`` (StructureState / ExclusionSet), or
    points ``(M, 2)`` matched within 0.5 m."""
    if q is None:
        return lambda xy: np.zeros(len(xy), dtype=bool)
    if hasattr(q, "is_excluded"):
        return lambda xy: np.asarray(q.is_excluded(xy), dtype=bool).reshape(len(xy))
    pts = np.asarray(q, dtype=np.float64).reshape(-1, 2)

    def fn(xy: NDArray[np.float64]) -> NDArray[np.bool_]:
        if len(pts) == 0:
            return np.zeros(len(xy), dtype=bool)
        d2 = ((xy[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
        return (d2 <= 0.25 + 1e-12).any(axis=1)

    return fn


def _near_reachable(
    grid: OccupancyGrid, reachable: NDArray[np.bool_], xy: NDArray[np.float64], radius_m: float
) -> NDArray[np.bool_]:
    """Per point: a ``reachable`` cell within ``radius_m`` (m) of it."""
    if len(xy) == 0:
        return np.zeros(0, dtype=bool)
    r = max(0, math.ceil(radius_m / grid.resolution))
    cells = grid.world_to_cell(xy)
    ox, oy, yaw = (float(v) for v in grid.origin)
    return near_reachable(
        np.ascontiguousarray(reachable, dtype=bool),
        cells,
        np.ascontiguousarray(xy, dtype=np.float64),
        r,
        ox,
        oy,
        math.cos(yaw),
        math.sin(yaw),
        float(grid.resolution),
        radius_m**2 + 1e-12,
    )


def feasible_mask(
    points: ArrayLike,
    grid: OccupancyGrid,
    exclusion: Any = None,
    *,
    reachable: NDArray[np.bool_] | None = None,
    approach_m: float = 1.0,
) -> NDArray[np.bool_]:
    """Per point of L ``(K, 2)`` (world m): feasible, i.e. not in Q (``exclusion``, as
    :func:`optimize_action` takes it) and, with a ``reachable`` mask, a reachable cell
    within ``approach_m`` (m). The one test of the AOU, the demonstrators and the
    candidates that demonstrations record."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    ok = ~_excluded_fn(exclusion)(pts)
    if reachable is not None:
        ok &= _near_reachable(grid, reachable, pts, approach_m)
    return ok


def optimize_action(
    raw_xy: ArrayLike,
    boundary_points: ArrayLike,
    grid: OccupancyGrid,
    exclusion: Any = None,
    *,
    reachable: NDArray[np.bool_] | None = None,
    approach_m: float = 1.0,
    enabled: bool = True,
    snap_free: bool = False,
) -> AouResult:
    """Snap the raw world target ``raw_xy`` (2,) (m, grid world frame) onto ``L``.

    ``boundary_points``: L ``(K, 2)`` world m. ``exclusion``: Q (``StructureState``,
    ``ExclusionSet``, points ``(M, 2)`` or None). ``reachable``: optional bool mask of the
    grid's shape (cells the robot can reach, e.g. its costmap component). ``approach_m``:
    how close (m) a reachable cell must be to a boundary point for it to be feasible.
    ``enabled=False`` is the ablation: the raw target is returned as is (reason ``off``),
    but an empty L still ends the exploration. ``snap_free=True`` snaps a drivable raw
    target too (reason ``free``): for actions relative to the robot, where a free target
    near the robot explores nothing (:mod:`maslam.decision.actions`).
    """
    raw = np.asarray(raw_xy, dtype=np.float64).reshape(-1)
    if raw.shape != (2,) or not np.all(np.isfinite(raw)):
        raise DecisionError(f"AOU: raw target must be finite [x, y] metres, got {raw_xy!r}")
    pts = np.asarray(boundary_points, dtype=np.float64).reshape(-1, 2)
    if reachable is not None and reachable.shape != grid.shape:
        raise DecisionError(
            f"AOU: reachable mask shape {reachable.shape} differs from the grid's {grid.shape}"
        )
    if len(pts) == 0:
        return AouResult(None, raw, False, "empty")
    if not enabled:
        return AouResult(raw.copy(), raw, False, "off")
    excluded = _excluded_fn(exclusion)
    ij = grid.world_to_cell(raw[None])[0]
    i, j = int(ij[0]), int(ij[1])
    if not bool(grid.in_bounds(ij[None])[0]):
        reason = "outside"
    else:
        v = int(grid.data[j, i])
        if v >= grid.occupied_threshold:
            reason = "occupied"
        elif v < 0 or v >= grid.free_threshold:
            reason = "unknown"
        elif bool(excluded(raw[None])[0]):
            reason = "excluded"
        elif reachable is not None and not bool(reachable[j, i]):
            reason = "unreachable"
        elif snap_free:
            reason = "free"
        else:
            return AouResult(raw.copy(), raw, False, "kept")
    ok = feasible_mask(pts, grid, exclusion, reachable=reachable, approach_m=approach_m)
    if not ok.any():
        log.debug("AOU: raw target %s is %s and no point of L is feasible", raw, reason)
        return AouResult(None, raw, True, reason)
    cand = pts[ok]
    k = int(np.argmin(((cand - raw) ** 2).sum(axis=1)))
    return AouResult(cand[k].copy(), raw, True, reason)


@dataclass
class ActionOptimizationUnit:
    """:func:`optimize_action` with an on/off switch and counters.

    ``calls``: decisions seen; ``fired``: raw targets replaced; ``by_reason``: why.
    """

    enabled: bool = True
    approach_m: float = 1.0
    snap_free: bool = False
    calls: int = 0
    fired: int = 0
    by_reason: dict[str, int] = field(default_factory=dict)

    def __call__(
        self,
        raw_xy: ArrayLike,
        boundary_points: ArrayLike,
        grid: OccupancyGrid,
        exclusion: Any = None,
        *,
        reachable: NDArray[np.bool_] | None = None,
    ) -> AouResult:
        res = optimize_action(
            raw_xy,
            boundary_points,
            grid,
            exclusion,
            reachable=reachable,
            approach_m=self.approach_m,
            enabled=self.enabled,
            snap_free=self.snap_free,
        )
        self.calls += 1
        self.fired += int(res.snapped)
        self.by_reason[res.reason] = self.by_reason.get(res.reason, 0) + 1
        return res

    @property
    def fire_rate(self) -> float:
        """Fraction of decisions where the AOU replaced the raw target (0 before any)."""
        return self.fired / self.calls if self.calls else 0.0

    def reset_counters(self) -> None:
        self.calls = 0
        self.fired = 0
        self.by_reason = {}


def reachable_mask(cm: Costmap, xy: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Traversable cells connected to the robot at ``xy`` (its nearest traversable cell
    when it stands in the inflation zone); all False when nothing is traversable."""
    if not cm.traversable.any():
        return np.zeros(cm.traversable.shape, dtype=bool)
    h, w = cm.traversable.shape
    ij = cm.grid.world_to_cell(np.asarray(xy, dtype=np.float64)[None, :2])[0]
    i, j = int(np.clip(ij[0], 0, w - 1)), int(np.clip(ij[1], 0, h - 1))
    if not cm.traversable[j, i]:
        near = cm.nearest_traversable()
        j, i = int(near[0, j, i]), int(near[1, j, i])
    return cm.labels == cm.labels[j, i]


def approach_point(
    grid: OccupancyGrid, reach: NDArray[np.bool_], target: NDArray[np.float64], radius_m: float
) -> NDArray[np.float64] | None:
    """The target itself when its cell is reachable, else the centre of the nearest
    reachable cell within ``radius_m`` (m), else None."""
    ij = grid.world_to_cell(target[None])[0]
    h, w = reach.shape
    i, j = int(ij[0]), int(ij[1])
    if 0 <= i < w and 0 <= j < h and reach[j, i]:
        return target.copy()
    r = math.ceil(radius_m / grid.resolution)
    i0, i1, j0, j1 = max(0, i - r), min(w, i + r + 1), max(0, j - r), min(h, j + r + 1)
    if i0 >= i1 or j0 >= j1:
        return None
    jj, ii = np.nonzero(reach[j0:j1, i0:i1])
    if len(ii) == 0:
        return None
    c = grid.cell_to_world(np.column_stack([ii + i0, jj + j0]))
    d2 = ((c - target) ** 2).sum(axis=1)
    k = int(np.argmin(d2))
    return c[k] if d2[k] <= radius_m**2 + 1e-12 else None
