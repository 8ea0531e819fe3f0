"""The demonstrator for imitation: the feasible boundary point of L nearest by path.

The learned explorer picks a point of the structured map's boundary list L (through the
AOU). Its demonstrator picks among exactly the same candidates -- the points of L that
are not in Q and have a reachable cell within ``approach_m`` -- the one whose approach
cell is cheapest to reach from the robot along the inflated grid (one Dijkstra sweep),
skipping points closer than ``min_distance_m`` while others exist. Because it chooses
from L, its choice is an action the policy can reproduce: the point's position in the
observation frame (:func:`demonstration_action`), which the AOU snaps back onto it.

Also registered as the explorer ``nearest-boundary`` (the AOU's candidate set with the
classic nearest-frontier rule): a baseline that isolates what the policy adds.

Pure numpy (no torch): usable by the environment and by other stacks.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.decision.actions import world_to_actions
from maslam.decision.aou import feasible_mask, reachable_mask
from maslam.decision.candidates import (
    Candidates,
    DirectBoundary,
    approach_costs,
    find_candidates,
    gain_choice,
    marked_choice,
    visible_unknown_m2,
)
from maslam.decision.errors import DecisionError
from maslam.decision.explorer import Decision, register_explorer
from maslam.decision.frontier import path_cost_field
from maslam.decision.masl import BoundaryTargetBook, branch_model_of
from maslam.planning.costmap import Costmap
from maslam.slam.grid import OccupancyGrid
from maslam.structure.boundary import direct_boundary_points, frontier_clusters
from maslam.structure.config import StructureParams
from maslam.structure.frame import ObservationFrame
from maslam.structure.state import StructureState
from maslam.structure.structured_map import StructuredMap


def nearest_boundary_point(
    boundary: NDArray[np.float64],
    grid: OccupancyGrid,
    pose: NDArray[np.float64],
    exclusion: Any,
    cm: Costmap,
    *,
    reachable: NDArray[np.bool_] | None = None,
    approach_m: float = 1.0,
    min_distance_m: float = 0.3,
    gain_m: NDArray[np.float64] | None = None,
    potential_scale: float = 1.0,
    gain_scale: float = 0.0,
    gain_at_goals: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
) -> tuple[int, NDArray[np.float64]] | None:
    """Index into ``boundary`` (K, 2) (world m) of the feasible point cheapest to reach,
    and its approach cell (world m); ``None`` when no point is feasible.

    ``exclusion``: Q (anything :func:`maslam.decision.aou.optimize_action` takes);
    ``cm``: the costmap the path costs are measured on; ``reachable``: the robot's
    reachable cells (default: the component of ``cm`` the robot is in). With ``gain_m``
    (K,) the cost is explore_lite's ``potential_scale * path_cost_m - gain_scale *
    gain_m`` (see :func:`frontier_size_near`); ``gain_at_goals`` instead computes the
    gain of the feasible points from their approach cells ``(n, 2)`` (world m; see
    :func:`visible_unknown_m2`); without either, the path cost alone.
    """
    pts = np.asarray(boundary, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return None
    pose = np.asarray(pose, dtype=np.float64).reshape(3)
    reach = reachable if reachable is not None else reachable_mask(cm, pose)
    ok = feasible_mask(pts, grid, exclusion, reachable=reach, approach_m=approach_m)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return None
    goals, c = approach_costs(pts[idx], grid, reach, path_cost_field(cm, pose), approach_m)
    if not np.isfinite(c).any():  # no path field (robot boxed in): straight-line nearness
        c = np.hypot(*(goals - pose[:2]).T)
    if gain_at_goals is not None:
        gain = np.asarray(gain_at_goals(goals), dtype=np.float64).reshape(len(idx))
        c = potential_scale * c - gain_scale * gain
    elif gain_m is not None:
        c = potential_scale * c - gain_scale * np.asarray(gain_m, dtype=np.float64)[idx]
    far = np.hypot(*(goals - pose[:2]).T) >= min_distance_m
    if far.any():
        c = np.where(far, c, np.inf)
    n = int(np.argmin(c))
    return int(idx[n]), goals[n]


def frontier_size_near(
    grid: OccupancyGrid,
    points: NDArray[np.float64],
    *,
    near_m: float = 1.5,
    min_unknown_m2: float = 0.25,
) -> NDArray[np.float64]:
    """Per point (K, 2) (world m): the size (m of frontier) of the full-resolution
    frontier cluster (:func:`maslam.structure.boundary.frontier_clusters`) whose cell is
    nearest to it, 0 where no frontier cell lies within ``near_m``."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(pts))
    labels, sizes = frontier_clusters(grid, min_unknown_m2=min_unknown_m2)
    fj, fi = np.nonzero(labels)
    if len(fi) == 0 or len(pts) == 0:
        return out
    fxy = grid.cell_to_world(np.column_stack([fi, fj]))
    for k, b in enumerate(pts):
        d2 = ((fxy - b) ** 2).sum(axis=1)
        m = int(np.argmin(d2))
        if d2[m] <= near_m**2:
            out[k] = float(sizes[labels[fj[m], fi[m]] - 1])
    return out


def demonstration_action(
    point: NDArray[np.float64],
    frame: ObservationFrame,
    pose: NDArray[np.float64],
    *,
    action_frame: str = "map",
    radius_m: float = 10.0,
    clip: bool = True,
) -> NDArray[np.float32]:
    """The action ``[-1, 1]^2`` that points at world ``point`` (m): the inverse of
    :func:`maslam.decision.actions.action_to_world` (clipped to the action bound unless
    ``clip=False``)."""
    p = np.asarray(point, dtype=np.float64).reshape(1, 2)
    a = world_to_actions(p, frame, pose, action_frame=action_frame, radius_m=radius_m)[0]
    return (np.clip(a, -1.0, 1.0) if clip else a).astype(np.float32)


@register_explorer("nearest-boundary")
class NearestBoundaryExplorer(BoundaryTargetBook):
    """The nearest (by path) feasible point of the structured L; the imitation teacher."""

    name = "nearest-boundary"

    def __init__(
        self,
        *,
        structure: StructureParams | None = None,
        robot_radius_m: float = 0.25,
        margin_m: float = 0.0,
        approach_m: float = 1.0,
        direct_fallback: bool = True,
        **_: Any,
    ) -> None:
        self.structure = structure if structure is not None else StructureParams()
        self.robot_radius_m = robot_radius_m
        self.margin_m = margin_m
        self.approach_m = approach_m
        self.direct_fallback = direct_fallback
        self._own_state = StructureState(self.structure)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._reset_book()

    def _score(self, grid: OccupancyGrid, points: NDArray[np.float64]) -> dict[str, Any]:
        """Extra arguments of :func:`nearest_boundary_point` (none: path cost alone)."""
        return {}

    def decide(
        self, grid: OccupancyGrid, pose: NDArray[np.float64], context: Any = None
    ) -> Decision | None:
        state, known_m2 = self._begin(grid, context)
        pose = np.asarray(pose, dtype=np.float64).reshape(3)
        sm = StructuredMap.from_grid(grid, pose, state.params, state)
        cm = Costmap.from_grid(grid, robot_radius_m=self.robot_radius_m, margin_m=self.margin_m)
        reach = reachable_mask(cm, pose)
        choices = [sm.boundary_points]
        if self.direct_fallback:
            choices.append(direct_boundary_points(grid, state.params, state))
        for n, pts in enumerate(choices):
            got = nearest_boundary_point(
                pts,
                grid,
                pose,
                state,
                cm,
                reachable=reach,
                approach_m=self.approach_m,
                **self._score(grid, pts),
            )
            if got is None:
                continue
            k, goal = got
            self._chose(pts[k], known_m2)
            return Decision(
                target=goal,
                look_at=pts[k].copy(),
                info={"boundary_points": len(pts), "direct_fallback": n > 0},
            )
        return None


@register_explorer("boundary-score")
class BoundaryScoreExplorer(NearestBoundaryExplorer):
    """The frontier explorer's explore_lite score on the points of the structured L.

    Same candidates as ``nearest-boundary`` (and as the AOU); a point's cost is
    ``potential_scale * path_cost_m - gain_scale * size_m``, with ``size_m`` the size of
    the full-resolution frontier cluster nearest to the point (within ``near_m``;
    :func:`frontier_size_near`). A baseline that separates the candidate set from the
    rule that picks among it (``docs/decision-history.md``).
    """

    name = "boundary-score"

    def __init__(
        self,
        *,
        potential_scale: float = 3.0,
        gain_scale: float = 1.0,
        near_m: float = 1.5,
        structure: StructureParams | None = None,
        **kwargs: Any,
    ) -> None:
        self.potential_scale = potential_scale
        self.gain_scale = gain_scale
        self.near_m = near_m
        super().__init__(structure=structure, **kwargs)

    @staticmethod
    def score_arguments(
        grid: OccupancyGrid,
        points: NDArray[np.float64],
        *,
        potential_scale: float = 3.0,
        gain_scale: float = 1.0,
        near_m: float = 1.5,
    ) -> dict[str, Any]:
        """The keyword arguments of :func:`nearest_boundary_point` that make it this
        rule (the demonstrator ``boundary-score`` of the training env uses them too)."""
        return {
            "gain_m": frontier_size_near(grid, points, near_m=near_m),
            "potential_scale": potential_scale,
            "gain_scale": gain_scale,
        }

    def _score(self, grid: OccupancyGrid, points: NDArray[np.float64]) -> dict[str, Any]:
        return self.score_arguments(
            grid,
            points,
            potential_scale=self.potential_scale,
            gain_scale=self.gain_scale,
            near_m=self.near_m,
        )


@register_explorer("boundary-gain")
class BoundaryGainExplorer(NearestBoundaryExplorer):
    """Path cost against the unknown area visible from the target, on the points of L.

    Same candidates as ``nearest-boundary`` (and as the AOU); a point's cost is
    ``path_cost_m - gain_scale * visible_m2``, with ``visible_m2`` the unknown area a
    360-degree lidar of ``range_m`` would see from the point's approach cell
    (:func:`visible_unknown_m2`; unknown space transparent). ``gain_scale`` is metres of
    path per m^2 of view: 0.1 trades a 10 m^2 larger view for 1 m more driving.

    The end-game (``min_view_m2``, session 13): when no feasible point of L shows that
    much unknown area, the full-resolution frontier's points join the candidates
    (:func:`maslam.decision.candidates.find_candidates`), and points that show it are
    preferred. ``min_view_m2=0`` is the session-10 rule. ``repair_m`` (m; 0: off): stand-ins
    for L's infeasible points (:func:`maslam.decision.candidates.find_candidates`; the
    loops pass ``decision.boundary_repair_m``). See ``docs/decision-history.md``.
    """

    name = "boundary-gain"

    def __init__(
        self,
        *,
        gain_scale: float = 0.1,
        range_m: float = 8.0,
        rays: int = 120,
        min_view_m2: float = 2.0,
        repair_m: float = 2.5,
        branch_model: Any = None,
        branch_threshold: float | None = None,
        structure: StructureParams | None = None,
        **kwargs: Any,
    ) -> None:
        if not repair_m >= 0:
            raise DecisionError(f"repair_m must be >= 0 m, got {repair_m}")
        #: the learned branch test (:mod:`maslam.decision.branch`; a model, a file,
        #: or ``None``/``""``: off)
        self.branch_model = branch_model_of(branch_model, branch_threshold)
        self.gain_scale = gain_scale
        self.repair_m = repair_m
        self.range_m = range_m
        self.rays = rays
        self.min_view_m2 = min_view_m2
        super().__init__(structure=structure, **kwargs)

    @staticmethod
    def score_arguments(
        grid: OccupancyGrid,
        *,
        gain_scale: float = 0.1,
        range_m: float = 8.0,
        rays: int = 120,
    ) -> dict[str, Any]:
        """The keyword arguments of :func:`nearest_boundary_point` that make it this rule
        on one set of points, without the end-game (the AOU refinement uses them)."""
        return {
            "gain_at_goals": lambda goals: visible_unknown_m2(
                grid, goals, range_m=range_m, rays=rays
            ),
            "potential_scale": 1.0,
            "gain_scale": gain_scale,
        }

    def candidates(
        self,
        grid: OccupancyGrid,
        pose: NDArray[np.float64],
        state: StructureState,
        boundary: NDArray[np.float64],
        cm: Costmap,
        reach: NDArray[np.bool_],
    ) -> Candidates:
        """This decision's candidates (L, and the full-resolution L in the end-game)."""
        full = DirectBoundary(grid, state.params, state)
        return find_candidates(
            boundary,
            grid,
            pose,
            state,
            cm,
            reachable=reach,
            approach_m=self.approach_m,
            direct=full.points if self.direct_fallback else None,
            min_view_m2=self.min_view_m2,
            range_m=self.range_m,
            rays=self.rays,
            repair_m=self.repair_m,
            cells=full.cells if self.repair_m > 0 else None,
        )

    def decide(
        self, grid: OccupancyGrid, pose: NDArray[np.float64], context: Any = None
    ) -> Decision | None:
        state, known_m2 = self._begin(grid, context)
        pose = np.asarray(pose, dtype=np.float64).reshape(3)
        sm = StructuredMap.from_grid(grid, pose, state.params, state)
        cm = Costmap.from_grid(grid, robot_radius_m=self.robot_radius_m, margin_m=self.margin_m)
        reach = reachable_mask(cm, pose)
        cands = self.candidates(grid, pose, state, sm.boundary_points, cm, reach)
        model = self.branch_model
        if model is None:
            k = gain_choice(cands, pose, gain_scale=self.gain_scale, min_view_m2=self.min_view_m2)
        else:
            k = marked_choice(
                cands,
                pose,
                model.marked(grid, cands),
                radius_m=model.radius_m,
                gain_scale=self.gain_scale,
                min_view_m2=self.min_view_m2,
            )
        if k is None:
            return None
        self._chose(cands.points[k], known_m2)
        return Decision(
            target=cands.goals[k].copy(),
            look_at=cands.points[k].copy(),
            info={
                "boundary_points": len(sm.boundary_points),
                "direct_fallback": bool(cands.direct[k]),
                "view_m2": float(cands.view_m2[k]),
                "path_cost_m": float(cands.path_m[k]),
                "branch_first": bool(
                    model is not None
                    and k
                    != gain_choice(
                        cands, pose, gain_scale=self.gain_scale, min_view_m2=self.min_view_m2
                    )
                ),
            },
        )
