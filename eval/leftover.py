"""What a run has left behind: the clairvoyant rest at given completeness levels.

Two explorers can reach the same completeness after the same path length and still
differ in what the rest will cost: one has swept the building in order, the other has
left pockets all over it. :class:`LeftoverProbe` measures that. The first time the map
holds a level's fraction of the explorable area, the privileged oracle
(:class:`maslam.decision.oracle.RestPlanner`) plans, on the true map, a short route from
the robot's true position that sees the rest up to the run's stop fraction. Its length
(m) is the leftover: about the path a driver that knows the map would still need from
that state. The planner's route is short, not the shortest, and planned afresh at each
level, so compare methods at the same level by it; the path a run then drives is
recorded beside it, but the ratio of the two is no efficiency (the oracle, driving the
route it planned at the start, needs less than a fresh plan from its own state).

Turned on by ``eval.leftover_at`` (a list of levels; empty: off). Each level costs one
route plan (about 1-10 s of wall time on env2-4); the run itself is unchanged.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.eval.coverage import CoverageLog, CoverageScorer
from maslam.eval.errors import EvalError
from maslam.sim.worlds import World
from maslam.slam.grid import OccupancyGrid

log = logging.getLogger(__name__)


class LeftoverProbe:
    """Plans the clairvoyant rest of a run at each of ``levels`` (completeness fractions
    in (0, ``coverage``)), once each, the first time the run's coverage reaches it.

    ``coverage``: the fraction the rest is planned to (the run's stop fraction);
    ``range_m`` and ``fov_rad``: the lidar (m, rad); ``robot_radius_m``: the clearance
    the route keeps (m). :attr:`rows` holds one dict per level reached, in order."""

    def __init__(
        self,
        world: World,
        levels: tuple[float, ...] | list[float],
        *,
        coverage: float = 0.93,
        range_m: float = 8.0,
        fov_rad: float = math.pi,
        robot_radius_m: float = 0.25,
    ) -> None:
        lv = sorted(float(x) for x in levels)
        if not lv:
            raise EvalError("leftover levels: give at least one completeness level")
        if not 0.0 < coverage < 1.0:
            raise EvalError(f"leftover coverage must be in (0, 1), got {coverage}")
        bad = [x for x in lv if not 0.0 < x < coverage]
        if bad:
            raise EvalError(
                f"leftover levels must lie in (0, {coverage:g}) (the fraction the rest is "
                f"planned to), got {bad}"
            )
        from maslam.decision.oracle import RestPlanner

        self.levels = tuple(lv)
        self.coverage = float(coverage)
        self.planner = RestPlanner(
            world,
            coverage=coverage,
            range_m=range_m,
            fov_rad=fov_rad,
            robot_radius_m=robot_radius_m,
        )
        self.rows: list[dict[str, Any]] = []

    @property
    def pending(self) -> bool:
        """True while a level has not been reached yet."""
        return len(self.rows) < len(self.levels)

    def sample(
        self,
        cov: float,
        scorer: CoverageScorer,
        grid: OccupancyGrid,
        truth_xy: NDArray[np.float64],
        time_s: float,
        length_m: float,
    ) -> None:
        """Called with each coverage sample ``cov`` of the SLAM map ``grid`` (scored by
        ``scorer``), the robot's true position ``truth_xy`` (world m), robot time (s) and
        path length so far (m): plans the rest for every level ``cov`` has just reached
        (one plan for several levels reached at once)."""
        new = [q for q in self.levels[len(self.rows) :] if cov >= q]
        if not new:
            return
        seen = scorer.known_mask(grid)
        route = self.planner.plan(seen, np.asarray(truth_xy, dtype=np.float64)[:2])
        for q in new:
            self.rows.append(
                {
                    "level": q,
                    "completeness": float(cov),
                    "time_s": float(time_s),
                    "length_m": float(length_m),
                    "rest_route_m": float(route.length_m),
                    "rest_viewpoints": len(route.points),
                    "rest_sees": float(route.coverage),
                    "planned_to": self.coverage,
                }
            )
            log.info(
                "leftover at %.0f %%: %.1f m driven, the clairvoyant rest %.1f m (%d viewpoints)",
                100 * q,
                length_m,
                route.length_m,
                len(route.points),
            )


def leftover_metrics(rows: list[dict[str, Any]], log_: CoverageLog) -> list[dict[str, Any]]:
    """``metrics.json``'s ``leftover``: each probe row with the path the run then drove
    to the fraction the rest was planned to (``driven_rest_m``, m; None when the run
    never got there)."""
    out = []
    for r in rows:
        _, length = log_.first_reaching(r["planned_to"])
        d = dict(r)
        d["driven_rest_m"] = None if length is None else float(length - r["length_m"])
        out.append(d)
    return out
