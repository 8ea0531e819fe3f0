"""The points an explorer on L chooses among, and what is known of each.

One decision's *candidates* are the feasible points of the structured map's boundary
list L (not in Q, a reachable cell within ``approach_m``: the AOU's test). For each one
:func:`find_candidates` gives the cell the robot would drive to (its approach cell), the
path cost to it along the inflated grid (m, one Dijkstra sweep from the robot) and the
unknown area visible from it (m^2, :func:`visible_unknown_m2`).

**The end-game** (``min_view_m2 > 0``): when no feasible point of L shows at least
``min_view_m2`` of unknown area, the feasible points of the full-resolution frontier's L
(:func:`maslam.structure.boundary.direct_boundary_points`) join the candidates. The
structured map's density screening keeps the big frontiers and can drop the doorway to
a whole unexplored room, so near the end only small remnants of L are left, and a
trip to one uncovers nothing (``docs/decision-history.md``, session 13).

**Stand-ins** (``repair_m > 0``, ours, session 24): a point of L lies at the centre of
its boundary ROI, which can be more than ``approach_m`` from every reachable cell while
the frontier it stands for is within reach (a room seen through a door the map drew
narrow). Such an infeasible point is replaced by the nearest feasible point of the
full-resolution L within ``repair_m``, so the region it marks stays a candidate instead of
waiting for the end-game (``docs/decision-history.md``, session 24). Given the
full-resolution frontier's cells (``cells``, the direct set's screened points, as
:class:`DirectBoundary` gives them), the stand-in is the nearest feasible *cell*
instead: the full-resolution L is MeanShift representatives too, and when one frontier
runs both through a reachable gap and along a part the robot cannot reach (a corridor
seen only at a grazing angle from the start), both sets can put every representative on
the unreachable part, so neither offers the gap (session 37).

**Pockets left behind** (:func:`local_first_choice`, ours, session 32; ma-slam's
``decision.local_first_m``, off): a small view within reach that the chosen move would
leave behind goes first.

The rule ``boundary-gain`` (:func:`gain_choice`), the training env's demonstrator and
the candidate head's observation table all read the same :class:`Candidates`.

Pure numpy (no torch): usable by the environment and by other stacks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from maslam.decision._kernels import count_seen_unknown
from maslam.decision.aou import approach_point, feasible_mask, reachable_mask
from maslam.decision.errors import DecisionError
from maslam.decision.frontier import path_cost_field
from maslam.planning.costmap import Costmap, segment_clear
from maslam.sim.raycast import GridRaycaster
from maslam.slam.grid import OccupancyGrid
from maslam.structure.boundary import BoundarySets, direct_boundary_cells, direct_boundary_sets
from maslam.structure.config import StructureParams
from maslam.structure.state import StructureState


def _beam_samples(
    grid: OccupancyGrid, angles: NDArray[np.float64], range_m: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The sample distances along a beam (m, every half cell below ``range_m``) and the
    beams' unit directions ``(rays, 2)``."""
    steps = np.arange(0.5 * grid.resolution, range_m, 0.5 * grid.resolution)
    return steps, np.stack([np.cos(angles), np.sin(angles)], axis=-1)


def _beam_ranges(
    rc: GridRaycaster, point: NDArray[np.float64], angles: NDArray[np.float64], range_m: float
) -> NDArray[np.float32]:
    """Per beam from ``point`` (world m): the distance (m) to its first wall, ``range_m``
    when none is within it."""
    r = rc.cast([point[0], point[1], 0.0], angles, range_m)
    return np.where(np.isfinite(r), r, range_m)


def _beam_cells(
    rc: GridRaycaster,
    grid: OccupancyGrid,
    point: NDArray[np.float64],
    angles: NDArray[np.float64],
    range_m: float,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The flat indices of the cells that beams from ``point`` (world m) at ``angles``
    (rad) cross before their first wall on ``grid``, sampled every half cell up to
    ``range_m``, and the beam of each sample (one entry per sample, cells repeated)."""
    steps, dirs = _beam_samples(grid, angles, range_m)
    r = _beam_ranges(rc, point, angles, range_m)
    seen = steps[None, :] < r[:, None]  # (rays, steps): before the first wall
    ray_of = np.broadcast_to(np.arange(len(angles))[:, None], seen.shape)[seen]
    xy = point + steps[None, :, None] * dirs[:, None, :]
    ij = grid.world_to_cell(xy[seen])
    ok = grid.in_bounds(ij)
    return ij[ok, 1] * grid.width + ij[ok, 0], ray_of[ok]


def visible_unknown_m2(
    grid: OccupancyGrid,
    points: NDArray[np.float64],
    *,
    range_m: float = 8.0,
    rays: int = 120,
) -> NDArray[np.float64]:
    """Per point (K, 2) (world m): the unknown area (m^2) a 360-degree lidar of
    ``range_m`` would see from it on ``grid``, unknown cells transparent and occupied
    cells blocking (the classic next-best-view information gain, without the truth).

    Beams are sampled every half cell; a cell counts once however many beams cross it.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    out = np.zeros(len(pts))
    if len(pts) == 0:
        return out
    rc = GridRaycaster(grid, pad_m=range_m + 0.5)
    angles = np.linspace(-np.pi, np.pi, rays, endpoint=False)
    steps, dirs = _beam_samples(grid, angles, range_m)
    unknown = np.ascontiguousarray(grid.unknown_mask().ravel())
    stamp = np.zeros(unknown.size, dtype=np.int64)
    ox, oy, yaw = (float(v) for v in grid.origin)
    c, s = math.cos(yaw), math.sin(yaw)
    for k, p in enumerate(pts):
        r = _beam_ranges(rc, p, angles, range_m)
        # the samples of _beam_cells, each distinct cell counted once (compiled)
        n = count_seen_unknown(
            float(p[0]), float(p[1]), steps, dirs, r, ox, oy, c, s,
            float(grid.resolution), grid.width, grid.height, unknown, stamp, k + 1,
        )  # fmt: skip
        out[k] = float(n) * grid.cell_area_m2
    return out


def hidden_from_goal(
    cm: Costmap, points: NDArray[np.float64], goals: NDArray[np.float64]
) -> NDArray[np.bool_]:
    """``(K,)`` bool: the candidates whose straight line from the approach cell ``goals``
    ``(K, 2)`` to the boundary point ``points`` ``(K, 2)`` (world m) crosses an occupied
    cell of the costmap's grid (the planner's exact cell traversal,
    :func:`maslam.planning.costmap.segment_clear`): a point across a wall from the only
    reachable cell near it, such as a door the planner cannot pass yet."""
    a = cm.to_local(np.asarray(goals, dtype=np.float64).reshape(-1, 2))
    b = cm.to_local(np.asarray(points, dtype=np.float64).reshape(-1, 2))
    open_cells = ~cm.occupied
    return np.array(
        [not segment_clear(open_cells, cm.resolution, a[k], b[k]) for k in range(len(b))],
        dtype=bool,
    )


def heading_views_m2(
    grid: OccupancyGrid,
    point: NDArray[np.float64],
    headings: NDArray[np.float64],
    *,
    fov_rad: float = np.pi,
    range_m: float = 8.0,
    rays: int = 180,
) -> NDArray[np.float64]:
    """Per heading ``(H,)`` (rad, map frame): the unknown area (m^2) a lidar of field of
    view ``fov_rad`` and ``range_m`` at ``point`` (world m) would see when facing it, on
    ``grid`` (unknown cells transparent, occupied cells blocking, as
    :func:`visible_unknown_m2`).

    ``rays`` beams around the full circle; a cell counts once, for the first beam (in
    angle order) that crosses it, so a heading's area is the sum over the beams inside
    its field of view.
    """
    p = np.asarray(point, dtype=np.float64).reshape(2)
    hs = np.asarray(headings, dtype=np.float64).reshape(-1)
    if not (0 < fov_rad <= 2 * np.pi) or not range_m > 0 or rays < 4:
        raise DecisionError(
            f"need 0 < fov <= 2 pi, range > 0 and >= 4 rays, got {fov_rad}, {range_m}, {rays}"
        )
    rc = GridRaycaster(grid, pad_m=range_m + 0.5)
    angles = np.linspace(-np.pi, np.pi, rays, endpoint=False)
    cells, ray_of = _beam_cells(rc, grid, p, angles, range_m)
    per_ray = np.zeros(rays)
    if len(cells):
        uniq, first = np.unique(cells, return_index=True)
        unknown = grid.unknown_mask().ravel()[uniq]
        np.add.at(per_ray, ray_of[first[unknown]], grid.cell_area_m2)
    # beams whose direction lies within the field of view of each heading
    off = np.angle(np.exp(1j * (angles[None, :] - hs[:, None])))
    inside = np.abs(off) <= 0.5 * fov_rad + 1e-9
    return inside.astype(np.float64) @ per_ray


#: the headings a look round on arrival considers, relative to the robot's (rad)
LOOK_AROUND_OFFSETS_RAD = np.deg2rad(np.arange(-150.0, 181.0, 30.0))


def look_around_turn(
    grid: OccupancyGrid,
    pose: NDArray[np.float64],
    min_gain_m2: float,
    *,
    fov_rad: float = np.pi,
    range_m: float = 8.0,
) -> float | None:
    """The turn in place (rad, left positive) from ``pose`` ``[x, y, yaw]`` (map frame)
    to the heading, in steps of 30 degrees, whose field of view holds the most unknown
    area on ``grid`` (:func:`heading_views_m2`), or ``None`` when that beats the current
    heading's by less than ``min_gain_m2`` (m^2). Turning costs robot time, not path
    length: with a lidar of less than 360 degrees it is the free part of a view."""
    p = np.asarray(pose, dtype=np.float64).reshape(3)
    views = heading_views_m2(
        grid, p[:2], p[2] + LOOK_AROUND_OFFSETS_RAD, fov_rad=fov_rad, range_m=range_m
    )
    k = int(np.argmax(views))
    now = float(views[LOOK_AROUND_OFFSETS_RAD == 0.0][0])
    if views[k] - now < min_gain_m2:
        return None
    return float(LOOK_AROUND_OFFSETS_RAD[k])


def look_around(
    grid_now: Callable[[], OccupancyGrid],
    pose_now: Callable[[], NDArray[np.float64]],
    turn: Callable[[float], object],
    min_gain_m2: float,
    *,
    fov_rad: float = np.pi,
    range_m: float = 8.0,
    max_turns: int = 2,
) -> int:
    """The look round on arrival: up to ``max_turns`` times, :func:`look_around_turn`
    on the map and pose of now (``grid_now()``, ``pose_now()``), and ``turn(rad)`` the
    robot (which scans and maps as it turns) while it finds a better heading. Returns
    the number of turns; none when ``min_gain_m2`` <= 0 (off)."""
    turns = 0
    while min_gain_m2 > 0 and turns < max_turns:
        t = look_around_turn(grid_now(), pose_now(), min_gain_m2, fov_rad=fov_rad, range_m=range_m)
        if t is None:
            break
        turn(t)
        turns += 1
    return turns


@dataclass(frozen=True)
class Candidates:
    """One decision's candidates, nearest first (Euclidean distance from the robot).

    ``points`` ``(K, 2)``: the boundary points (world m; where the AOU snaps to, and
    where the robot looks on arrival); ``goals`` ``(K, 2)``: their approach cells (world
    m); ``path_m`` ``(K,)``: path cost from the robot to the approach cell (m; the
    straight-line distance when the robot has no path field); ``view_m2`` ``(K,)``: the
    unknown area visible from the approach cell (m^2; zeros when not computed);
    ``direct`` ``(K,)``: the point comes from the full-resolution L (the end-game, or a
    stand-in for an infeasible point of L, ``repair_m``).
    """

    points: NDArray[np.float64]
    goals: NDArray[np.float64]
    path_m: NDArray[np.float64]
    view_m2: NDArray[np.float64]
    direct: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.points)

    @staticmethod
    def empty() -> Candidates:
        z = np.zeros((0, 2))
        return Candidates(z, z.copy(), np.zeros(0), np.zeros(0), np.zeros(0, dtype=bool))

    def snap_set(self, boundary: NDArray[np.float64]) -> NDArray[np.float64]:
        """``boundary`` (L, world ``(N, 2)`` m) plus the end-game points: the set the AOU
        snaps a raw target onto."""
        if not self.direct.any():
            return boundary
        return np.vstack([np.asarray(boundary).reshape(-1, 2), self.points[self.direct]])


class DirectBoundary:
    """The full-resolution frontier's boundary sets of one decision, computed on first
    use: :meth:`points` its L (one MeanShift), :meth:`cells` its screened frontier cells
    not in Q (L_b; the screening alone when the points are not needed), world ``(N, 2)``
    m."""

    def __init__(
        self,
        grid: OccupancyGrid,
        params: StructureParams | None,
        state: StructureState | None,
    ) -> None:
        self._args = (grid, params, state)
        self._sets: BoundarySets | None = None
        self._cells: NDArray[np.float64] | None = None

    def points(self) -> NDArray[np.float64]:
        if self._sets is None:
            self._sets = direct_boundary_sets(*self._args)
        return self._sets.points

    def cells(self) -> NDArray[np.float64]:
        """The screened cells; without the MeanShift unless :meth:`points` ran it."""
        if self._sets is not None:
            return self._sets.feasible
        if self._cells is None:
            self._cells = direct_boundary_cells(*self._args)
        return self._cells


def approach_costs(
    pts: NDArray[np.float64],
    grid: OccupancyGrid,
    reach: NDArray[np.bool_],
    cost: NDArray[np.float64],
    approach_m: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Approach cells ``(K, 2)`` (world m; the point itself when it has none) and path
    costs ``(K,)`` (m, read from the robot's path-cost field ``cost``; ``inf`` off the
    grid) of feasible points ``pts`` ``(K, 2)``."""
    goals = np.empty((len(pts), 2))
    c = np.full(len(pts), np.inf)
    for n, p in enumerate(pts):
        g = approach_point(grid, reach, p, approach_m)
        goals[n] = p if g is None else g
        ij = grid.world_to_cell(goals[n][None])[0]
        if bool(grid.in_bounds(ij[None])[0]):
            c[n] = cost[int(ij[1]), int(ij[0])]
    return goals, c


def find_candidates(
    boundary: NDArray[np.float64],
    grid: OccupancyGrid,
    pose: NDArray[np.float64],
    exclusion: object,
    cm: Costmap,
    *,
    reachable: NDArray[np.bool_] | None = None,
    approach_m: float = 1.0,
    direct: NDArray[np.float64] | Callable[[], NDArray[np.float64]] | None = None,
    min_view_m2: float = 0.0,
    view: bool = True,
    range_m: float = 8.0,
    rays: int = 120,
    repair_m: float = 0.0,
    hidden_view: bool = False,
    cells: NDArray[np.float64] | Callable[[], NDArray[np.float64]] | None = None,
) -> Candidates:
    """The candidates of one decision (see the module).

    ``boundary``: L, world ``(N, 2)`` m; ``exclusion``: Q (anything
    :func:`maslam.decision.aou.optimize_action` takes); ``cm``: the costmap paths are
    measured on; ``reachable``: the robot's reachable cells (default: its component of
    ``cm``). ``direct``: the full-resolution L ``(M, 2)`` (or a function that computes
    it, called only when needed), added when no point of L is feasible, or
    (``min_view_m2 > 0``) when none shows ``min_view_m2`` m^2 of unknown area.
    ``view=False`` skips the view (``view_m2`` zeros; then ``min_view_m2`` is not
    applied). ``range_m``, ``rays``: the view's lidar. ``repair_m`` (m; 0: off, needs
    ``direct``): an infeasible point of L is replaced by the nearest feasible point of the
    full-resolution L within this distance (flagged ``direct``; see the module), or of
    ``cells`` (the full-resolution frontier's screened cells ``(M, 2)``, or a function
    that computes them) when given.
    ``hidden_view``: a candidate whose approach cell is across a wall from its point
    (:func:`hidden_from_goal`) gets the larger of the two views, the point's being what
    the robot will see once it is through (off: the approach cell's view only).
    """
    if not repair_m >= 0:
        raise DecisionError(f"repair_m must be >= 0 m, got {repair_m}")
    pose = np.asarray(pose, dtype=np.float64).reshape(3)
    reach = reachable if reachable is not None else reachable_mask(cm, pose)
    cost = path_cost_field(cm, pose)
    found: list[tuple[NDArray[np.float64], ...]] = []
    full: list[NDArray[np.float64]] = []

    def full_l() -> NDArray[np.float64]:  # the full-resolution L, computed at most once
        if not full:
            got = direct() if callable(direct) else direct
            full.append(np.asarray(got, dtype=np.float64).reshape(-1, 2))
        return full[0]

    def feasible(pts: NDArray[np.float64]) -> NDArray[np.bool_]:
        return feasible_mask(pts, grid, exclusion, reachable=reach, approach_m=approach_m)

    stand_ins = np.zeros((0, 2))
    sets: list[object] = [boundary] if direct is None else [boundary, full_l]
    for n, got in enumerate(sets):
        if n > 0 and found:
            big = view and min_view_m2 > 0 and bool((found[0][3] >= min_view_m2).any())
            if big or not (view and min_view_m2 > 0):
                break
        pts = np.asarray(got() if callable(got) else got, dtype=np.float64).reshape(-1, 2)
        if len(pts) == 0:
            continue
        ok = feasible(pts)
        if n > 0 and len(stand_ins):  # the end-game's set: without the stand-ins again
            ok &= ~(pts[:, None, :] == stand_ins[None, :, :]).all(axis=2).any(axis=1)
        flag = np.full(int(ok.sum()), n > 0)
        if n == 0 and repair_m > 0 and direct is not None and not ok.all():
            source = full_l() if cells is None else (cells() if callable(cells) else cells)
            stand_ins = _stand_ins(pts[~ok], np.asarray(source, float), feasible, repair_m)
            pts = np.vstack([pts[ok], stand_ins])
            flag = np.r_[flag, np.ones(len(stand_ins), dtype=bool)]
        else:
            pts = pts[ok]
        if len(pts) == 0:
            continue
        goals, c = approach_costs(pts, grid, reach, cost, approach_m)
        v = (
            visible_unknown_m2(grid, goals, range_m=range_m, rays=rays)
            if view
            else np.zeros(len(pts))
        )
        if view and hidden_view:
            hid = hidden_from_goal(cm, pts, goals)
            if hid.any():
                v[hid] = np.maximum(
                    v[hid], visible_unknown_m2(grid, pts[hid], range_m=range_m, rays=rays)
                )
        found.append((pts, goals, c, v, flag))
    if not found:
        return Candidates.empty()
    pts, goals, c, v, d = (np.concatenate(col) for col in zip(*found, strict=True))
    if not np.isfinite(c).any():  # no path field (robot boxed in): straight-line nearness
        c = np.hypot(*(goals - pose[:2]).T)
    order = np.argsort(np.hypot(*(pts - pose[:2]).T), kind="stable")
    return Candidates(pts[order], goals[order], c[order], v[order], d[order].astype(bool))


def _stand_ins(
    infeasible: NDArray[np.float64],
    full: NDArray[np.float64],
    feasible: Callable[[NDArray[np.float64]], NDArray[np.bool_]],
    repair_m: float,
) -> NDArray[np.float64]:
    """For the infeasible points of L ``(K, 2)``: the nearest feasible point of ``full``
    (the full-resolution L, or its screened frontier cells) within ``repair_m`` (m) of
    each, each point once, in the order of ``full``."""
    if len(infeasible) == 0 or len(full) == 0:
        return np.zeros((0, 2))
    full = full.reshape(-1, 2)
    dist = np.hypot(*(infeasible[:, None, :] - full[None, :, :]).transpose(2, 0, 1))
    # every point within reach of an infeasible one is tested in one call (the test is
    # per point, so the picks are those of testing nearest first)
    near = np.flatnonzero((dist <= repair_m).any(axis=0))
    ok = np.zeros(len(full), dtype=bool)
    if len(near):
        ok[near] = feasible(full[near])
    picks: list[int] = []
    for row in dist:
        for m in np.argsort(row, kind="stable"):
            if row[m] > repair_m:
                break
            if ok[m]:
                picks.append(int(m))
                break
    return full[np.unique(np.asarray(picks, dtype=np.int64))]


def gain_ranking(
    cands: Candidates,
    pose: NDArray[np.float64],
    *,
    gain_scale: float = 0.1,
    min_view_m2: float = 0.0,
    min_distance_m: float = 0.3,
) -> NDArray[np.int64]:
    """The candidates the rule ``boundary-gain`` may choose, best first: indices ordered
    by ``path_m - gain_scale * view_m2`` (``gain_scale``: metres of path per m^2 of
    view), keeping those that show at least ``min_view_m2`` when any does, and, while
    others exist, those not within ``min_distance_m`` of the robot. Empty when there is
    no candidate."""
    if len(cands) == 0:
        return np.zeros(0, dtype=np.int64)
    s = cands.path_m - gain_scale * cands.view_m2
    far = np.hypot(*(cands.goals - np.asarray(pose, dtype=np.float64)[:2]).T) >= min_distance_m
    if far.any():
        s = np.where(far, s, np.inf)
    if min_view_m2 > 0:
        big = (cands.view_m2 >= min_view_m2) & np.isfinite(s)
        if big.any():
            s = np.where(big, s, np.inf)
    order = np.argsort(s, kind="stable")
    kept = order[np.isfinite(s[order])]
    # a candidate every filter removed is still a choice when nothing else is left
    return kept if len(kept) else order[:1].astype(np.int64)


def gain_choice(
    cands: Candidates,
    pose: NDArray[np.float64],
    *,
    gain_scale: float = 0.1,
    min_view_m2: float = 0.0,
    min_distance_m: float = 0.3,
) -> int | None:
    """The rule ``boundary-gain``: the index of the candidate with the lowest
    ``path_m - gain_scale * view_m2`` (``gain_scale``: metres of path per m^2 of view),
    among those that show at least ``min_view_m2`` when any does, and, while others
    exist, not within ``min_distance_m`` of the robot. ``None`` when there is none
    (the first of :func:`gain_ranking`)."""
    order = gain_ranking(
        cands, pose, gain_scale=gain_scale, min_view_m2=min_view_m2, min_distance_m=min_distance_m
    )
    return int(order[0]) if len(order) else None


def true_branches(
    cands: Candidates,
    unexplored: NDArray[np.bool_],
    grid: OccupancyGrid,
    *,
    min_area_m2: float = 4.0,
    reach_m: float = 1.0,
) -> NDArray[np.bool_]:
    """``(K,)`` bool, privileged: the candidates whose unexplored region of the true world
    is a side branch. ``unexplored`` ``(H, W)`` on ``grid``'s cells: the free cells of the
    true world not yet seen. Its 8-connected components are the branches; a candidate
    belongs to the one with most cells within ``reach_m`` (m) of its point. A side branch
    is at least ``min_area_m2`` (m^2) and not the largest branch of any candidate. The
    labels of :mod:`maslam.decision.branch`'s learned test."""
    mask = np.asarray(unexplored, dtype=bool)
    if mask.shape != (grid.height, grid.width):
        raise DecisionError(
            f"unexplored mask has shape {mask.shape}, the grid {(grid.height, grid.width)}"
        )
    out = np.zeros(len(cands), dtype=bool)
    if len(cands) == 0:
        return out
    lab, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
    if n <= 1:
        return out
    area = np.bincount(lab.ravel(), minlength=n + 1).astype(np.float64) * grid.cell_area_m2
    area[0] = 0.0
    r = max(1, round(reach_m / grid.resolution))
    comp = np.zeros(len(cands), dtype=np.int64)
    for i, ij in enumerate(grid.world_to_cell(cands.points)):
        x0, y0 = int(ij[0]), int(ij[1])
        win = lab[max(0, y0 - r) : y0 + r + 1, max(0, x0 - r) : x0 + r + 1]
        ids = win[win > 0]
        if len(ids):
            comp[i] = int(np.bincount(ids).argmax())
    if not comp.any():
        return out
    largest = comp[int(np.argmax(area[comp]))]
    return (comp > 0) & (comp != largest) & (area[comp] >= min_area_m2)


def marked_choice(
    cands: Candidates,
    pose: NDArray[np.float64],
    marked: NDArray[np.bool_] | None,
    *,
    radius_m: float = 6.0,
    gain_scale: float = 0.1,
    min_view_m2: float = 0.0,
) -> int | None:
    """Boundary-gain with side branches first: of the rule's ranking
    (:func:`gain_ranking`), the first candidate that is ``marked`` (``(K,)`` bool: a side
    branch, :func:`true_branches` or a learned test) and within ``radius_m`` of path;
    else the rule's choice. ``marked=None`` is the rule. ``None`` when there is no
    candidate."""
    order = gain_ranking(cands, pose, gain_scale=gain_scale, min_view_m2=min_view_m2)
    if len(order) == 0:
        return None
    if marked is not None:
        m = np.asarray(marked, dtype=bool)
        if m.shape != (len(cands),):
            raise DecisionError(f"marked has shape {m.shape}, expected ({len(cands)},)")
        for j in order:
            if m[j] and cands.path_m[j] <= radius_m:
                return int(j)
    return int(order[0])


def branch_choice(
    cands: Candidates,
    pose: NDArray[np.float64],
    unexplored: NDArray[np.bool_],
    grid: OccupancyGrid,
    *,
    radius_m: float = 6.0,
    min_area_m2: float = 4.0,
    gain_scale: float = 0.1,
    min_view_m2: float = 0.0,
    reach_m: float = 1.0,
) -> int | None:
    """The privileged rule ``branch`` (ours, session 24): boundary-gain, except that the
    largest unexplored branch is left for last: :func:`marked_choice` with the true
    side branches (:func:`true_branches`). It needs the true world, so it is a teacher
    and a measure of what knowing the unseen layout is worth, not an explorer; the
    learned test of :mod:`maslam.decision.branch` stands in for it from the map.
    """
    marked = true_branches(cands, unexplored, grid, min_area_m2=min_area_m2, reach_m=reach_m)
    return marked_choice(
        cands, pose, marked, radius_m=radius_m, gain_scale=gain_scale, min_view_m2=min_view_m2
    )


def check_local_first(
    local_m: float, min_view_m2: float, max_view_m2: float, detour_m: float
) -> None:
    """Raise :class:`DecisionError` unless ``local_m > 0``, ``detour_m >= 0`` and
    ``0 <= min_view_m2 <= max_view_m2`` (the arguments of :func:`local_first_choice`)."""
    if not local_m > 0:
        raise DecisionError(f"local_first_m must be > 0 m, got {local_m}")
    if not detour_m >= 0 or not 0 <= min_view_m2 <= max_view_m2:
        raise DecisionError(
            "need local_first_detour_m >= 0 and 0 <= local_first_min_view_m2 <= "
            f"local_first_max_view_m2, got {detour_m}, {min_view_m2} and {max_view_m2}"
        )


def local_first_choice(
    cands: Candidates,
    chosen: int,
    *,
    local_m: float,
    min_view_m2: float = 1.0,
    max_view_m2: float = float("inf"),
    detour_m: float = 1.0,
) -> int | None:
    """Do not leave the neighbourhood unfinished (ours, session 32; after TARE's local
    horizon): a candidate within ``local_m`` (m) of path that shows at least
    ``min_view_m2`` and at most ``max_view_m2`` (m^2: a pocket, not a whole room) is
    *left behind* by the move to candidate ``chosen`` when its
    approach cell lies more than ``local_m`` (straight line) from the chosen one's and it
    is not on the way. It is on the way when the path to it plus the straight line from
    it to the chosen approach cell is at most ``detour_m`` (m) longer than the path to the
    chosen one (the robot passes by and its lidar sees it). Returns the nearest (by path)
    candidate left behind, to go first; ``None`` when the move leaves nothing behind.
    Needs ``cands.view_m2``."""
    check_local_first(local_m, min_view_m2, max_view_m2, detour_m)
    if not 0 <= chosen < len(cands):
        raise DecisionError(f"chosen candidate {chosen} is not one of {len(cands)}")
    gap = np.hypot(*(cands.goals - cands.goals[chosen]).T)
    left = (
        (cands.path_m <= local_m)
        & (cands.view_m2 >= min_view_m2)
        & (cands.view_m2 <= max_view_m2)
        & (gap > local_m)
        & (cands.path_m + gap > cands.path_m[chosen] + detour_m)
    )
    left[chosen] = False
    if not left.any():
        return None
    idx = np.flatnonzero(left)
    return int(idx[np.argmin(cands.path_m[idx])])


def check_behind_first(
    radius_m: float, min_view_m2: float, max_total_m2: float, max_share: float
) -> None:
    """Raise :class:`DecisionError` unless ``radius_m > 0``, ``min_view_m2 >= 0``,
    ``max_total_m2 >= 0`` and ``max_share >= 0`` (the arguments of
    :func:`behind_first_choice`)."""
    if not radius_m > 0:
        raise DecisionError(f"behind_first_m must be > 0 m, got {radius_m}")
    if not (min_view_m2 >= 0 and max_total_m2 >= 0 and max_share >= 0):
        raise DecisionError(
            "need behind_first_min_view_m2, behind_first_max_m2 and behind_first_share "
            f">= 0, got {min_view_m2}, {max_total_m2} and {max_share}"
        )


def behind_first_choice(
    cands: Candidates,
    chosen: int,
    robot_xy: NDArray[np.float64],
    *,
    radius_m: float,
    min_view_m2: float = 12.0,
    max_total_m2: float = 40.0,
    max_share: float = 0.25,
) -> int | None:
    """Finish the side you are leaving (ours, session 41): the candidates that show at
    least ``min_view_m2`` (m^2: a room, not a sliver) and whose approach cells lie
    *behind* the move to candidate ``chosen`` (more than 90 degrees from its direction,
    seen from ``robot_xy``, world m) are the work that move turns its back on. When all
    of them lie within ``radius_m`` (m of path) and together show at most
    ``max_total_m2`` and at most ``max_share`` of what the candidates ahead show (a
    remnant, not a wing whose entrance alone is seen), the nearest of them goes first:
    a room left there would otherwise cost a trip back across the building. Returns its
    index, or ``None`` when the move leaves no such remnant. Needs ``cands.view_m2``."""
    check_behind_first(radius_m, min_view_m2, max_total_m2, max_share)
    if not 0 <= chosen < len(cands):
        raise DecisionError(f"chosen candidate {chosen} is not one of {len(cands)}")
    d = cands.goals - np.asarray(robot_xy, dtype=np.float64).reshape(2)
    away = d[chosen]
    n_away = float(np.hypot(*away))
    if n_away < 0.5:  # a move of less than 0.5 m has no direction to be behind
        return None
    cos = (d @ away) / (np.maximum(np.hypot(*d.T), 1e-9) * n_away)
    big = cands.view_m2 >= min_view_m2
    behind = big & (cos < 0.0)
    behind[chosen] = False
    if not behind.any() or cands.path_m[behind].max() > radius_m:
        return None
    total = float(cands.view_m2[behind].sum())
    if total > max_total_m2 or total > max_share * float(cands.view_m2[big & ~behind].sum()):
        return None
    idx = np.flatnonzero(behind)
    return int(idx[np.argmin(cands.path_m[idx])])
