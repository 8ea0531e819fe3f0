"""``plan()``: a collision-free path on the inflated grid, or the reason there is none.

Order of checks (cheap first): start and goal cells (blocked / escape / snap), then
connectivity (``scipy.ndimage.label`` on the traversable mask: different components are
``unreachable`` at once, without calling OMPL), then the planner (OMPL or the grid search),
then shortening (vertex string-pulling), a push of the corners away from obstacles where
the free space allows it, and a final exact re-check of every segment.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.planning.costmap import Costmap
from maslam.planning.errors import PlanningError
from maslam.planning.grid_search import grid_shortest_path, polyline_length, string_pull_local
from maslam.slam.grid import OccupancyGrid

log = logging.getLogger(__name__)

PLANNER_NAMES = ("rrtconnect", "prmstar", "bitstar", "rrtstar", "grid")
REASONS = ("ok", "start_blocked", "goal_blocked", "unreachable", "timeout")


@dataclass
class PlanResult:
    """Outcome of :func:`plan`.

    ``path`` is ``(N, 2)`` float64 world metres from the start to the goal (``None`` unless
    ``ok``); ``reason`` is one of :data:`REASONS`; ``length_m`` the path length (``inf``
    when not ok); ``plan_ms`` the wall time of the call; ``escaped_start`` whether the path
    first leaves the inflation zone around the start; ``planner`` the planner that produced
    the path (``"grid"`` when the fallback did).
    """

    ok: bool
    path: NDArray[np.float64] | None
    reason: str
    length_m: float
    plan_ms: float
    escaped_start: bool = False
    planner: str = ""


def _fail(reason: str, t0: float, planner: str) -> PlanResult:
    return PlanResult(
        False, None, reason, math.inf, (time.perf_counter() - t0) * 1e3, planner=planner
    )


def shorten_local(cm: Costmap, pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Drop every vertex that a valid direct segment can skip (farthest first)."""
    if len(pts) <= 2:
        return pts
    out = [pts[0]]
    i, n = 0, len(pts)
    while i < n - 1:
        j = n - 1
        while j > i + 1 and not cm.segment_valid_local(pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    return np.asarray(out)


def densify(pts: NDArray[np.float64], step_m: float) -> NDArray[np.float64]:
    """Insert vertices so that no segment of the polyline ``(N, 2)`` is longer than
    ``step_m`` (m); shortening can then cut from the middle of long segments."""
    out = [pts[:1]]
    for a, b in itertools.pairwise(pts):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / step_m))
        out.append(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    return np.vstack(out)


def tighten_local(cm: Costmap, pts: NDArray[np.float64], rounds: int = 2) -> NDArray[np.float64]:
    """Slide interior vertices towards the chord of their neighbours while both edges stay
    valid (bisection): removes the slack that sampling leaves at the corners."""
    p = pts.copy()
    for _ in range(rounds):
        for k in range(1, len(p) - 1):
            a, b, c = p[k - 1], p[k], p[k + 1]
            ab, ac = c - a, b - a
            denom = float(ab @ ab)
            if denom < 1e-12:
                continue
            foot = a + ab * float(np.clip((ac @ ab) / denom, 0.0, 1.0))
            lo, hi = 0.0, 1.0
            for _ in range(6):
                mid = 0.5 * (lo + hi)
                q = b + (foot - b) * mid
                if cm.segment_valid_local(a, q) and cm.segment_valid_local(q, c):
                    lo = mid
                else:
                    hi = mid
            if lo > 0.0:
                p[k] = b + (foot - b) * lo
    return p


def push_corners_local(
    cm: Costmap, pts: NDArray[np.float64], extra_m: float
) -> NDArray[np.float64]:
    """Move interior vertices up the clearance gradient until they have ``extra_m`` more
    clearance than the inflation asks for, as far as both adjacent edges stay valid.

    A follower cuts corners a little; a shortest path's corners touch the inflation zone,
    so without this the robot would brush the inflated obstacle at every turn.
    """
    if extra_m <= 0 or len(pts) <= 2:
        return pts
    gu, gv = cm.clearance_gradient()
    want = cm.inflation_m + extra_m
    p = pts.copy()
    for k in range(1, len(p) - 1):
        c = float(cm.clearance_at_local(p[k : k + 1])[0])
        if c >= want:
            continue
        ij = cm.local_cells(p[k : k + 1])[0]
        g = np.array([gu[ij[1], ij[0]], gv[ij[1], ij[0]]])
        ng = float(np.linalg.norm(g))
        if ng < 1e-9:
            continue
        step = (want - c) * g / ng
        for frac in (1.0, 0.5, 0.25):
            q = p[k] + step * frac
            if cm.segment_valid_local(p[k - 1], q) and cm.segment_valid_local(q, p[k + 1]):
                p[k] = q
                break
    return p


def _escape(cm: Costmap, s_local: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The centre of the nearest traversable cell, if the straight way there crosses no
    occupied cell (the start's own cell excepted) and lies within 1.5 m."""
    ij = cm.local_cells(s_local[None])[0]
    h, w = cm.shape
    if not (0 <= ij[0] < w and 0 <= ij[1] < h) or not cm.traversable.any():
        return None
    near = cm.nearest_traversable()
    tj, ti = int(near[0, ij[1], ij[0]]), int(near[1, ij[1], ij[0]])
    target = cm.cell_centres_local([[ti, tj]])[0]
    if np.linalg.norm(target - s_local) > 1.5 or cm.segment_hits_occupied_local(s_local, target):
        return None
    return target


def plan(
    grid_or_costmap: OccupancyGrid | Costmap,
    start: ArrayLike,
    goal: ArrayLike,
    *,
    planner: str = "rrtconnect",
    time_budget_s: float = 0.05,
    seed: int | None = None,
    robot_radius_m: float = 0.25,
    margin_m: float = 0.05,
    unknown_traversable: bool = False,
    comfort_clearance_m: float = 0.1,
    goal_snap_m: float = 0.0,
    grid_fallback: bool = True,
    push_spacing_m: float = 0.0,
) -> PlanResult:
    """Plan a path from ``start`` ``(2,)`` or ``(3,)`` (world m, yaw ignored) to ``goal``.

    ``grid_or_costmap``: an :class:`OccupancyGrid` (inflated here with ``robot_radius_m``,
    ``margin_m``, ``unknown_traversable``) or a prebuilt :class:`Costmap` (reuse it for
    many queries on one map: its graph and OMPL set-up are cached). ``planner``: one of
    :data:`PLANNER_NAMES`. ``time_budget_s`` bounds OMPL (solve + simplification); when it
    runs out and ``grid_fallback`` is set, the grid search answers (``planner="grid"`` in
    the result), otherwise the reason is ``"timeout"``. ``seed`` seeds OMPL (effective
    once per process, before its first use). A start inside the inflation zone first
    escapes to the nearest traversable cell (``escaped_start``); a goal in the inflation
    zone moves to the nearest traversable cell within ``goal_snap_m`` that the start can
    reach (0, or none there: reported as
    ``goal_blocked``), a goal in unknown or occupied space is ``goal_blocked``.
    The path's vertices are pushed up the clearance field until they have
    ``comfort_clearance_m`` (m) beyond the inflation, where both adjacent edges stay
    valid; ``push_spacing_m`` > 0 first inserts a vertex every that many metres, so that
    straight edges past a corner (a door jamb) move away from it too.
    """
    t0 = time.perf_counter()
    if planner not in PLANNER_NAMES:
        raise PlanningError(f"planner must be one of {', '.join(PLANNER_NAMES)}, got {planner!r}")
    if not (math.isfinite(time_budget_s) and time_budget_s > 0):
        raise PlanningError(f"time_budget_s must be > 0 s, got {time_budget_s}")
    if isinstance(grid_or_costmap, Costmap):
        cm = grid_or_costmap
    elif isinstance(grid_or_costmap, OccupancyGrid):
        cm = Costmap.from_grid(
            grid_or_costmap,
            robot_radius_m=robot_radius_m,
            margin_m=margin_m,
            unknown_traversable=unknown_traversable,
        )
    else:
        raise PlanningError("plan() needs an OccupancyGrid or a Costmap")
    s_w = np.asarray(start, dtype=np.float64).reshape(-1)
    g_w = np.asarray(goal, dtype=np.float64).reshape(-1)
    if s_w.size not in (2, 3) or g_w.size < 2 or not np.all(np.isfinite(s_w[:2])):
        raise PlanningError("plan() start must be (2,) or (3,) and goal (2,), finite metres")
    if not np.all(np.isfinite(g_w[:2])):
        raise PlanningError("plan() goal must be finite metres")
    s_l = cm.to_local(s_w[:2])[0]
    g_l = cm.to_local(g_w[:2])[0]
    h, w = cm.shape

    # ----------------------------------------------------------------- goal
    g_ij = cm.local_cells(g_l[None])[0]
    if not (0 <= g_ij[0] < w and 0 <= g_ij[1] < h):
        return _fail("goal_blocked", t0, planner)
    goal_pts = [g_l]
    snap_goal = False
    if not cm.traversable[g_ij[1], g_ij[0]]:
        known_free = not cm.occupied[g_ij[1], g_ij[0]] and (
            cm.unknown_traversable or not cm.unknown[g_ij[1], g_ij[0]]
        )
        if goal_snap_m <= 0 or not known_free or not cm.traversable.any():
            return _fail("goal_blocked", t0, planner)
        snap_goal = True

    # ---------------------------------------------------------------- start
    s_ij = cm.local_cells(s_l[None])[0]
    if not (0 <= s_ij[0] < w and 0 <= s_ij[1] < h):
        return _fail("start_blocked", t0, planner)
    prefix: list[NDArray[np.float64]] = []
    escaped = False
    if not cm.traversable[s_ij[1], s_ij[0]]:
        target = _escape(cm, s_l)
        if target is None:
            return _fail("start_blocked", t0, planner)
        prefix = [s_l]
        s_l = target
        s_ij = cm.local_cells(s_l[None])[0]
        escaped = True

    if snap_goal:  # the nearest traversable cell within goal_snap_m the start can reach
        snapped_ij = _snap_in_component(cm, g_l, goal_snap_m, int(cm.labels[s_ij[1], s_ij[0]]))
        if snapped_ij is None:
            return _fail("goal_blocked", t0, planner)
        g_ij = snapped_ij
        g_l = cm.cell_centres_local(g_ij[None])[0]
        goal_pts = [g_l]

    # --------------------------------------------------------- connectivity
    ls = cm.labels[s_ij[1], s_ij[0]]
    lg = cm.labels[g_ij[1], g_ij[0]]
    if ls == 0 or lg == 0 or ls != lg:
        return _fail("unreachable", t0, planner)

    # -------------------------------------------------------------- planner
    used = planner
    core: NDArray[np.float64] | None = None
    if np.array_equal(s_ij, g_ij) or cm.segment_valid_local(s_l, g_l):
        core = np.vstack([s_l, g_l])
    elif planner != "grid":
        from maslam.planning import ompl_facade

        if seed is not None:
            ompl_facade.set_seed(seed)
        core, _ = ompl_facade.solve(
            cm,
            s_l,
            g_l,
            planner=planner,
            time_budget_s=time_budget_s,
            refine=lambda q: tighten_local(cm, shorten_local(cm, densify(q, 1.0))),
        )
        if core is None and not grid_fallback:
            return _fail("timeout", t0, planner)
        if core is None:
            log.debug("OMPL %s found no path in %.3f s: grid fallback", planner, time_budget_s)
    if core is None:
        cells = grid_shortest_path(cm, s_ij, g_ij)
        if cells is None:  # cannot happen after the label check; kept for safety
            return _fail("unreachable", t0, planner)
        used = "grid"
        pts = np.vstack([s_l, cm.cell_centres_local(cells), g_l])
        core = tighten_local(cm, shorten_local(cm, string_pull_local(cm, pts)))

    # With push_spacing_m, the path first gets a vertex every push_spacing_m, so that
    # straight edges (through a door, past a jamb) are pushed clear too, not only corners.
    to_push = densify(core, push_spacing_m) if push_spacing_m > 0 else core
    pushed = push_corners_local(cm, to_push, comfort_clearance_m)
    if _valid_local(cm, pushed):
        core = pushed
    elif not _valid_local(cm, core):  # pragma: no cover - defensive re-check
        log.warning("planner returned an invalid path; using the grid search")
        cells = grid_shortest_path(cm, s_ij, g_ij)
        if cells is None:
            return _fail("unreachable", t0, planner)
        used = "grid"
        core = np.vstack([s_l, cm.cell_centres_local(cells), g_l])

    pts = np.vstack([*prefix, core]) if prefix else core
    if len(goal_pts) and np.linalg.norm(pts[-1] - goal_pts[-1]) > 1e-9:
        pts = np.vstack([pts, goal_pts[-1]])
    path = cm.to_world(_dedupe(pts))
    return PlanResult(
        True,
        path,
        "ok",
        polyline_length(path),
        (time.perf_counter() - t0) * 1e3,
        escaped_start=escaped,
        planner=used,
    )


def _snap_in_component(
    cm: Costmap, g_l: NDArray[np.float64], radius_m: float, label: int
) -> NDArray[np.int64] | None:
    """The traversable cell ``[i, j]`` of component ``label`` nearest to the grid-frame
    point ``g_l`` (m) within ``radius_m``, or ``None`` (label 0: the start has none)."""
    if label == 0:
        return None
    h, w = cm.shape
    r = math.ceil(radius_m / cm.resolution) + 1
    gi, gj = (int(v) for v in cm.local_cells(g_l[None])[0])
    i0, i1, j0, j1 = max(gi - r, 0), min(gi + r + 1, w), max(gj - r, 0), min(gj + r + 1, h)
    jj, ii = np.nonzero(cm.labels[j0:j1, i0:i1] == label)
    if len(ii) == 0:
        return None
    cells = np.column_stack([ii + i0, jj + j0])
    d = np.linalg.norm(cm.cell_centres_local(cells) - g_l, axis=1)
    k = int(np.argmin(d))
    return cells[k].astype(np.int64) if d[k] <= radius_m else None


def _valid_local(cm: Costmap, pts: NDArray[np.float64]) -> bool:
    return all(cm.segment_valid_local(pts[k], pts[k + 1]) for k in range(len(pts) - 1))


def _dedupe(pts: NDArray[np.float64]) -> NDArray[np.float64]:
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9
    out = pts[keep]
    if len(out) == 1:
        out = np.vstack([out, out])
    return out
