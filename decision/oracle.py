"""A privileged reference explorer: a short route planned on the world's true map.

The ``oracle`` method knows what no online explorer knows, the world itself. Before the
run it plans a route that would see a target fraction of the explorable area
(:func:`plan_oracle_route`); during the run it drives that route through the same loop,
planner and follower as every other method (:class:`OracleExplorer`). Its path length
to 93 % is a yardstick for a world: how much shorter than nearest-frontier an explorer
could be with perfect knowledge, so an online explorer's gain can be read as a share of
that headroom. It is a study tool, not an explorer to deploy.

The route, in four steps, all on the truth (``world.grid``, occupied cells blocking):

1. **Viewpoints**: the cells of a ``lattice_m`` lattice the robot (radius plus margin)
   can stand on and reach from the start.
2. **Views**: the explorable cells a 360-degree lidar of ``range_m`` sees from each
   (the robot turns in place on arrival, which costs no path).
3. **Cover and tour**: greedy set cover up to the target fraction plus ``cover_slack``;
   an open tour from the start over the chosen viewpoints (nearest neighbour, then
   2-opt and single-node moves) on shortest-path distances.
4. **Prune**: viewpoints are dropped, those adding least of their own first, while the
   route, counting what a forward ``fov_rad`` lidar sees every ``along_every_m`` on
   the way as well as the 360-degree views at the stops, still sees the target.

The result is not an optimum (the problem is a watchman route, NP-hard); it is a
short route found with the truth, so it bounds from above what a clairvoyant explorer
needs.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.decision.candidates import visible_unknown_m2
from maslam.decision.errors import DecisionError
from maslam.decision.explorer import Decision, register_explorer
from maslam.decision.frontier import FrontierExplorer, path_cost_field
from maslam.planning import _kernels as planning_kernels
from maslam.planning import polyline_length
from maslam.planning.costmap import Costmap
from maslam.sim.raycast import GridRaycaster
from maslam.sim.worlds import World
from maslam.slam import pose2
from maslam.slam.grid import OccupancyGrid

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class OracleRoute:
    """A route planned on a world's true map.

    ``points``: the viewpoints in visiting order (K, 2), world frame (m), the start not
    included. ``length_m``: the tour's shortest-path length on the truth from the start
    (m). ``coverage``: the fraction of the explorable cells the route sees by the
    planner's own sensor model (not a driven run's coverage)."""

    points: FloatArray
    length_m: float
    coverage: float


def open_tour(dist: FloatArray) -> tuple[list[int], float]:
    """A short open tour over all nodes of the (n, n) distance matrix ``dist``, starting
    at node 0 and ending anywhere: nearest neighbour, then 2-opt reversals and single-node
    moves until neither shortens it. Returns the order (``order[0] == 0``) and length."""
    d = np.asarray(dist, dtype=np.float64)
    n = len(d)
    if d.shape != (n, n) or n == 0:
        raise DecisionError(f"open_tour needs a square, non-empty matrix, got {d.shape}")
    order = [0]
    left = set(range(1, n))
    while left:
        nxt = min(left, key=lambda k: (d[order[-1], k], k))
        order.append(nxt)
        left.remove(nxt)

    def length(o: list[int]) -> float:
        return float(sum(d[o[a], o[a + 1]] for a in range(len(o) - 1)))

    best = length(order)
    improved = True
    while improved:
        improved = False
        for a in range(1, n - 1):
            for b in range(a + 1, n):
                cand = order[:a] + order[a : b + 1][::-1] + order[b + 1 :]
                if (cl := length(cand)) < best - 1e-9:
                    order, best, improved = cand, cl, True
        for a in range(1, n):
            for b in range(1, n):
                if a == b:
                    continue
                cand = order[:a] + order[a + 1 :]
                cand.insert(b, order[a])
                if (cl := length(cand)) < best - 1e-9:
                    order, best, improved = cand, cl, True
    return order, best


def explorable_cells(world: World) -> FloatArray:
    """The centres (N, 2) (world m) of ``world``'s explorable cells, in the order the
    oracle's ``seen`` masks use."""
    flat = np.flatnonzero(world.explorable_mask.ravel())
    w = world.grid.data.shape[1]
    return world.grid.cell_to_world(np.column_stack([flat % w, flat // w]).astype(np.int64))


class _TrueViews:
    """What a lidar sees on a world's true map, as indices of its explorable cells."""

    def __init__(self, world: World, range_m: float, rays: int) -> None:
        g = world.grid
        if abs(float(g.origin[2])) > 1e-9:
            raise DecisionError("the oracle needs a world grid without rotation")
        self.grid = g
        self.range_m = float(range_m)
        self.rays = int(rays)
        h, w = g.data.shape
        flat = np.flatnonzero(world.explorable_mask.ravel())
        if len(flat) == 0:
            raise DecisionError(f"world {world.name!r} has no explorable cells")
        self.n_cells = len(flat)
        self._index = np.full(h * w, -1, dtype=np.int64)
        self._index[flat] = np.arange(len(flat))
        self._rc = GridRaycaster(g, pad_m=range_m + 0.5)
        self._steps = np.arange(0.5 * g.resolution, range_m, 0.5 * g.resolution)

    def seen(
        self, xy: FloatArray, heading: float | None = None, fov_rad: float = 2 * math.pi
    ) -> IntArray:
        """Explorable cells seen from ``xy`` (world m): all round (``heading`` None) or
        within ``fov_rad`` centred on ``heading`` (rad). A beam's samples up to its first
        wall count, the wall's own cell included."""
        g = self.grid
        if heading is None:
            ang = np.linspace(-math.pi, math.pi, self.rays, endpoint=False)
        else:
            k = max(2, round(self.rays * fov_rad / (2 * math.pi)))
            ang = heading + np.linspace(-fov_rad / 2, fov_rad / 2, k)
        r = self._rc.cast([xy[0], xy[1], 0.0], ang, self.range_m)
        r = np.where(np.isfinite(r), r, self.range_m)
        dirs = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
        mask = self._steps[None, :] < r[:, None] + 0.5 * g.resolution
        pts = xy[None, None, :] + self._steps[None, :, None] * dirs[:, None, :]
        pts = pts[mask]
        i = np.floor((pts[:, 0] - g.origin[0]) / g.resolution).astype(np.int64)
        j = np.floor((pts[:, 1] - g.origin[1]) / g.resolution).astype(np.int64)
        h, w = g.data.shape
        ok = (i >= 0) & (i < w) & (j >= 0) & (j < h)
        e = self._index[j[ok] * w + i[ok]]
        return np.unique(e[e >= 0])


class _TruePaths:
    """Shortest paths on the truth's traversable cells, one Dijkstra sweep per goal."""

    #: extra clearances (m) :meth:`centred_path` tries first, widest first
    CENTRED_EXTRA_M = (0.15, 0.08)

    def __init__(self, grid: OccupancyGrid, robot_radius_m: float, margin_m: float) -> None:
        self.grid = grid
        costmap = Costmap.from_grid(grid, robot_radius_m=robot_radius_m, margin_m=margin_m)
        self.traversable = costmap.traversable
        inflation = robot_radius_m + margin_m
        self._roomy = [
            self.traversable & (costmap.clearance_m >= inflation + extra)
            for extra in self.CENTRED_EXTRA_M
        ]
        self._sweeps: dict[tuple[int, int, int], tuple[FloatArray, IntArray]] = {}

    def _cell(self, xy: FloatArray) -> tuple[int, int]:
        i, j = self.grid.world_to_cell(np.asarray(xy, dtype=np.float64).reshape(1, 2))[0]
        return int(i), int(j)

    def sweep(self, goal_xy: FloatArray, level: int = -1) -> tuple[FloatArray, IntArray]:
        """Costs (m) and predecessors towards ``goal_xy`` over the traversable cells
        (``level`` -1), or over those with ``CENTRED_EXTRA_M[level]`` more clearance."""
        i, j = self._cell(goal_xy)
        key = (i, j, level)
        if key not in self._sweeps:
            trav = self.traversable if level < 0 else self._roomy[level]
            self._sweeps[key] = planning_kernels.grid_dijkstra(
                trav, i, j, self.grid.resolution, -1, -1, np.inf
            )
        return self._sweeps[key]

    def nearest_traversable(self, xy: FloatArray) -> FloatArray:
        """``xy`` (world m) itself when its cell is traversable, else the nearest
        traversable cell's centre."""
        i, j = self._cell(xy)
        h, w = self.traversable.shape
        if 0 <= i < w and 0 <= j < h and self.traversable[j, i]:
            return np.asarray(xy, dtype=np.float64)[:2]
        jj, ii = np.nonzero(self.traversable)
        if len(ii) == 0:
            raise DecisionError("the true map has no cell the robot fits in")
        k = int(np.argmin((ii - i) ** 2 + (jj - j) ** 2))
        return self.grid.cell_to_world(np.array([[ii[k], jj[k]]], dtype=np.int64))[0]

    def distance(self, a_xy: FloatArray, b_xy: FloatArray) -> float:
        d, _ = self.sweep(b_xy)
        i, j = self._cell(a_xy)
        return float(d[j, i])

    def centred_path(self, a_xy: FloatArray, b_xy: FloatArray, snap_m: float = 0.5) -> FloatArray:
        """Like :meth:`path`, but kept clear of the walls where the truth leaves room:
        over the cells with ``CENTRED_EXTRA_M`` more clearance (widest first) when both
        ends lie within ``snap_m`` of such a cell connected to the other and the path is
        at most 10 % (or 1 m) longer, else :meth:`path`. The shortest path hugs every
        corner at the footprint's clearance, where a SLAM map that draws a wall a cell
        thicker shows no way on."""
        ai, aj = self._cell(a_xy)
        bi, bj = self._cell(b_xy)
        r = max(1, round(snap_m / self.grid.resolution))
        plain = self.path(a_xy, b_xy)
        plain_m = polyline_length(plain)
        longest = max(1.1 * plain_m, plain_m + 1.0)
        for level, roomy in enumerate(self._roomy):
            near_b = roomy[max(0, bj - r) : bj + r + 1, max(0, bi - r) : bi + r + 1]
            if not near_b.any():
                continue
            jj, ii = np.nonzero(near_b)
            ii, jj = ii + max(0, bi - r), jj + max(0, bj - r)
            k = int(np.argmin((ii - bi) ** 2 + (jj - bj) ** 2))
            goal = self.grid.cell_to_world(np.array([[ii[k], jj[k]]], dtype=np.int64))[0]
            d, _ = self.sweep(goal, level)
            box = d[max(0, aj - r) : aj + r + 1, max(0, ai - r) : ai + r + 1]
            if not np.isfinite(box).any():
                continue
            middle = self.path(a_xy, goal, level)
            tail = self.path(goal, b_xy)
            centred = np.vstack([middle, tail[1:]])
            if polyline_length(centred) <= longest:
                return centred  # (not round by a longer way: a door too narrow for it)
        return plain

    def path(self, a_xy: FloatArray, b_xy: FloatArray, level: int = -1) -> FloatArray:
        """Cell centres (N, 2) from ``a`` to ``b`` (world m); ``a`` moved to the nearest
        cell ``b`` is reachable from when its own is not (inside the inflation).
        ``level``: as in :meth:`sweep`."""
        d, pred = self.sweep(b_xy, level)
        h, w = d.shape
        ai, aj = self._cell(a_xy)
        inside = 0 <= ai < w and 0 <= aj < h
        if not (inside and np.isfinite(d[aj, ai])):
            jj, ii = np.nonzero(np.isfinite(d))
            if len(ii) == 0:
                return np.asarray(b_xy, dtype=np.float64).reshape(1, 2)
            k = int(np.argmin((ii - ai) ** 2 + (jj - aj) ** 2))
            ai, aj = int(ii[k]), int(jj[k])
        bi, bj = self._cell(b_xy)
        cells = []
        k = aj * w + ai
        flat_pred = pred.ravel()
        while k >= 0:
            cells.append((k % w, k // w))
            if k == bj * w + bi:
                break
            k = int(flat_pred[k])
        return self.grid.cell_to_world(np.asarray(cells, dtype=np.int64))


def plan_oracle_route(
    world: World,
    *,
    coverage: float = 0.93,
    range_m: float = 8.0,
    fov_rad: float = math.pi,
    lattice_m: float = 0.5,
    robot_radius_m: float = 0.25,
    margin_m: float = 0.05,
    cover_slack: float = 0.03,
    along_every_m: float = 0.25,
    rays: int = 180,
    start_xy: FloatArray | None = None,
    seen: NDArray[np.bool_] | None = None,
    views: _TrueViews | None = None,
    paths: _TruePaths | None = None,
) -> OracleRoute:
    """Plan a short route that sees ``coverage`` of ``world``'s explorable cells, on its
    true map (the module docstring has the steps). ``range_m`` and ``fov_rad``: the
    lidar's range (m) and field of view (rad) while driving; ``lattice_m``: viewpoint
    spacing (m); ``robot_radius_m + margin_m``: the clearance a viewpoint and a leg need.

    To plan the rest of a run: ``start_xy`` (world m, default the world's start) and
    ``seen``, the explorable cells already seen (a mask in :func:`explorable_cells`'
    order; default what the first scan at the start sees). ``views`` and ``paths`` reuse
    a previous call's raycaster and shortest-path sweeps."""
    if not 0.0 < coverage < 1.0:
        raise DecisionError(f"coverage must be in (0, 1), got {coverage}")
    if not (range_m > 0 and lattice_m > 0 and along_every_m > 0 and 0 < fov_rad <= 2 * math.pi):
        raise DecisionError(
            "range_m, lattice_m and along_every_m must be > 0 and fov_rad in (0, 2 pi]"
        )
    views = views or _TrueViews(world, range_m, rays)
    paths = paths or _TruePaths(world.grid, robot_radius_m, margin_m)
    g = world.grid
    start = np.asarray(world.start if start_xy is None else start_xy, dtype=np.float64)[:2]
    if seen is None:
        seen0 = np.zeros(views.n_cells, dtype=bool)
        seen0[views.seen(start)] = True
    else:
        seen0 = np.asarray(seen, dtype=bool).copy()
        if seen0.shape != (views.n_cells,):
            raise DecisionError(
                f"seen must hold one flag per explorable cell ({views.n_cells}), got {seen0.shape}"
            )
    start = paths.nearest_traversable(start)
    d0, _ = paths.sweep(start)
    step = max(1, round(lattice_m / g.resolution))
    jj, ii = np.mgrid[0 : g.data.shape[0] : step, 0 : g.data.shape[1] : step]
    ok = np.isfinite(d0[jj, ii]) & paths.traversable[jj, ii]
    if not ok.any():
        raise DecisionError(f"world {world.name!r}: no viewpoint reachable from the start")
    vp = g.cell_to_world(np.column_stack([ii[ok], jj[ok]]).astype(np.int64))
    seen_by = [views.seen(p) for p in vp]
    covered = seen0.copy()
    chosen: list[int] = []
    goal = min(0.995, coverage + cover_slack)
    while covered.mean() < goal:
        gains = np.array([np.count_nonzero(~covered[s]) for s in seen_by])
        k = int(np.argmax(gains))
        if gains[k] == 0:
            break
        chosen.append(k)
        covered[seen_by[k]] = True
    log.info(
        "oracle route on %s: %d viewpoints of %d cover %.3f",
        world.name,
        len(chosen),
        len(vp),
        covered.mean(),
    )

    def evaluate(sel: list[int]) -> tuple[list[int], float, float]:
        nodes = np.vstack([start[None], vp[sel]])
        n = len(nodes)
        dist = np.array([[paths.distance(nodes[a], nodes[b]) for b in range(n)] for a in range(n)])
        order, length = open_tour(dist)
        seen = seen0.copy()
        for a, b in itertools.pairwise(order):
            leg = paths.path(nodes[a], nodes[b])
            run = 0.0
            for q in range(1, len(leg)):
                seg = leg[q] - leg[q - 1]
                run += math.hypot(seg[0], seg[1])
                if run >= along_every_m:
                    run = 0.0
                    seen[views.seen(leg[q], math.atan2(seg[1], seg[0]), fov_rad)] = True
            seen[seen_by[sel[b - 1]]] = True
        return order, length, float(seen.mean())

    sel = list(chosen)
    order, length, cov = evaluate(sel)
    tried: set[int] = set()
    while True:
        count = np.zeros(views.n_cells, dtype=np.int32)
        for k in sel:
            count[seen_by[k]] += 1
        own = {k: int(np.count_nonzero(count[seen_by[k]] == 1)) for k in sel}
        dropped = False
        for k in sorted((k for k in sel if k not in tried), key=lambda k: (own[k], k))[:8]:
            tried.add(k)
            rest = [x for x in sel if x != k]
            o2, l2, c2 = evaluate(rest)
            if c2 >= coverage:
                sel, order, length, cov, dropped = rest, o2, l2, c2, True
                break
        if not dropped:
            break
    points = vp[[sel[b - 1] for b in order[1:]]] if sel else np.zeros((0, 2))
    log.info(
        "oracle route on %s: %d viewpoints, %.1f m, sees %.3f", world.name, len(sel), length, cov
    )
    return OracleRoute(points=np.asarray(points, dtype=np.float64), length_m=length, coverage=cov)


class RestPlanner:
    """Plans, on ``world``'s true map, the rest of a run from a state: the oracle's route
    (:func:`plan_oracle_route`) from ``start_xy`` over the explorable cells not yet
    ``seen``. Its raycaster and shortest-path sweeps are built once and reused, so each
    call costs the lattice's views and the tour (about 1-10 s on env2-4).

    The route's length measures what a run has left behind: the path a driver that
    knows the map would still need (:mod:`maslam.eval.leftover`)."""

    def __init__(
        self,
        world: World,
        *,
        coverage: float = 0.93,
        range_m: float = 8.0,
        fov_rad: float = math.pi,
        robot_radius_m: float = 0.25,
        margin_m: float = 0.05,
        rays: int = 180,
    ) -> None:
        if not 0.0 < coverage < 1.0:
            raise DecisionError(f"coverage must be in (0, 1), got {coverage}")
        self.world = world
        self.views = _TrueViews(world, range_m, rays)
        self.paths = _TruePaths(world.grid, robot_radius_m, margin_m)
        self.options = dict(
            coverage=float(coverage),
            range_m=float(range_m),
            fov_rad=float(fov_rad),
            robot_radius_m=float(robot_radius_m),
            margin_m=float(margin_m),
        )

    def plan(
        self, seen: NDArray[np.bool_] | None = None, start_xy: FloatArray | None = None
    ) -> OracleRoute:
        """The route from ``start_xy`` (world m; default the world's start) that sees
        ``coverage`` of the explorable cells, counting ``seen`` (in
        :func:`explorable_cells`' order; default the first scan's view) as seen."""
        return plan_oracle_route(
            self.world,
            start_xy=start_xy,
            seen=seen,
            views=self.views,
            paths=self.paths,
            **self.options,
        )


def _first_long_run(mask: NDArray[np.bool_], n: int) -> int | None:
    """Index of the first element of the first run of at least ``n`` True values in
    ``mask`` (1-D), or None."""
    run = 0
    for k, v in enumerate(mask):
        run = run + 1 if v else 0
        if run >= n:
            return k - n + 1
    return None


@dataclass(frozen=True)
class _WayOn:
    """Where the robot can head next on the way to a viewpoint (SLAM map frame, m)."""

    target: FloatArray | None  # the farthest reachable point of the known stretch
    look_at: FloatArray | None  # the first unseen (or walled) cell after it
    last_leg: bool  # the target is the viewpoint itself
    walled_in: bool  # the planner cannot reach the end of the known stretch


class _MapView:
    """One decision's masks of the SLAM map: free, known, wall, and reachable from the
    robot by the run loop's planner with the bare footprint."""

    def __init__(self, grid: OccupancyGrid, pose: FloatArray, robot_radius_m: float) -> None:
        self.grid = grid
        self.free = grid.free_mask()
        self.occupied = grid.occupied_mask()
        self.known = self.free | self.occupied
        bare = Costmap.from_grid(grid, robot_radius_m=robot_radius_m, margin_m=0.0)
        self.reach = np.isfinite(path_cost_field(bare, pose))

    def is_free(self, xy: FloatArray) -> bool:
        i, j = self.grid.world_to_cell(np.asarray(xy, dtype=np.float64).reshape(1, 2))[0]
        h, w = self.free.shape
        return bool(0 <= i < w and 0 <= j < h and self.free[j, i])

    def along(
        self, path: FloatArray
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], NDArray[np.bool_]]:
        """Per point of ``path`` (N, 2): unseen (off the map counts), wall, reachable."""
        ij = self.grid.world_to_cell(path)
        h, w = self.free.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        jj, ii = ij[inside, 1], ij[inside, 0]
        unseen = np.ones(len(path), dtype=bool)
        unseen[inside] = ~self.known[jj, ii]
        walled = np.zeros(len(path), dtype=bool)
        walled[inside] = self.occupied[jj, ii]
        reach = np.zeros(len(path), dtype=bool)
        reach[inside] = self.reach[jj, ii]
        return unseen, walled, reach


@register_explorer("oracle")
class OracleExplorer:
    """Drives a route planned on the true map (:func:`plan_oracle_route`), then, when the
    route is done, mops up with the frontier explorer. Privileged: it needs the world.

    Each decision heads for the current viewpoint along the truth's shortest path, as
    far as the SLAM map already shows it known (``stand_off_m`` short of the first run
    of unknown cells longer than ``gap_m``, or of wall cells longer than ``wall_m``), at
    the farthest point of that stretch the run loop's planner can reach on the map (bare
    footprint); such targets are held (not retired on the way, :attr:`Decision.hold`).
    When that makes no headway (the way on unseen, a target within ``near_m`` of the
    robot short of the viewpoint, or the same target twice in a row: the planner, which
    keeps a margin, stops short of it) the frontier explorer makes the decision, if its
    target lies within ``local_m`` of the robot (a frontier that may open the way on);
    a farther one would take the robot off the route and back, so the viewpoint is
    passed over instead. After three such stalls, or two failed plans, the viewpoint is
    passed over too, as it is once its view shows under ``seen_m2`` of unknown area on
    the map. When the route is done and the map (scored against the truth) still holds
    less than ``coverage``, a new route is planned over what is unseen, from where the
    robot is, at most ``max_replans`` times; then frontier finishes. On arrival the
    robot looks round (``look_around_m2``, m^2): the route counts 360-degree views at
    its stops, and turning costs no path. ``centred``: follow the truth's path kept
    clear of corners where it costs little (:meth:`_TruePaths.centred_path`), not the
    shortest one, which hugs them.
    ``map_to_world``: the SLAM map frame's pose in the world (default: the world's
    start, where the SLAM map is anchored).
    """

    name = "oracle"

    def __init__(
        self,
        *,
        world: World | None = None,
        robot_radius_m: float = 0.25,
        coverage: float = 0.93,
        range_m: float = 8.0,
        fov_rad: float = math.pi,
        map_to_world: FloatArray | None = None,
        stand_off_m: float = 0.3,
        seen_m2: float = 1.0,
        look_around_m2: float = 0.5,
        max_replans: int = 10,
        gap_m: float = 0.25,
        wall_m: float = 0.15,
        near_m: float = 0.45,
        local_m: float = 3.0,
        centred: bool = True,
    ) -> None:
        if world is None:
            raise DecisionError(
                "the oracle explorer needs the world (world=...): it plans on the true map"
            )
        self.world = world
        self.robot_radius_m = robot_radius_m
        self.coverage = float(coverage)
        self.max_replans = int(max_replans)
        self._rest = RestPlanner(
            world,
            coverage=coverage,
            range_m=range_m,
            fov_rad=fov_rad,
            robot_radius_m=robot_radius_m,
        )
        self._paths = self._rest.paths
        self.first_route = self._rest.plan()
        self.route = self.first_route
        self._cells = explorable_cells(world)
        t = world.start if map_to_world is None else map_to_world
        self._t = np.asarray(t, dtype=np.float64)
        self.stand_off_m = float(stand_off_m)
        self.seen_m2 = float(seen_m2)
        self.look_around_m2 = float(look_around_m2)
        self.gap_m = float(gap_m)
        self.wall_m = float(wall_m)
        if not (near_m > 0 and local_m > 0):
            raise DecisionError(f"near_m and local_m must be > 0, got {near_m}, {local_m}")
        self.near_m = float(near_m)
        self.local_m = float(local_m)
        self.centred = bool(centred)
        self.frontier = FrontierExplorer(robot_radius_m=robot_radius_m)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self.frontier.reset(seed)
        self.route = self.first_route
        self.replans = 0
        self._next = 0  # index of the current viewpoint in self.route
        self._fails = 0
        self._stalls = 0
        self._last: FloatArray | None = None  # the last target and the robot then (m)
        self._replan_xy: FloatArray | None = None  # where the last re-plan was made (m)
        self.on_route = True
        self.passed_over = 0

    def _pass_over(self) -> None:
        self._next += 1
        self._fails = self._stalls = 0
        self.passed_over += 1

    def report_unreachable(self, target: FloatArray) -> None:
        self.frontier.report_unreachable(target)
        if self.on_route and self._next < len(self.route.points):
            self._fails += 1
            if self._fails >= 2:
                self._pass_over()

    def report_reached(self, target: FloatArray) -> None:
        self.frontier.report_reached(target)

    def decide(self, grid: OccupancyGrid, pose: FloatArray, context: Any = None) -> Decision | None:
        """The next target (SLAM map frame, m) on the way to the current viewpoint, held;
        or frontier's decision where the route has no way on (see the class docstring)."""
        pose = np.asarray(pose, dtype=np.float64)
        view = _MapView(grid, pose, self.robot_radius_m)
        while self._next < len(self.route.points):
            v_world = self.route.points[self._next]
            v = pose2.transform_points(pose2.inverse(self._t), v_world[None])[0]
            if view.is_free(v) and visible_unknown_m2(grid, v[None])[0] < self.seen_m2:
                self._pass_over()  # already seen: nothing left to go there for
                continue
            way = self._way_on(view, pose, v_world)
            near = way.target is not None and math.hypot(*(way.target - pose[:2])) < self.near_m
            if near and way.walled_in:
                # the map shows the way on but the planner cannot take it (a door
                # narrower in the map than in the truth): no decision here opens it; a
                # re-plan comes back for what the viewpoint would see
                self._pass_over()
                self._last = None
                continue
            repeat = (  # the same target again, from where the robot was given it
                way.target is not None
                and self._last is not None
                and math.hypot(*(way.target - self._last[:2])) < 0.3
                and math.hypot(*(pose[:2] - self._last[2:])) < 0.3
            )
            if way.target is None or (near and not way.last_leg) or repeat:
                # no headway: the way on is not seen yet, or the planner stops short of
                # it; a frontier near the robot may open it, a far one leads off the
                # route (and back), so then, or after three stalls, pass the viewpoint
                self._stalls += 1
                self._last = None
                d = self.frontier.decide(grid, pose, context) if self._stalls <= 3 else None
                if d is None or math.hypot(*(d.target - pose[:2])) > self.local_m:
                    self._pass_over()
                    continue
                self.on_route = False
                return d
            self._last = np.concatenate([way.target, pose[:2]])
            if way.last_leg:
                self._next += 1  # the last leg: the viewpoint itself
                self._fails = self._stalls = 0
            self.on_route = True
            return Decision(
                target=way.target,
                look_at=way.look_at,  # face the way on: the unseen cells next on the route
                hold=True,
                look_around_m2=self.look_around_m2,
                info={"oracle_viewpoint": self._next, "oracle_replans": self.replans},
            )
        moved = self._replan_xy is None or math.hypot(*(pose[:2] - self._replan_xy)) > 1.0
        if self.replans < self.max_replans and moved and self._replan(grid, pose):
            # (not again from where the last re-plan was made: its route had no way on
            # from here either, and frontier takes the robot elsewhere first)
            self._replan_xy = pose[:2].copy()
            return self.decide(grid, pose, context)
        self.on_route = False
        return self.frontier.decide(grid, pose, context)

    def _way_on(self, view: _MapView, pose: FloatArray, v_world: FloatArray) -> _WayOn:
        """How far the map lets the robot follow the truth's path to viewpoint
        ``v_world`` (world m) now.

        The way on ends at the first run of unknown cells longer than ``gap_m`` (one
        the lidar has not hit yet does not stop it; the run loop's planner goes round
        it) or of wall cells longer than ``wall_m`` (a wall cell or two: the map's
        drift against the truth; more: the map shows no way through), ``stand_off_m``
        short of it. The target is the farthest point of that stretch the planner can
        reach on the map (bare footprint)."""
        res = view.grid.resolution
        robot_world = pose2.transform_points(self._t, pose[None, :2])[0]
        path = pose2.transform_points(
            pose2.inverse(self._t),
            (self._paths.centred_path if self.centred else self._paths.path)(robot_world, v_world),
        )
        unseen, walled, reach = view.along(path)
        near_robot = np.hypot(*(path - pose[:2]).T) < 0.4  # its own (maybe unseen) cells
        runs = [
            _first_long_run(unseen & ~near_robot, max(1, round(self.gap_m / res))),
            _first_long_run(walled & ~near_robot, max(1, round(self.wall_m / res))),
        ]
        bad = min((r for r in runs if r is not None), default=None)
        end = len(path) - 1 if bad is None else max(0, bad - round(self.stand_off_m / res))
        reach[end + 1 :] = False
        far = np.flatnonzero(reach)
        return _WayOn(
            target=path[far[-1]] if len(far) else None,
            look_at=None if bad is None else path[bad],
            last_leg=bad is None and len(far) > 0 and far[-1] == len(path) - 1,
            walled_in=len(far) > 0 and far[-1] < end - round(self.stand_off_m / res),
        )

    def seen_mask(self, grid: OccupancyGrid) -> NDArray[np.bool_]:
        """Per explorable cell of the world (:func:`explorable_cells`): known (free or
        occupied) on the SLAM map ``grid``."""
        xy = pose2.transform_points(pose2.inverse(self._t), self._cells)
        ij = grid.world_to_cell(xy)
        h, w = grid.data.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        out = np.zeros(len(xy), dtype=bool)
        out[inside] = grid.data[ij[inside, 1], ij[inside, 0]] >= 0
        return out

    def _replan(self, grid: OccupancyGrid, pose: FloatArray) -> bool:
        """The route is done but the map short of the target: a new route over what is
        still unseen, from here. False when the map already holds the target."""
        seen = self.seen_mask(grid)
        if seen.mean() >= self.coverage:
            return False
        self.replans += 1
        here = pose2.transform_points(self._t, np.asarray(pose, dtype=np.float64)[None, :2])[0]
        self.route = self._rest.plan(seen, here)
        self._next = self._fails = self._stalls = 0
        self._last = None
        n = len(self.route.points)
        log.debug("oracle: re-planned %d viewpoints with %.3f seen", n, seen.mean())
        return n > 0
