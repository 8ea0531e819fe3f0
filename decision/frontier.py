"""The classic frontier explorer (Yamauchi 1997), with explore_lite-style costs.

Each decision: full-resolution frontier cells (free cells next to unknown space), their
8-connected clusters, and for each cluster the traversable cell within ``approach_m``
of it (measured through non-occupied cells, never through a wall) that is cheapest to
reach from the robot along the inflated grid (one Dijkstra sweep from the robot gives
every path cost). A cluster's cost is
``potential_scale * path_cost_m - gain_scale * cluster_size_m`` (explore_lite's form,
size measured in metres of frontier); the cheapest cluster wins. Targets the planner
could not reach and targets already reached are never picked again (within
``blacklist_radius_m``). Free cells whose only unknown neighbours lie in small enclosed
pockets (under ``min_unknown_m2``: the unseen inside of a wall or of furniture) are not
frontiers: nothing new can be seen from them. The natural stop: no eligible frontier
left.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.decision import _kernels
from maslam.decision.explorer import Decision, register_explorer
from maslam.planning.costmap import Costmap
from maslam.planning.grid_search import path_cost_field as grid_path_cost_field
from maslam.slam.grid import OccupancyGrid
from maslam.structure.boundary import frontier_clusters


def path_cost_field(cm: Costmap, start_xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """Shortest 8-connected path cost (m) from ``start_xy`` to every cell (``inf``: none).

    Starts from the nearest traversable cell when the start itself is not traversable
    (after a near-collision the robot may sit inside the inflation zone).
    """
    h, w = cm.traversable.shape
    if not cm.traversable.any():
        return np.full((h, w), np.inf)
    ij = cm.grid.world_to_cell(start_xy[None, :2])[0]
    i, j = int(np.clip(ij[0], 0, w - 1)), int(np.clip(ij[1], 0, h - 1))
    if not cm.traversable[j, i]:
        jj, ii = np.nonzero(cm.traversable)
        k = int(np.argmin((ii - i) ** 2 + (jj - j) ** 2))
        i, j = int(ii[k]), int(jj[k])
    return grid_path_cost_field(cm, np.array([i, j]))


@register_explorer("frontier")
class FrontierExplorer:
    """Nearest-frontier exploration by path cost minus a size gain (explore_lite style)."""

    name = "frontier"

    def __init__(
        self,
        *,
        robot_radius_m: float = 0.25,
        margin_m: float = 0.0,
        min_frontier_m: float = 0.75,
        approach_m: float = 0.6,
        potential_scale: float = 3.0,
        gain_scale: float = 1.0,
        blacklist_radius_m: float = 0.5,
        min_target_distance_m: float = 0.3,
        min_unknown_m2: float = 0.25,
    ) -> None:
        self.robot_radius_m = robot_radius_m
        self.margin_m = margin_m
        self.min_frontier_m = min_frontier_m
        self.approach_m = approach_m
        self.potential_scale = potential_scale
        self.gain_scale = gain_scale
        self.blacklist_radius_m = blacklist_radius_m
        self.min_target_distance_m = min_target_distance_m
        self.min_unknown_m2 = min_unknown_m2
        self._blacklist: list[NDArray[np.float64]] = []

    def reset(self, seed: int | None = None) -> None:
        self._blacklist.clear()

    def report_unreachable(self, target: NDArray[np.float64]) -> None:
        self._blacklist.append(np.asarray(target, dtype=np.float64)[:2].copy())

    def report_reached(self, target: NDArray[np.float64]) -> None:
        self._blacklist.append(np.asarray(target, dtype=np.float64)[:2].copy())

    def decide(
        self, grid: OccupancyGrid, pose: NDArray[np.float64], context: Any = None
    ) -> Decision | None:
        labels, sizes = frontier_clusters(grid, min_unknown_m2=self.min_unknown_m2)
        n = len(sizes)
        if n == 0:
            return None
        res = grid.resolution
        keep = np.zeros(n + 1, dtype=bool)
        keep[1:] = sizes >= self.min_frontier_m
        labels = np.where(keep[labels], labels, 0)
        if not labels.any():
            return None
        cm = Costmap.from_grid(grid, robot_radius_m=self.robot_radius_m, margin_m=self.margin_m)
        cost = path_cost_field(cm, np.asarray(pose, dtype=np.float64))
        # Label every cell within approach_m of a cluster, *through non-occupied cells*
        # (4-connected growth), so a frontier behind a wall is never approached from the
        # wall's other side; the cluster nearest through that growth wins.
        steps = max(1, round(self.approach_m / res))
        near = _kernels.grow_labels(labels.astype(np.int32), ~grid.occupied_mask(), steps)
        cand = (near > 0) & np.isfinite(cost)
        if self._blacklist or (context is not None and hasattr(context, "is_excluded")):
            jj, ii = np.nonzero(cand)
            bad = self._blacklist_mask(grid)[jj, ii]
            if context is not None and hasattr(context, "is_excluded"):
                xy = grid.cell_to_world(np.column_stack([ii, jj]))
                bad |= np.asarray(context.is_excluded(xy), dtype=bool)
            cand[jj[bad], ii[bad]] = False
        ij_robot = grid.world_to_cell(np.asarray(pose)[None, :2])[0]
        jj, ii = np.nonzero(cand)
        if len(ii) == 0:
            return None
        too_close = np.hypot(ii - ij_robot[0], jj - ij_robot[1]) * res < self.min_target_distance_m
        ii, jj = ii[~too_close], jj[~too_close]
        if len(ii) == 0:
            return None
        lab = near[jj, ii]
        c = cost[jj, ii]
        # Per cluster: the cheapest candidate cell.
        order = np.lexsort((c, lab))
        lab_s = lab[order]
        first = np.ones(len(order), dtype=bool)
        first[1:] = lab_s[1:] != lab_s[:-1]
        best = order[first]
        score = self.potential_scale * c[best] - self.gain_scale * sizes[lab[best] - 1]
        k = best[int(np.argmin(score))]
        target = grid.cell_to_world([[ii[k], jj[k]]])[0]
        # Where to look on arrival: the cluster's frontier cell nearest to the target.
        fj, fi = np.nonzero(labels == lab[k])
        f = int(np.argmin((fi - ii[k]) ** 2 + (fj - jj[k]) ** 2))
        look_at = grid.cell_to_world([[fi[f], fj[f]]])[0]
        return Decision(
            target=target,
            look_at=look_at,
            info={
                "frontiers": len(best),
                "path_cost_m": float(c[k]),
                "frontier_size_m": float(sizes[lab[k] - 1]),
            },
        )

    def _blacklist_mask(self, grid: OccupancyGrid) -> NDArray[np.bool_]:
        """Cells of ``grid`` whose centre lies within ``blacklist_radius_m`` of a
        blacklisted target, tested only in the windows around those targets."""
        mask = np.zeros(grid.shape, dtype=bool)
        if not self._blacklist:
            return mask
        b = np.asarray(self._blacklist)
        k = int(np.ceil(self.blacklist_radius_m / grid.resolution)) + 1
        di, dj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1))
        offs = np.column_stack([di.ravel(), dj.ravel()])
        cells = (grid.world_to_cell(b)[:, None, :] + offs[None, :, :]).reshape(-1, 2)
        owner = np.repeat(np.arange(len(b)), len(offs))
        inside = grid.in_bounds(cells)
        cells, owner = cells[inside], owner[inside]
        d2 = ((grid.cell_to_world(cells) - b[owner]) ** 2).sum(axis=1)
        near = d2 <= self.blacklist_radius_m**2
        mask[cells[near, 1], cells[near, 0]] = True
        return mask
