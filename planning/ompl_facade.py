"""The one module that talks to OMPL 2.x; everything else sees numpy arrays.

Plans in the costmap's grid frame (metres) in a 2D ``RealVectorStateSpace``. States are
valid when their cell is traversable; a Python ``MotionValidator`` checks a whole edge with
one exact grid traversal (numpy) instead of OMPL's per-state discretisation. Validity
callbacks return Python ``bool`` (a numpy bool crashes ``solve()`` in the nanobind build).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.planning.costmap import Costmap, segment_clear
from maslam.planning.errors import PlanningError

log = logging.getLogger(__name__)

PLANNERS = ("rrtconnect", "prmstar", "bitstar", "rrtstar")
_seeded = False


def _ompl() -> tuple[Any, Any, Any]:
    global _seeded
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    if not _seeded:
        ou.setLogLevel(ou.LOG_WARN if log.isEnabledFor(logging.DEBUG) else ou.LOG_ERROR)
        _seeded = True
    return ob, og, ou


class _Context:
    """One OMPL problem set-up per costmap (reused across queries)."""

    def __init__(self, cm: Costmap) -> None:
        ob, og, _ = _ompl()
        self.cm = cm
        trav = cm.traversable
        h, w = trav.shape
        res = cm.resolution
        self.space = ob.RealVectorStateSpace(2)
        bounds = ob.RealVectorBounds(2)
        # sample only the bounding box of the traversable cells
        jj, ii = np.nonzero(trav) if trav.any() else (np.array([0, h - 1]), np.array([0, w - 1]))
        bounds.setLow(0, float(ii.min()) * res)
        bounds.setHigh(0, float(ii.max() + 1) * res - 1e-6)
        bounds.setLow(1, float(jj.min()) * res)
        bounds.setHigh(1, float(jj.max() + 1) * res - 1e-6)
        self.space.setBounds(bounds)
        self.ss = og.SimpleSetup(self.space)

        def valid(state: Any) -> bool:
            i = math.floor(state[0] / res)
            j = math.floor(state[1] / res)
            if i < 0 or j < 0 or i >= w or j >= h:
                return False
            return bool(trav[j, i])

        self._valid = valid
        self.ss.setStateValidityChecker(valid)
        si = self.ss.getSpaceInformation()

        # The edge check holds the traversability array, not the costmap: the costmap's
        # cache holds this context, and a cycle through OMPL's C++ objects (which Python's
        # collector cannot see into) would keep them all alive to interpreter exit, where
        # nanobind reports them as leaks.
        class _EdgeValidator(ob.MotionValidator):
            def checkMotion(self, s1: Any, s2: Any, *rest: Any) -> bool:
                return segment_clear(trav, res, (s1[0], s1[1]), (s2[0], s2[1]))

        self.mv = _EdgeValidator(si)
        si.setMotionValidator(self.mv)
        self.si = si
        self.planners: dict[str, Any] = {}

    def planner(self, name: str) -> Any:
        _, og, _ = _ompl()
        if name not in self.planners:
            cls = {
                "rrtconnect": og.RRTConnect,
                "prmstar": og.PRMstar,
                "bitstar": og.BITstar,
                "rrtstar": og.RRTstar,
            }[name]
            p = cls(self.si)
            if name in ("rrtconnect", "rrtstar"):
                # Measured on env1..env4: 1-2 m edges solve fastest (long edges fail often).
                p.setRange(1.5)
            self.planners[name] = p
        return self.planners[name]


def _context(cm: Costmap) -> _Context:
    ctx = cm.cache.get("ompl")
    if ctx is None:
        ctx = _Context(cm)
        cm.cache["ompl"] = ctx
    return ctx


_rng_started = False


def set_seed(seed: int) -> None:
    """Seed OMPL's global random generator; OMPL accepts this only before its first
    sampling, so later calls are ignored (a debug message says so)."""
    global _rng_started
    if _rng_started:
        log.debug("OMPL sampling already started: seed %d ignored", seed)
        return
    _, _, ou = _ompl()
    ou.RNG.setSeed(int(seed))
    _rng_started = True


def solve(
    cm: Costmap,
    start_local: NDArray[np.float64],
    goal_local: NDArray[np.float64],
    *,
    planner: str = "rrtconnect",
    time_budget_s: float = 0.05,
    refine: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = None,
) -> tuple[NDArray[np.float64] | None, str]:
    """Plan between two valid grid-frame points (m) with one of :data:`PLANNERS`.

    Returns ``(path (N, 2) grid-frame metres, "ok")`` or ``(None, "timeout")``. Each raw
    solution goes through OMPL's vertex reduction and then ``refine`` (the caller's
    shortening). RRTConnect stops at its first solution, so it is re-run while 50 % of
    ``time_budget_s`` lasts and the shortest refined path is kept (an anytime
    best-of-N); the optimising planners get one solve of 70 % of the budget.
    """
    if planner not in PLANNERS:
        raise PlanningError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    global _rng_started
    t0 = time.perf_counter()
    _rng_started = True
    ctx = _context(cm)
    ss = ctx.ss
    p = ctx.planner(planner)
    s = ctx.space.allocState()
    g = ctx.space.allocState()
    s[0], s[1] = float(start_local[0]), float(start_local[1])
    g[0], g[1] = float(goal_local[0]), float(goal_local[1])
    straight = float(np.hypot(*(np.asarray(goal_local) - np.asarray(start_local))))
    anytime = planner == "rrtconnect"
    # RRTConnect: the first solve may use 40 % of the budget (then the caller's grid
    # fallback still fits in it), further anytime solves run until 50 %.
    first_deadline = t0 + time_budget_s * (0.4 if anytime else 0.7)
    deadline = t0 + time_budget_s * (0.5 if anytime else 0.7)
    best: NDArray[np.float64] | None = None
    best_len = math.inf
    while True:
        left = (deadline if best is not None else first_deadline) - time.perf_counter()
        if left <= 0.0005:
            break
        ss.clear()
        ss.setPlanner(p)
        ss.setStartAndGoalStates(s, g, 1e-9)
        status = ss.solve(left)
        if not (ss.haveExactSolutionPath() and "Exact" in str(status)):
            break
        path = ss.getSolutionPath()
        ss.getPathSimplifier().reduceVertices(path)
        n = path.getStateCount()
        out = np.empty((n, 2))
        for k in range(n):
            st = path.getState(k)
            out[k, 0], out[k, 1] = st[0], st[1]
        if refine is not None:
            out = refine(out)
        length = float(np.sum(np.linalg.norm(np.diff(out, axis=0), axis=1)))
        if length < best_len:
            best, best_len = out, length
        if not anytime or best_len <= 1.01 * straight:
            break
    if best is None:
        return None, "timeout"
    return best, "ok"
