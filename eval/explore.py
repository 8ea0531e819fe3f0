"""The exploration loop: sim -> slam -> structure -> explorer -> planning -> sim.

The SLAM estimate, never the ground truth, feeds mapping, the structured map, the
explorer, the planner and the follower. Ground truth is used only for scoring
(coverage against the world's explorable area, ATE). Time is robot (sim) time; the
wall time spent deciding (structured map + explorer + global plan) is measured
separately as the decision latency.

Two modes share everything but the motion:

- ``physics``: the pybullet robot, a 10 Hz lidar, the follower sending (v, w) at the
  control rate; re-decides on arrival, on failure, and when the target stops being
  worth it (no unknown space left near it).
- ``fast``: the kinematic robot drives each planned path in one call, scanning every
  0.25 m / 30 deg; the path planned in the SLAM frame is executed *relative to the
  robot's true pose* (``T_world_true * T_slam_est^-1``), so localization error still
  shows up as it would on a real robot.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.decision.candidates import look_around, visible_unknown_m2
from maslam.decision.explorer import (
    FACE_MIN_TURN_RAD,
    RETIRE_RADIUS_M,
    Explorer,
    unknown_near,
)
from maslam.eval.coverage import CoverageLog, CoverageScorer, aligned_coverage
from maslam.eval.errors import EvalError
from maslam.eval.leftover import LeftoverProbe, leftover_metrics
from maslam.planning import Follower, Limits, plan, polyline_length, smooth
from maslam.planning.follower import (
    BLOCKED_NOISE_M,
    blocked_clearance,
    nearest_occupied_m,
    polyline_blockers,
)
from maslam.sim.worlds import World
from maslam.slam import pose2
from maslam.slam.grid import OccupancyGrid
from maslam.slam.pipeline import SlamPipeline
from maslam.slam.readers import LogFrame, as_logged
from maslam.structure.config import StructureParams
from maslam.structure.state import StructureState

log = logging.getLogger(__name__)


FloatArray = NDArray[np.float64]

#: physics mode: a path blocked before the robot moved this far (m, odometry) was
#: blocked at once; ``make_room_after`` of those in a row and the robot backs off
AT_ONCE_M = 0.05
#: backing off to make room: the map is checked for the footprint every this many m
#: behind the robot, and the robot backs at this speed (m/s)
MAKE_ROOM_STEP_M = 0.05
MAKE_ROOM_SPEED_MPS = 0.1
#: a trapped robot squeezes by ``squeeze_m``, then by twice that when that finds nothing,
#: never below this share of its radius
SQUEEZE_STEPS = 2
MIN_SQUEEZED_SHARE = 0.5


@dataclass
class RunRecord:
    """Everything a run produced, for metrics, files and figures."""

    world: str
    method: str
    seed: int
    mode: str
    explorable_area_m2: float
    coverage: CoverageLog = field(default_factory=CoverageLog)
    scan_times_ns: list[int] = field(default_factory=list)
    gt_poses: list[FloatArray] = field(default_factory=list)
    odom_poses: list[FloatArray] = field(default_factory=list)
    targets: list[FloatArray] = field(default_factory=list)
    unreachable: int = 0  # targets given up with no plan found
    # targets given up on the way after a plan was found: blocked again and again, the
    # follower failed or timed out (physics), or blocked before the robot moved (fast)
    abandoned: int = 0
    squeezed: int = 0  # decisions made with the squeezed footprint
    # how each followed path ended: arrived, target_explored (no unknown left near it),
    # blocked_replan, failed, timeout (physics); arrived or stopped_short (fast mode)
    outcomes: dict[str, int] = field(default_factory=dict)
    decision_ms: list[float] = field(default_factory=list)
    decisions: int = 0
    collisions: int = 0
    look_arounds: int = 0  # turns made on arrival towards more unknown (look_around_m2)
    body_turns: int = 0  # in-place turns towards the path by the follower's body check
    room_backoffs: int = 0  # backing off after paths blocked before the robot moved (physics)
    time_s: float = 0.0
    length_m: float = 0.0
    natural_stop: bool = False
    partial: bool = False
    wall_s: float = 0.0
    stop_reason: str = ""
    frames: list[NDArray[np.uint8]] = field(default_factory=list)
    # one row per followed path (PATH_COLUMNS): where it started and ended, its target,
    # its planned length and how it ended (an outcome above; run_end for the path under
    # way when the run stopped; replaced, never expected, for a path that got no outcome
    # before the next one started); SLAM-frame metres, robot seconds
    paths: list[tuple[float | str, ...]] = field(default_factory=list)
    # the clairvoyant rest at completeness levels (maslam.eval.leftover; None: not probed)
    leftover: list[dict[str, Any]] | None = None
    # SLAM's inputs, one frame per scan (the scan and the odometry pose at its time), when
    # the run records them (``record_inputs``; eval.record writes them as a bag)
    inputs: list[LogFrame] | None = None


#: the columns of ``paths.csv`` (one row per followed path; positions in the SLAM frame,
#: metres; times robot seconds; lengths driven metres since the start of the run)
PATH_COLUMNS = (
    "start_time_s",
    "start_length_m",
    "start_x_m",
    "start_y_m",
    "target_x_m",
    "target_y_m",
    "planned_m",
    "end_time_s",
    "end_length_m",
    "end_x_m",
    "end_y_m",
    "outcome",
)


class ExplorationRun:
    """One exploration of ``world`` by ``explorer`` with SLAM in the loop.

    ``robot`` is a :class:`maslam.sim.source.SensorSource` (physics or fast); ``slam`` a
    :class:`SlamPipeline`. ``progress`` is called about once per robot-second with the
    current record.
    """

    def __init__(
        self,
        world: World,
        explorer: Explorer,
        robot: Any,
        slam: SlamPipeline,
        *,
        mode: str,
        seed: int = 0,
        max_time_s: float = 1800.0,
        control_rate_hz: float = 10.0,
        recheck_period_s: float = 1.0,
        retire_radius_m: float = RETIRE_RADIUS_M,
        fast_check_every_m: float = 0.5,
        blocker_memory_s: float = 60.0,
        limits: Limits | None = None,
        plan_time_budget_s: float = 0.05,
        planner: str | None = None,
        lookahead_m: float = 0.35,
        robot_radius_m: float = 0.25,
        inflation_margin_m: float = 0.05,
        max_plan_failures: int = 25,
        frame_every_s: float | None = None,
        stop_coverage: float | None = None,
        progress: Callable[[RunRecord], None] | None = None,
        fallback_margins_m: tuple[float, ...] = (0.05, 0.0),
        goal_snap_m: float = 0.5,
        tight_speed_mps: float = 0.25,
        tight_lookahead_m: float = 0.2,
        push_spacing_m: float = 0.25,
        body_radius_m: float = 0.25,
        body_check_m: float = 0.1,
        make_room_after: int = 8,
        make_room_m: float = 0.2,
        squeeze_m: float = 0.05,
        trapped_fraction: float = 0.1,
        squeeze_frontier_m: float = 2.0,
        structure: StructureParams | None = None,
        retire_view_fraction: float = 0.3,
        retire_view_min_m2: float = 0.0,
        look_around_m2: float = 0.0,
        lidar_fov_rad: float = math.pi,
        lidar_range_m: float = 8.0,
        leftover: LeftoverProbe | None = None,
        record_inputs: bool = False,
    ) -> None:
        if mode not in ("physics", "fast"):
            raise EvalError(f"mode must be physics or fast, got {mode!r}")
        self.world = world
        self.explorer = explorer
        self._path_row: tuple[float, ...] | None = None  # the paths.csv row under way
        self.robot = robot
        self.slam = slam
        self.mode = mode
        self.seed = seed
        self.max_time_s = max_time_s
        self.dt = 1.0 / control_rate_hz
        if not recheck_period_s > 0:
            raise EvalError(f"recheck_period_s must be > 0 s, got {recheck_period_s}")
        self.recheck_period_s = float(recheck_period_s)
        # a target whose surroundings (this radius) hold no unknown cell is retired on
        # the way: checked every recheck period (physics) or path part (fast)
        self.retire_radius_m = float(retire_radius_m)
        # ... or once the unknown area visible from it has fallen below this fraction of
        # its area when chosen (0: off)
        if not 0.0 <= retire_view_fraction < 1.0:
            raise EvalError(f"retire_view_fraction must be in [0, 1), got {retire_view_fraction}")
        self.retire_view_fraction = float(retire_view_fraction)
        # ... but never by its view when that view was below this area (m^2) when chosen:
        # a remnant's small view is mostly seen long before the robot gets there
        if retire_view_min_m2 < 0:
            raise EvalError(f"retire_view_min_m2 must be >= 0, got {retire_view_min_m2}")
        self.retire_view_min_m2 = float(retire_view_min_m2)
        self._target_view0_m2 = 0.0  # the current target's visible unknown area when chosen
        self._hold = False  # the current target is held (Decision.hold): never retired
        self._look_around_now: float | None = None  # the current decision's look-round
        # on arrival, after facing the boundary, turn on to the heading whose field of
        # view holds the most unknown area, while that is at least this much more than
        # the current heading's (m^2; 0: off). Turning costs time, not path length.
        if not look_around_m2 >= 0:
            raise EvalError(f"look_around_m2 must be >= 0 m^2, got {look_around_m2}")
        self.look_around_m2 = float(look_around_m2)
        self.lidar_fov_rad = float(lidar_fov_rad)
        self.lidar_range_m = float(lidar_range_m)
        if not fast_check_every_m > 0:
            raise EvalError(f"fast_check_every_m must be > 0 m, got {fast_check_every_m}")
        self.fast_check_every_m = float(fast_check_every_m)
        # scan points that blocked a path are planned around (marked occupied in the
        # planning grid) for this long (robot s): the map alone can hold a door a few cm
        # wider than the scans show it, and the same plan would be blocked again
        self.blocker_memory_s = float(blocker_memory_s)
        self._blockers: list[tuple[float, FloatArray]] = []
        self.limits = limits or Limits(v_max=0.45)
        self.plan_budget = plan_time_budget_s
        self.lookahead_m = lookahead_m
        # The deterministic grid planner unless told otherwise, in both modes: OMPL's
        # sampling cannot be re-seeded per query, and on SLAM maps its paths were longer
        # (docs/explore.md, "The grid planner in physics mode").
        self.planner = planner or "grid"
        self.robot_radius_m = robot_radius_m
        self.margin_m = inflation_margin_m
        if any(not m >= 0 for m in fallback_margins_m):
            raise EvalError(f"fallback margins must be >= 0 m, got {fallback_margins_m}")
        # with the comfort margin first, then smaller ones through tight spots
        self.margins = tuple(dict.fromkeys((inflation_margin_m, *fallback_margins_m)))
        self.goal_snap_m = goal_snap_m
        self.tight_speed_mps = tight_speed_mps  # speed cap on fallback-margin paths
        self.tight_lookahead_m = tight_lookahead_m  # and their pure-pursuit lookahead
        self.push_spacing_m = float(push_spacing_m)  # see maslam.planning.plan
        if not (body_radius_m > 0 and body_check_m >= 0):
            raise EvalError(
                f"body_radius_m must be > 0 and body_check_m >= 0, got {body_radius_m}, "
                f"{body_check_m}"
            )
        # the follower's body check (physics mode): the true footprint, how far ahead
        self.body_radius_m = float(body_radius_m)
        self.body_check_m = float(body_check_m)
        # physics mode: after this many paths in a row blocked before the robot moved
        # (0.05 m by odometry), back off up to make_room_m along the heading (0: never)
        if not (isinstance(make_room_after, int) and make_room_after >= 0 and make_room_m > 0):
            raise EvalError(
                "make_room_after must be an integer >= 0 and make_room_m > 0 m, got "
                f"{make_room_after!r}, {make_room_m!r}"
            )
        self.make_room_after = make_room_after
        self.make_room_m = float(make_room_m)
        self._blocked_at_once = 0  # paths in a row blocked before the robot moved
        if not squeeze_m >= 0 or squeeze_m >= robot_radius_m:
            raise EvalError(f"squeeze must be in [0, robot radius) m, got {squeeze_m}")
        self.squeeze_m = squeeze_m
        self.trapped_fraction = trapped_fraction
        self.squeeze_frontier_m = float(squeeze_frontier_m)
        self._radius_now = robot_radius_m  # footprint of the current decision's plan
        self.max_plan_failures = max_plan_failures
        self.frame_every_s = frame_every_s
        self._stop_requested = False  # set by Ctrl-C during run()
        self.stop_coverage = stop_coverage
        self.progress = progress
        # Q and M_v of the run (the explorers that build a structured map use its params)
        self.state = StructureState(structure)
        self.scorer = CoverageScorer(world.grid, world.explorable_mask, world.start)
        self.record = RunRecord(
            world=world.name,
            method=getattr(explorer, "name", type(explorer).__name__),
            seed=seed,
            mode=mode,
            explorable_area_m2=world.explorable_area_m2,
        )
        self._est_scan = np.zeros(3)  # SLAM pose at the last scan (SLAM frame)
        self._odom_scan = np.zeros(3)  # odometry at the last scan
        self._next_frame_s = 0.0
        # the clairvoyant rest, planned when coverage first reaches each of its levels
        self.leftover = leftover
        if leftover is not None:
            self.record.leftover = leftover.rows
        if record_inputs:
            self.record.inputs = []
        self._look_at: FloatArray | None = None
        self._plan_margin = self.margin_m  # safety margin of the current path (m)

    # ------------------------------------------------------------------ helpers
    @property
    def time_s(self) -> float:
        return self.robot.time_ns * 1e-9

    def _ingest(self, scans: list, odoms: list[FloatArray], gts: list[FloatArray]) -> None:
        for raw, odom_raw, gt in zip(scans, odoms, gts, strict=True):
            # the values a bag of the run holds (float32 scan angles, the readers' yaw
            # grid), so that a recording replays to this run bit for bit
            scan, odom = as_logged(raw, odom_raw)
            self._est_scan = self.slam.process(scan, odom)
            self._odom_scan = odom
            r = self.record
            if r.inputs is not None:
                r.inputs.append(LogFrame(int(scan.stamp_ns), scan=scan, odom=self._odom_scan))
            if r.gt_poses:
                r.length_m += math.hypot(gt[0] - r.gt_poses[-1][0], gt[1] - r.gt_poses[-1][1])
            r.scan_times_ns.append(int(scan.stamp_ns))
            r.gt_poses.append(np.asarray(gt, dtype=np.float64).copy())
            r.odom_poses.append(self._odom_scan)

    def _ingest_advance(self, scans: list, states: list | None = None) -> None:
        """Feed the scans of one ``advance()`` with the odometry and ground truth sampled
        at each scan's own time (``robot.scan_poses``)."""
        if not scans:
            return
        states = self.robot.scan_poses if states is None else states
        self._ingest(scans, [o for o, _ in states], [g for _, g in states])

    def pose_estimate(self) -> FloatArray:
        """SLAM pose at the last scan, carried forward by the odometry since then."""
        delta = pose2.between(self._odom_scan, self.robot.odometry_pose())
        return pose2.compose(self._est_scan, delta)

    def _sample(self, grid: OccupancyGrid) -> float:
        cov = self.scorer.coverage(grid)
        self.record.coverage.add(self.time_s, self.record.length_m, cov)
        if self.leftover is not None and self.leftover.pending:
            gts = self.record.gt_poses
            xy = gts[-1][:2] if gts else np.asarray(self.world.start, dtype=np.float64)[:2]
            self.leftover.sample(cov, self.scorer, grid, xy, self.time_s, self.record.length_m)
        if self.frame_every_s is not None and self.time_s >= self._next_frame_s:
            self.record.frames.append(self._frame(grid))
            self._next_frame_s = self.time_s + self.frame_every_s
        if self.progress is not None:
            self.progress(self.record)
        return cov

    def _frame(self, grid: OccupancyGrid) -> NDArray[np.uint8]:
        img = grid.to_rgb().copy()
        _, poses = self.slam.trajectory()
        if len(poses):
            ij = grid.world_to_cell(poses[:, :2])
            ok = grid.in_bounds(ij)
            img[grid.height - 1 - ij[ok, 1], ij[ok, 0]] = (220, 30, 30)
        return img

    def _decide_and_plan(self) -> tuple[FloatArray, FloatArray] | None:
        """Ask the explorer for a target and plan to it; ``None`` means done."""
        failures = 0
        while failures < self.max_plan_failures:
            grid = self.slam.grid()
            pose = self.pose_estimate()
            t0 = time.perf_counter()
            self._radius_now = self.robot_radius_m
            decision = self.explorer.decide(grid, pose, self.state)
            if decision is None and self.squeeze_m > 0:
                decision = self._decide_squeezed(grid, pose)
            if decision is None:
                self.record.decision_ms.append((time.perf_counter() - t0) * 1e3)
                return None
            # With the comfort margin first; through tight spots (a door narrowed by map
            # noise) with the fallback margins; around the remembered blocking scan
            # points first, and without them when that finds no path (they must not
            # shut the robot in).
            pgrid = self._planning_grid(grid)
            grids = (pgrid, grid) if pgrid is not grid else (grid,)
            for g, margin in ((g, m) for g in grids for m in self.margins):
                res = plan(
                    g,
                    pose,
                    decision.target,
                    planner=self.planner,
                    time_budget_s=self.plan_budget,
                    seed=self.seed + self.record.decisions,
                    robot_radius_m=self._radius_now,
                    margin_m=margin,
                    goal_snap_m=self.goal_snap_m,
                    # physics only: the fast robot tracks its path exactly
                    push_spacing_m=self.push_spacing_m if self.mode == "physics" else 0.0,
                )
                if res.ok:
                    self._plan_margin = margin
                    break
            self.record.decision_ms.append((time.perf_counter() - t0) * 1e3)
            self.record.decisions += 1
            if res.ok and res.path is not None and len(res.path) >= 2:
                self.record.targets.append(np.asarray(decision.target, dtype=np.float64))
                self._look_at = decision.look_at
                self._hold = decision.hold
                self._look_around_now = decision.look_around_m2
                if self.retire_view_fraction > 0:
                    self._target_view0_m2 = self._target_view_m2(grid, decision.target)
                self._open_path(pose, decision.target, res.path)
                return np.asarray(decision.target, dtype=np.float64), res.path
            log.debug("target %s unreachable (%s)", decision.target, res.reason)
            self._give_up(decision.target, planned=False)
            failures += 1
        self.record.stop_reason = "too many planning failures"
        return None

    def _open_path(self, pose: FloatArray, target: ArrayLike, path: FloatArray) -> None:
        """Start the ``paths.csv`` row of a path about to be followed."""
        if self._path_row is not None:  # not expected: the previous one had no outcome
            self._close_path("replaced")
        t = np.asarray(target, dtype=np.float64)
        planned = polyline_length(np.asarray(path)[:, :2])
        self._path_row = (
            self.time_s,
            self.record.length_m,
            float(pose[0]),
            float(pose[1]),
            float(t[0]),
            float(t[1]),
            planned,
        )

    def _close_path(self, outcome: str) -> None:
        if self._path_row is None:
            return
        p = self.pose_estimate()
        end = (self.time_s, self.record.length_m, float(p[0]), float(p[1]), outcome)
        self.record.paths.append(self._path_row + end)
        self._path_row = None

    def _outcome(self, outcome: str) -> None:
        """Count how the followed path ended, and close its ``paths.csv`` row."""
        self.record.outcomes[outcome] = self.record.outcomes.get(outcome, 0) + 1
        self._close_path(outcome)

    def _remember_blockers(self, points: FloatArray) -> None:
        """Keep scan points (SLAM frame) that blocked a path, for the next plans."""
        if self.blocker_memory_s > 0 and len(points):
            self._blockers.append((self.time_s, np.asarray(points, dtype=np.float64).copy()))

    def _planning_grid(self, grid: OccupancyGrid) -> OccupancyGrid:
        """``grid`` with the recently remembered blocking scan points marked occupied."""
        self._blockers = [
            (t, p) for t, p in self._blockers if self.time_s - t <= self.blocker_memory_s
        ]
        if not self._blockers:
            return grid
        ij = grid.world_to_cell(np.vstack([p for _, p in self._blockers]))
        ij = ij[grid.in_bounds(ij)]
        if not len(ij):
            return grid
        out = grid.copy()
        out.data[ij[:, 1], ij[:, 0]] = 100
        return out

    def _decide_squeezed(self, grid: OccupancyGrid, pose: FloatArray) -> Any:
        """The explorer's decision with a footprint ``squeeze_m`` smaller, or ``None``.

        Asked when the explorer finds nothing at the real footprint: map noise narrows
        every door by about a cell, so a robot can find itself shut into the room it
        drove into. Only a trapped robot squeezes (see :meth:`_trapped`), so that a
        finished exploration does not end in attempts at doors too narrow to pass. The
        path to a squeezed decision is followed slowly (as a fallback-margin path). The
        explorer must expose its footprint as ``robot_radius_m``; others are not
        squeezed.
        """
        if not hasattr(self.explorer, "robot_radius_m") or not self._trapped(grid, pose):
            return None
        r0 = self.explorer.robot_radius_m
        decision = None
        # a second, deeper squeeze when the first finds nothing: on 0.1 m cells a door
        # the robot drove through can read a cell narrower on each side
        for k in range(1, SQUEEZE_STEPS + 1):
            squeeze = k * self.squeeze_m
            if self.robot_radius_m - squeeze < MIN_SQUEEZED_SHARE * self.robot_radius_m:
                break
            self.explorer.robot_radius_m = max(r0 - squeeze, 0.01)
            try:
                decision = self.explorer.decide(grid, pose, self.state)
            finally:
                self.explorer.robot_radius_m = r0
            if decision is not None:
                self._radius_now = self.robot_radius_m - squeeze
                self.record.squeezed += 1
                log.debug(
                    "squeezed decision (footprint %.2f m): %s", self._radius_now, decision.target
                )
                break
        return decision

    def _trapped(self, grid: OccupancyGrid, pose: FloatArray) -> bool:
        """True when the space the footprint can reach from the robot is less than
        ``trapped_fraction`` of the map's known free space: shut into a room by map noise
        (a robot cannot have driven into a place it cannot leave); or when a frontier
        of at least ``squeeze_frontier_m`` is left (:meth:`_frontier_out_of_reach`)."""
        from maslam.planning.costmap import Costmap

        cm = Costmap.from_grid(grid, robot_radius_m=self.robot_radius_m, margin_m=0.0)
        ij = cm.local_cells(cm.to_local(np.asarray(pose, dtype=np.float64)[None, :2]))[0]
        h, w = cm.shape
        if not (0 <= ij[0] < w and 0 <= ij[1] < h):
            return False
        lab = int(cm.labels[ij[1], ij[0]])
        free = float((~cm.occupied & ~cm.unknown).sum())
        mine = float((cm.labels == lab).sum()) if lab > 0 else 0.0
        if mine < self.trapped_fraction * free:
            return True
        return self._frontier_out_of_reach(grid)

    def _frontier_out_of_reach(self, grid: OccupancyGrid) -> bool:
        """True when a frontier of at least ``squeeze_frontier_m`` (m of cells) is left.

        The explorer has just found nothing it can reach at the real footprint, so a
        frontier that long lies behind a passage the map has narrowed: in a large
        building the first room's doors can close while that room is still most of
        the known free space (the fraction test above does not fire then).
        """
        if self.squeeze_frontier_m <= 0:
            return False
        from maslam.structure.boundary import frontier_clusters

        _, sizes = frontier_clusters(grid)
        return bool(len(sizes) and sizes.max() >= self.squeeze_frontier_m)

    def _give_up(self, target: FloatArray, *, planned: bool = True) -> None:
        """``target`` could not be reached: the explorer and the exclusion set Q learn it.
        ``planned``: a path to it had been found (the record counts it as abandoned, else
        as unreachable)."""
        if planned:
            self.record.abandoned += 1
        else:
            self.record.unreachable += 1
        self.explorer.report_unreachable(target)
        self.state.exclude(target)

    def _done_by_coverage(self, cov: float) -> bool:
        """Whether the run ends here: ``stop_coverage`` set and reached (the reason goes
        into the record)."""
        if self.stop_coverage is None or cov < self.stop_coverage:
            return False
        self.record.stop_reason = f"stop at {100 * self.stop_coverage:.1f} % completeness"
        return True

    # --------------------------------------------------------------------- runs
    def _on_sigint(self, signum: int, frame: Any) -> None:
        """Ctrl-C: ask the loop to stop at its next step (a second Ctrl-C aborts at once).

        Raising KeyboardInterrupt from the signal itself could land inside a planner
        callback called from C++ (OMPL), where it does not reliably come back out as
        KeyboardInterrupt; the flag stops the run between two steps instead."""
        if self._stop_requested:
            raise KeyboardInterrupt
        self._stop_requested = True
        log.warning("Ctrl-C: stopping after this step (Ctrl-C again to abort)")

    def _check_stop(self) -> None:
        if self._stop_requested:
            raise KeyboardInterrupt

    def run(self) -> RunRecord:
        """Explore until the natural stop, the time limit, or Ctrl-C (partial record)."""
        t_wall = time.perf_counter()
        self._stop_requested = False
        previous = None
        if threading.current_thread() is threading.main_thread():
            previous = signal.signal(signal.SIGINT, self._on_sigint)
        try:
            self._start()
            if self.mode == "fast":
                self._run_fast()
            else:
                self._run_physics()
        except KeyboardInterrupt:
            self.record.partial = True
            self.record.stop_reason = "interrupted"
            log.warning("interrupted at robot time %.1f s: writing partial outputs", self.time_s)
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
        self.record.time_s = self.time_s
        self.record.collisions = int(self.robot.collisions)
        self.record.wall_s = time.perf_counter() - t_wall
        self._set_stop_reason()
        self._close_path("run_end")
        return self.record

    def _set_stop_reason(self) -> None:
        """The record's stop reason where the run loop set none: the natural stop (with
        the targets given up on the way, if any) or the time limit."""
        rec = self.record
        if rec.stop_reason:
            return
        rec.stop_reason = "natural stop" if rec.natural_stop else "time limit"
        if rec.natural_stop and rec.unreachable + rec.abandoned:
            # nothing left to explore but targets given up: what is unexplored may lie
            # behind them (a door too narrow in the map, a wedge)
            rec.stop_reason += (
                f" ({rec.unreachable} targets unreachable, {rec.abandoned} abandoned on the way)"
            )
            log.info("%s", rec.stop_reason)

    def _start(self) -> None:
        # A first scan at rest: SLAM's frame is the robot's pose now.
        self.robot.apply_command(0.0, 0.0)
        scans: list = []
        while not scans:
            scans = self.robot.advance(self.dt)
        self._ingest_advance(scans[-1:], self.robot.scan_poses[-1:])
        self._sample(self.slam.grid())

    def _run_fast(self) -> None:
        stuck = 0  # targets given up in a row because the robot could not move at all
        replans = 0  # blocked-path replans of the current target
        last_target: FloatArray | None = None
        while self.time_s < self.max_time_s:
            self._check_stop()
            nxt = self._decide_and_plan()
            if nxt is None:
                self.record.natural_stop = not self.record.stop_reason
                return
            target, path = nxt
            if last_target is None or not np.allclose(target, last_target):
                replans = 0
            last_target = target
            est = self.pose_estimate()
            gt = self.robot.ground_truth_pose()
            # Execute the SLAM-frame path relative to the true pose.
            t_true_est = pose2.compose(gt, pose2.inverse(est))
            world_path = pose2.transform_points(t_true_est, path)
            # Followed in parts, the map and the latest scan re-checked between them as
            # physics mode does every recheck period: done by coverage, the path ahead
            # blocked by a wall it did not know (re-plan), or the target retired once the
            # boundary it was chosen for has been seen.
            completed, moved_m, outcome = True, 0.0, ""
            for res in self.robot.follow_path_in_parts(
                world_path[1:], self.fast_check_every_m, scan_at_start=False
            ):
                self._ingest(res.scans, list(res.odom_poses), list(res.poses))
                moved_m += res.length_m
                completed = res.completed
                grid = self.slam.grid()
                if self._done_by_coverage(self._sample(grid)):
                    return
                if not completed:
                    break
                blockers = self._fast_blockers(path, moved_m, res.scans[-1]) if res.scans else ()
                if len(blockers):
                    self._remember_blockers(blockers)
                    outcome = "blocked_replan"
                    break
                if not self._target_still_useful(grid, target):
                    outcome = "target_explored"
                    break
            if outcome == "blocked_replan":
                self._outcome(outcome)
                replans += 1
                if replans > 3:
                    self._give_up(target)
                    replans = 0
                continue
            self._outcome(outcome or ("arrived" if completed else "stopped_short"))
            if not completed and moved_m < 0.05:
                # Blocked at once (touching close to a wall): do not pick this target
                # again, and make room before the next path.
                self._give_up(target)
                off = self.robot.back_off()
                self._ingest(off.scans, list(off.odom_poses), list(off.poses))
                stuck += 1
                if stuck > self.max_plan_failures:
                    self.record.stop_reason = "stuck: the robot cannot move"
                    return
                continue
            stuck = 0
            self.explorer_reached(target)

    def _fast_blockers(self, path: FloatArray, done_m: float, scan: Any) -> FloatArray:
        """Physics mode's follower check, between two fast-mode path parts: the points of
        the latest scan (SLAM frame) that block the SLAM-frame ``path`` ahead of the
        ``done_m`` driven."""
        pts = pose2.transform_points(self._est_scan, scan.points())
        r = blocked_clearance(self._radius_now, self._plan_margin)
        return polyline_blockers(path, done_m, pts, r)

    def face_look_at(self, w_max: float = 1.0, min_turn_rad: float = FACE_MIN_TURN_RAD) -> None:
        """On arrival, turn in place to face the decision's ``look_at`` point, scanning at
        the lidar rate, so that a 180-degree lidar sees the frontier it came for."""
        if self._look_at is None:
            return
        est = self.pose_estimate()
        d = np.asarray(self._look_at) - est[:2]
        turn = float(pose2.wrap_angle(math.atan2(d[1], d[0]) - est[2]))
        self._look_at = None
        if abs(turn) < min_turn_rad:
            return
        self._turn_in_place(turn, w_max)

    def look_around(self, w_max: float = 1.0) -> int:
        """After facing the boundary: at most two turns to the heading whose field of
        view holds the most unknown area on the current map, while that beats the
        current heading's by ``look_around_m2`` (:func:`look_around`). Returns the
        number of turns made."""
        turns = look_around(
            self.slam.grid,
            self.pose_estimate,
            lambda t: self._turn_in_place(t, w_max),
            self.look_around_m2 if self._look_around_now is None else self._look_around_now,
            fov_rad=self.lidar_fov_rad,
            range_m=self.lidar_range_m,
        )
        self.record.look_arounds += turns
        return turns

    def _turn_in_place(self, turn: float, w_max: float = 1.0) -> None:
        """Turn by ``turn`` rad (left positive), scanning as the lidar does."""
        if self.mode == "fast":
            res = self.robot.turn(turn)
            self._ingest(res.scans, list(res.odom_poses), list(res.poses))
            return
        w = math.copysign(min(w_max, self.limits.w_max), turn)
        remaining = abs(turn)
        while remaining > 1e-3 and self.time_s < self.max_time_s:
            self._check_stop()
            step = min(self.dt, remaining / abs(w))
            before = self.pose_estimate()[2]
            self.robot.apply_command(0.0, w)
            scans = self.robot.advance(step)
            self._ingest_advance(scans)
            turned = abs(float(pose2.wrap_angle(self.pose_estimate()[2] - before)))
            remaining -= turned
            if turned < 1e-4:
                break  # blocked: not turning
        self.robot.apply_command(0.0, 0.0)

    def _make_room(self, grid: OccupancyGrid) -> float:
        """Back off, slowly and without turning, up to ``make_room_m`` straight behind
        the robot, while ``grid`` shows that the footprint keeps the clearance it has now
        (or its radius, less 3 cm of map noise) on the way there: the 180-degree lidar does not see
        behind, the map does. Physics mode, after ``make_room_after`` paths in a row
        were blocked before the robot moved: wedged touching-close to a wall corner,
        where every new plan starts the same way and is blocked again, the run would
        give up target after target. Returns the metres backed off (by odometry)."""
        pose = self.pose_estimate()
        back = -np.array([math.cos(pose[2]), math.sin(pose[2])])
        r = self.body_radius_m
        # map noise: a wall sampled between cells may read a few cm nearer on the way
        need = min(r, nearest_occupied_m(grid, pose[:2], r)) - BLOCKED_NOISE_M
        room = 0.0
        for k in range(1, int(self.make_room_m / MAKE_ROOM_STEP_M + 1e-9) + 1):
            xy = pose[:2] + k * MAKE_ROOM_STEP_M * back
            if nearest_occupied_m(grid, xy, r) < need:
                break
            room = k * MAKE_ROOM_STEP_M
        if room <= 0.0:
            log.debug("wedged at %s: no room behind to back off into", pose[:2])
            return 0.0
        start = self.robot.odometry_pose().copy()
        moved, last, still_since = 0.0, 0.0, self.time_s
        while moved < room and self.time_s < self.max_time_s:
            self._check_stop()
            self.robot.apply_command(-MAKE_ROOM_SPEED_MPS, 0.0)
            self._ingest_advance(self.robot.advance(self.dt))
            moved = math.hypot(*(self.robot.odometry_pose()[:2] - start[:2]))
            if moved > last + 0.005:
                last, still_since = moved, self.time_s
            elif self.time_s - still_since > 1.0:
                break  # not moving: something behind the map did not show
        self.robot.apply_command(0.0, 0.0)
        self.record.room_backoffs += 1
        log.debug("backed off %.2f m at %s to make room", moved, pose[:2])
        return moved

    def explorer_reached(self, target: FloatArray) -> None:
        self.face_look_at()
        self.look_around()
        reached = getattr(self.explorer, "report_reached", None)
        if reached is not None:
            reached(target)

    def _target_view_m2(self, grid: OccupancyGrid, target: ArrayLike) -> float:
        """The unknown area (m^2) a 360-degree lidar would see from ``target`` (map m)."""
        return float(visible_unknown_m2(grid, np.asarray(target, dtype=np.float64)[:2])[0])

    def _target_still_useful(self, grid: OccupancyGrid, target: FloatArray) -> bool:
        """True while the target is held (:attr:`Decision.hold`), or while unknown cells
        remain within ~1 m of it and (with ``retire_view_fraction``) the unknown area
        visible from it is at least that fraction of what it was when it was chosen (a
        target chosen with a view under ``retire_view_min_m2`` keeps only the 1 m test)."""
        if self._hold:
            return True  # the explorer asked to drive there whatever the map shows
        if not unknown_near(grid, target, self.retire_radius_m):
            return False
        view0 = self._target_view0_m2
        if self.retire_view_fraction > 0 and view0 > 0 and view0 >= self.retire_view_min_m2:
            now = self._target_view_m2(grid, target)
            return now >= self.retire_view_fraction * view0
        return True

    def _run_physics(self) -> None:
        follower: Follower | None = None
        target: FloatArray | None = None
        next_check = 0.0
        replans = 0
        scan_world: FloatArray | None = None
        while self.time_s < self.max_time_s:
            self._check_stop()
            if follower is None:
                nxt = self._decide_and_plan()
                if nxt is None:
                    self.record.natural_stop = not self.record.stop_reason
                    return
                if target is None or not np.allclose(nxt[0], target):
                    replans = 0  # blocked-replan count is per target
                target, path = nxt
                path_odom0 = self.robot.odometry_pose().copy()
                limits = self.limits
                lookahead = self.lookahead_m
                if self._plan_margin < self.margin_m or self._radius_now < self.robot_radius_m:
                    # planned through a tight spot: creep, so that corner cutting and
                    # tracking lag stay inside the smaller margin
                    limits = dataclasses.replace(
                        limits, v_max=min(limits.v_max, self.tight_speed_mps)
                    )
                    lookahead = min(lookahead, self.tight_lookahead_m)
                body = (  # the follower's body check, when on
                    {"body_radius_m": self.body_radius_m, "body_check_m": self.body_check_m}
                    if self.body_check_m > 0
                    else {}
                )
                follower = Follower(
                    smooth(path, limits),
                    v_max=limits.v_max,
                    w_max=self.limits.w_max,
                    control_rate_hz=1.0 / self.dt,
                    lookahead_m=lookahead,
                    blocked_clearance_m=blocked_clearance(self._radius_now, self._plan_margin),
                    # the path was planned on this map: checked against it, the part that
                    # leaves an inflated start would read as blocked and re-plan forever
                    map_blockage=False,
                    **body,
                )
                grid_now = self.slam.grid()
            pose = self.pose_estimate()
            # the map (refreshed every recheck period) lets the follower check the space
            # behind it before a stuck-recovery backup (the 180 deg lidar does not see
            # behind); the path ahead is checked against the latest scan
            turns_before = follower.body_turns
            cmd = follower.step(pose, self.time_s, grid_now, scan_world)
            self.record.body_turns += follower.body_turns - turns_before
            self.robot.apply_command(cmd.v, cmd.w)
            scans = self.robot.advance(self.dt)
            if scans:
                self._ingest_advance(scans)
                # The latest scan in the SLAM frame, for the follower's blockage check.
                scan_world = pose2.transform_points(self._est_scan, scans[-1].points())
            if cmd.status in ("arrived", "failed", "timeout", "blocked_replan"):
                self._outcome(cmd.status)
            if cmd.status in ("arrived", "failed", "timeout"):
                self._blocked_at_once = 0
                if cmd.status == "arrived":
                    self.explorer_reached(target)
                else:
                    self._give_up(target)
                follower = None
                replans = 0
                continue
            if cmd.status == "blocked_replan":
                if scan_world is not None:
                    self._remember_blockers(follower.blocking_points(scan_world))
                replans += 1
                follower = None
                if replans > 3:
                    self._give_up(target)
                    replans = 0
                odom = self.robot.odometry_pose()
                if math.hypot(*(odom[:2] - path_odom0[:2])) < AT_ONCE_M:
                    self._blocked_at_once += 1
                else:
                    self._blocked_at_once = 0
                if self.make_room_after and self._blocked_at_once >= self.make_room_after:
                    self._blocked_at_once = 0
                    self._make_room(grid_now)
                continue
            if self.time_s >= next_check:
                next_check = self.time_s + self.recheck_period_s
                grid = grid_now = self.slam.grid()
                cov = self._sample(grid)
                if self._done_by_coverage(cov):
                    return
                if target is not None and not self._target_still_useful(grid, target):
                    self._blocked_at_once = 0
                    self._outcome("target_explored")
                    self.robot.apply_command(0.0, 0.0)
                    self.explorer_reached(target)
                    follower = None


def summarise(
    record: RunRecord,
    slam: SlamPipeline,
    map_to_world: FloatArray,
    thresholds: tuple[float, float] = (0.75, 0.93),
    world: World | None = None,
) -> dict[str, Any]:
    """The ``metrics.json`` object (keys as the paper's measurements).

    With ``world`` (the ground truth) it also keeps ``stop_completeness_aligned``: the
    final map's coverage scored where the SLAM trajectory best fits the truth
    (:func:`maslam.eval.coverage.aligned_coverage`), and ``map_turn_deg``, how far that
    fit turns the map about the start. A run short of 93 % whose aligned completeness is
    not short drew the world right and turned as a whole."""
    from maslam.eval.trajectory_metrics import ate

    t75, l75 = record.coverage.first_reaching(thresholds[0])
    t93, l93 = record.coverage.first_reaching(thresholds[1])
    times, est = slam.trajectory()
    gt_t = np.asarray(record.scan_times_ns, dtype=np.int64)
    gt = np.asarray(record.gt_poses).reshape(-1, 3)
    odom = np.asarray(record.odom_poses).reshape(-1, 3)
    ate_slam = ate_odom = float("nan")
    anchored = {"rmse_m": float("nan"), "max_m": float("nan"), "yaw_rmse_rad": float("nan")}
    if len(times) >= 2 and len(gt_t) >= 2:
        est_world = pose2.compose(map_to_world, est)
        ate_slam = ate(times, est_world, gt_t, gt)["rmse_m"]
        ate_odom = ate(gt_t, odom, gt_t, gt)["rmse_m"]
        # the same trajectory unaligned: the frame coverage is scored in (the SLAM frame
        # anchored at the start), where a map turned about the start loses coverage
        anchored = ate(times, est_world, gt_t, gt, align=False)
    aligned: dict[str, Any] = {}
    if world is not None and len(times) >= 2 and len(gt_t) >= 2:
        cov_a, fit = aligned_coverage(
            world.grid,
            world.explorable_mask,
            slam.grid(),
            times,
            est_world,
            gt_t,
            gt,
            map_to_world,
        )
        aligned = {
            "stop_completeness_aligned": cov_a,
            "map_turn_deg": float(np.degrees(fit[2])),
        }
    lat = np.asarray(record.decision_ms) if record.decision_ms else np.zeros(1)
    cov = record.coverage.coverage
    return {
        "world": record.world,
        "method": record.method,
        "seed": record.seed,
        "mode": record.mode,
        "explorable_area_m2": round(record.explorable_area_m2, 3),
        "time_to_75_s": t75,
        "length_to_75_m": l75,
        "time_to_93_s": t93,
        "length_to_93_m": l93,
        "stop_completeness": cov[-1] if cov else 0.0,
        **aligned,
        "stop_time_s": record.time_s,
        "stop_length_m": record.length_m,
        "failure": t93 is None,
        "collisions": record.collisions,
        "decisions": record.decisions,
        "unreachable_targets": record.unreachable,
        "abandoned_targets": record.abandoned,
        "squeezed_decisions": record.squeezed,
        "look_arounds": record.look_arounds,
        "body_turns": record.body_turns,
        "room_backoffs": record.room_backoffs,
        "path_outcomes": dict(sorted(record.outcomes.items())),
        "decision_latency_ms_mean": float(lat.mean()),
        "decision_latency_ms_p95": float(np.percentile(lat, 95)),
        "ate_rmse_m": ate_slam,
        "odometry_ate_rmse_m": ate_odom,
        "anchored_error_rmse_m": anchored["rmse_m"],
        "anchored_error_max_m": anchored["max_m"],
        "anchored_yaw_error_rmse_rad": anchored["yaw_rmse_rad"],
        "natural_stop": record.natural_stop,
        "stop_reason": record.stop_reason,
        "partial": record.partial,
        "wall_s": record.wall_s,
        "robot_time_per_wall_s": record.time_s / record.wall_s if record.wall_s > 0 else None,
        # the SLAM back-end's counters (keyframes, loop closures accepted / rejected, ...);
        # its timings stay out, so that a fast-mode run's metrics are repeatable
        "slam": {k: int(v) for k, v in slam.stats.items() if not k.endswith("_ms_total")},
        **(
            {}
            if record.leftover is None
            else {"leftover": leftover_metrics(record.leftover, record.coverage)}
        ),
    }


def write_outputs(
    out: Any, record: RunRecord, slam: SlamPipeline, world: World, metrics: dict[str, Any]
) -> list[Any]:
    """Write metrics.json, map.{pgm,yaml,png}, both TUM trajectories, coverage.{png,csv},
    paths.csv (:data:`PATH_COLUMNS`) and run.gif when frames were recorded into the
    folder ``out``. Every file is complete on its own, so a partial run still leaves
    valid files."""
    from pathlib import Path

    from maslam.slam.writers import write_map, write_summary, write_tum

    out = Path(out)
    files: list[Path] = []
    grid = slam.grid()
    files += write_map(out, grid)
    times, est = slam.trajectory()
    files.append(write_tum(out / "trajectory_estimated.tum", times, est))
    gt_t = np.asarray(record.scan_times_ns, dtype=np.int64)
    gt = np.asarray(record.gt_poses).reshape(-1, 3)
    # Ground truth expressed in the SLAM frame, so both files share one frame.
    gt_slam = pose2.compose(pose2.inverse(world.start), gt) if len(gt) else gt
    files.append(write_tum(out / "trajectory_ground_truth.tum", gt_t, gt_slam))
    files.append(_plot_map(out / "map.png", grid, est, gt_slam, record))
    files.append(_plot_coverage(out / "coverage.png", record))
    cov = record.coverage.as_arrays()
    csv = out / "coverage.csv"
    np.savetxt(
        csv,
        np.column_stack([cov["time_s"], cov["length_m"], cov["coverage"]]),
        delimiter=",",
        header="time_s,length_m,coverage",
        comments="",
        fmt="%.6f",
    )
    files.append(csv)
    paths_csv = out / "paths.csv"
    rows = [",".join(PATH_COLUMNS)]
    for r in record.paths:
        rows.append(",".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in r))
    paths_csv.write_text("\n".join(rows) + "\n")
    files.append(paths_csv)
    if record.frames:
        files.append(_write_gif(out / "run.gif", record.frames))
    files.append(write_summary(out / "metrics.json", metrics))
    return files


def _plot_map(path: Any, grid: OccupancyGrid, est: FloatArray, gt: FloatArray, rec: RunRecord):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ext = [
        grid.origin[0],
        grid.origin[0] + grid.width * grid.resolution,
        grid.origin[1],
        grid.origin[1] + grid.height * grid.resolution,
    ]
    fig, ax = plt.subplots(figsize=(10, 10 * grid.height / max(grid.width, 1) + 0.8))
    ax.imshow(grid.to_rgb(), extent=ext, interpolation="nearest")
    if len(gt):
        ax.plot(gt[:, 0], gt[:, 1], "-", color="tab:green", lw=1.2, label="ground truth")
    if len(est):
        ax.plot(est[:, 0], est[:, 1], "-", color="tab:red", lw=1.0, label="SLAM estimate")
    if rec.targets:
        t = np.asarray(rec.targets)
        ax.plot(t[:, 0], t[:, 1], "x", color="tab:blue", ms=5, label="targets")
    ax.set_xlabel("x [m] (SLAM frame)")
    ax.set_ylabel("y [m]")
    cov = rec.coverage.coverage[-1] if rec.coverage.coverage else 0.0
    ax.set_title(
        f"{rec.world} / {rec.method} / seed {rec.seed}: {100 * cov:.1f} % at "
        f"{rec.time_s:.0f} s, {rec.length_m:.0f} m{' (partial)' if rec.partial else ''}"
    )
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_coverage(path: Any, rec: RunRecord, thresholds: tuple[float, float] = (0.75, 0.93)):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    a = rec.coverage.as_arrays()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    for ax, key, label in (
        (axes[0], "time_s", "robot time [s]"),
        (axes[1], "length_m", "path length [m]"),
    ):
        ax.plot(a[key], 100 * a["coverage"], color="tab:blue")
        for th, style in zip(thresholds, ("--", ":"), strict=True):
            ax.axhline(100 * th, color="grey", ls=style, lw=1, label=f"{100 * th:.0f} %")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("coverage of explorable area [%]")
    axes[0].legend(loc="lower right", fontsize=8)
    fig.suptitle(f"{rec.world} / {rec.method} / seed {rec.seed}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _write_gif(path: Any, frames: list[NDArray[np.uint8]]):
    from PIL import Image

    h = max(f.shape[0] for f in frames)
    w = max(f.shape[1] for f in frames)
    imgs = []
    for f in frames:
        canvas = np.full((h, w, 3), 205, dtype=np.uint8)
        canvas[h - f.shape[0] :, : f.shape[1]] = f
        imgs.append(Image.fromarray(canvas))
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=120, loop=0)
    return path
