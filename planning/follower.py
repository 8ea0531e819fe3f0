"""``Follower``: (v, w) commands that track a timed reference with pure pursuit.

Each :meth:`Follower.step` projects the pose onto the path (searching near the last
projection, so a path that passes a spot twice is followed in order), advances a *virtual*
reference time (frozen while the robot lags more than ``max_lag_m`` behind, so the
reference never runs away), and sets the speed to the reference's speed plus a gain on the
along-path lag. Pure pursuit on a speed-dependent lookahead gives the turn rate; the speed
is capped by ``w_max / curvature`` and by ``cos`` of the heading error (slower in turns),
and a large heading error turns the robot in place. Speed changes obey ``a_max`` except
for an emergency stop when the path ahead is blocked.

Blockage: occupied cells of the latest grid (unless ``map_blockage=False``), or scan
points, closer than ``blocked_clearance_m`` to the next ``blocked_check_m`` of path ->
``blocked_replan`` (stop; the caller replans). A path planned on that same grid can only
be blocked on it where it leaves an inflated start, so a caller that plans on the grid
it passes may turn the map check off and keep the grid for the backup check.
With ``body_radius_m`` set, a forward command whose next ``body_check_m`` of straight
driving would bring a scan point inside that radius of the robot's centre (in front of
it) first turns the robot in place towards the path (pure pursuit drives on while up to
``rotate_in_place_rad`` off it, so a robot that starts facing a wall would push its
front into it), and gives ``blocked_replan`` only when the robot already faces the
path to within ``body_align_rad``: the path can be clear while the body, off the path by
its tracking error, is about to touch a door jamb.
Stuck: no progress along the path for ``stuck_timeout_s`` -> a
recovery (back up, then rotate towards the path), at most ``max_recoveries`` times, then
``failed``. Also ``failed`` when the robot is more than ``max_deviation_m`` off the path,
and ``timeout`` after ``timeout_s`` (default twice the reference's duration + 20 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.planning.errors import PlanningError
from maslam.planning.trajectory import Trajectory
from maslam.slam.grid import OccupancyGrid

#: a run loop's blockage check tolerates scan points this much (m) inside the path's
#: planned clearance: range noise, and walls sampled between map cells
BLOCKED_NOISE_M = 0.03


def blocked_clearance(robot_radius_m: float, margin_m: float) -> float:
    """The clearance (m) a run loop's blockage check asks of the path ahead, for a path
    planned with this footprint and margin: a path through a tight spot (small margin) is
    not reported blocked by the walls it was planned to pass, and lidar noise (cm) puts
    wall points slightly inside the planned clearance."""
    return robot_radius_m + min(0.05, margin_m) - BLOCKED_NOISE_M


def _within(pts: NDArray[np.float64], points: ArrayLike, r: float) -> NDArray[np.float64]:
    """The finite points of ``points`` (N, 2) closer than ``r`` to any of ``pts``."""
    sp = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    sp = sp[np.all(np.isfinite(sp), axis=1)]
    if not len(sp) or not len(pts):
        return sp[:0]
    d2 = ((pts[:, None, :] - sp[None, :, :]) ** 2).sum(axis=2)
    return sp[(d2 < r * r).any(axis=0)]


def polyline_blockers(
    path_xy: ArrayLike,
    done_m: float,
    scan_points_world: ArrayLike,
    clearance_m: float,
    *,
    skip_m: float = 0.2,
    check_m: float = 1.5,
) -> NDArray[np.float64]:
    """The follower's blockage test for a robot ``done_m`` along a polyline ``(N, 2)``
    (m): the scan points (same frame) closer than ``clearance_m`` to the path from
    ``skip_m`` to ``check_m`` past that point (sampled every 5 cm), ``(M, 2)``; none when
    less than ``skip_m`` + 5 cm of path is left. Fast mode uses it between path parts."""
    pts = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    none = np.zeros((0, 2))
    if len(pts) < 2:
        return none
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    s0, s1 = min(done_m + skip_m, cum[-1]), min(done_m + check_m, cum[-1])
    if cum[-1] - done_m < skip_m + 0.05 or s1 <= s0:
        return none
    s = np.linspace(s0, s1, max(2, math.ceil((s1 - s0) / 0.05) + 1))
    ahead = np.column_stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])])
    return _within(ahead, scan_points_world, clearance_m)


def polyline_blocked(
    path_xy: ArrayLike,
    done_m: float,
    scan_points_world: ArrayLike,
    clearance_m: float,
    *,
    skip_m: float = 0.2,
    check_m: float = 1.5,
) -> bool:
    """Whether :func:`polyline_blockers` finds any scan point blocking the path ahead."""
    return bool(
        len(
            polyline_blockers(
                path_xy, done_m, scan_points_world, clearance_m, skip_m=skip_m, check_m=check_m
            )
        )
    )


STATUSES = ("following", "arrived", "blocked_replan", "stuck_recovering", "failed", "timeout")
_TERMINAL = ("arrived", "failed", "timeout")


@dataclass(frozen=True)
class FollowerCommand:
    """Body-frame command: ``v`` m/s forward, ``w`` rad/s counter-clockwise, and the
    follower's ``status`` (one of :data:`STATUSES`)."""

    v: float
    w: float
    status: str


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class Follower:
    """Follows ``trajectory`` (see the module docstring); units m, s, rad, world frame."""

    def __init__(
        self,
        trajectory: Trajectory,
        *,
        lookahead_m: float = 0.5,
        v_max: float = 0.45,
        w_max: float = 1.5,
        a_max: float | None = None,
        control_rate_hz: float = 10.0,
        stuck_timeout_s: float = 5.0,
        goal_tolerance_m: float = 0.15,
        blocked_check_m: float = 1.5,
        blocked_clearance_m: float = 0.2,
        map_blockage: bool = True,
        max_deviation_m: float = 1.0,
        max_recoveries: int = 3,
        timeout_s: float | None = None,
        lag_gain: float = 1.0,
        max_lag_m: float = 0.4,
        rotate_in_place_rad: float = 0.9,
        backup_speed: float = 0.1,
        backup_s: float = 1.5,
        rotate_s: float = 3.0,
        body_radius_m: float | None = None,
        body_check_m: float = 0.1,
        body_align_rad: float = 0.15,
    ) -> None:
        for name, val in (
            ("lookahead_m", lookahead_m),
            ("v_max", v_max),
            ("w_max", w_max),
            ("control_rate_hz", control_rate_hz),
            ("stuck_timeout_s", stuck_timeout_s),
            ("goal_tolerance_m", goal_tolerance_m),
        ):
            if not (math.isfinite(val) and val > 0):
                raise PlanningError(f"Follower {name} must be > 0, got {val}")
        self.traj = trajectory
        self.lookahead_m = float(lookahead_m)
        self.v_max = min(float(v_max), trajectory.limits.v_max)
        self.w_max = float(w_max)
        self.a_max = float(a_max if a_max is not None else trajectory.limits.a_max)
        self.dt_nominal = 1.0 / float(control_rate_hz)
        self.stuck_timeout_s = float(stuck_timeout_s)
        self.goal_tolerance_m = float(goal_tolerance_m)
        self.blocked_check_m = float(blocked_check_m)
        self.map_blockage = bool(map_blockage)
        self.blocked_clearance_m = float(blocked_clearance_m)
        self.max_deviation_m = float(max_deviation_m)
        self.max_recoveries = int(max_recoveries)
        self.timeout_s = (
            float(timeout_s) if timeout_s is not None else 2.0 * trajectory.duration + 20.0
        )
        self.lag_gain = float(lag_gain)
        self.max_lag_m = float(max_lag_m)
        self.rotate_in_place_rad = float(rotate_in_place_rad)
        self.backup_speed = float(backup_speed)
        self.backup_s = float(backup_s)
        self.rotate_s = float(rotate_s)
        if body_radius_m is not None and not (body_radius_m > 0 and body_check_m > 0):
            raise PlanningError(
                f"Follower body_radius_m and body_check_m must be > 0, got {body_radius_m}, "
                f"{body_check_m}"
            )
        if not (math.isfinite(body_align_rad) and 0 <= body_align_rad < math.pi):
            raise PlanningError(f"Follower body_align_rad must be in [0, pi), got {body_align_rad}")
        self.body_radius_m = None if body_radius_m is None else float(body_radius_m)
        self.body_check_m = float(body_check_m)
        self.body_align_rad = float(body_align_rad)
        p = trajectory.path
        self._a = p[:-1]
        self._d = p[1:] - p[:-1]
        self._len2 = np.maximum(np.einsum("ij,ij->i", self._d, self._d), 1e-18)
        self._s0 = trajectory.path_s[:-1]
        self.s_end = float(trajectory.path_s[-1])
        self.goal = p[-1].copy()
        self.reset()

    def reset(self) -> None:
        """Forget all progress (start following from the beginning again)."""
        self.t0: float | None = None
        self.t_last: float | None = None
        self.tau = 0.0
        self.s_proj = 0.0
        self.v_cmd = 0.0
        self.best_s = 0.0
        self.t_progress = 0.0
        self.recoveries = 0
        self.recovery_phase: str | None = None
        self.phase_end = 0.0
        self.final: FollowerCommand | None = None
        self.cross_track_m = 0.0
        self._body_hits: NDArray[np.float64] = np.zeros((0, 2))
        self._body_turn = False  # turning in place towards the path after a body hit
        self.body_turns = 0  # how often the body check turned the robot instead of stopping

    # --------------------------------------------------------------- geometry
    def _project(self, xy: NDArray[np.float64]) -> tuple[float, float]:
        """Arc length of the closest path point within a window around the last one,
        and the distance to it (m)."""
        f = np.clip(np.einsum("ij,ij->i", xy - self._a, self._d) / self._len2, 0.0, 1.0)
        foot = self._a + f[:, None] * self._d
        dist = np.linalg.norm(foot - xy, axis=1)
        s = self._s0 + f * np.sqrt(self._len2)
        window = (s >= self.s_proj - 0.5) & (s <= self.s_proj + 2.0)
        if not window.any():
            window[:] = True
        dist_w = np.where(window, dist, np.inf)
        k = int(np.argmin(dist_w))
        return float(s[k]), float(dist[k])

    def _path_ahead(self) -> NDArray[np.float64]:
        s0 = min(self.s_proj + 0.2, self.s_end)
        s1 = min(self.s_proj + self.blocked_check_m, self.s_end)
        n = max(2, math.ceil((s1 - s0) / 0.05) + 1)
        return self.traj.points_at_s(np.linspace(s0, s1, n))

    def path_blocked(self, grid: OccupancyGrid | None, scan_points_world: ArrayLike | None) -> bool:
        """Whether an occupied cell or a scan point lies within ``blocked_clearance_m`` of
        the path ahead (from 0.2 m past the robot's projection, ``blocked_check_m`` long)."""
        if self.s_end - self.s_proj < 0.25:
            return False
        pts = self._path_ahead()
        r = self.blocked_clearance_m
        if scan_points_world is not None and len(_within(pts, scan_points_world, r)):
            return True
        if grid is not None:
            rc = math.ceil(r / grid.resolution)
            oi, oj = np.meshgrid(np.arange(-rc, rc + 1), np.arange(-rc, rc + 1))
            keep = (oi * oi + oj * oj) * grid.resolution**2 <= r * r
            offs = np.column_stack([oi[keep], oj[keep]])
            cells = (grid.world_to_cell(pts)[:, None, :] + offs[None]).reshape(-1, 2)
            inside = grid.in_bounds(cells)
            c = cells[inside]
            if c.size and bool(grid.occupied_mask()[c[:, 1], c[:, 0]].any()):
                return True
        return False

    def blocking_points(self, scan_points_world: ArrayLike) -> NDArray[np.float64]:
        """What made :meth:`step` report ``blocked_replan``, ``(M, 2)``: the body check's
        points when that fired, else the scan points within ``blocked_clearance_m`` of
        the path ahead (none near the path's end)."""
        if len(self._body_hits):
            return self._body_hits
        if self.s_end - self.s_proj < 0.25:
            return np.zeros((0, 2))
        return _within(self._path_ahead(), scan_points_world, self.blocked_clearance_m)

    def body_blockers(self, pose: ArrayLike, scan_points_world: ArrayLike) -> NDArray[np.float64]:
        """The scan points ``(M, 2)`` (world m) that the robot's body would touch within
        ``body_check_m`` of driving straight on from ``pose`` [x, y, yaw]: closer than
        ``body_radius_m`` to the centre that far ahead, and in front of the robot. Empty
        when the check is off (``body_radius_m`` None)."""
        if self.body_radius_m is None:
            return np.zeros((0, 2))
        q = np.asarray(pose, dtype=np.float64).reshape(3)
        heading = np.array([math.cos(q[2]), math.sin(q[2])])
        ahead = (q[:2] + self.body_check_m * heading)[None, :]
        hits = _within(ahead, scan_points_world, self.body_radius_m)
        return hits[(hits - q[:2]) @ heading > 0.0]

    # ------------------------------------------------------------------ step
    def _limit(self, v: float, dt: float) -> float:
        dv = self.a_max * dt
        return float(np.clip(v, self.v_cmd - dv, self.v_cmd + dv))

    def _emit(self, v: float, w: float, status: str) -> FollowerCommand:
        self.v_cmd = float(v)
        w = float(np.clip(w, -self.w_max, self.w_max))
        cmd = FollowerCommand(float(v), w, status)
        if status in _TERMINAL:
            self.final = FollowerCommand(0.0, 0.0, status)
            self.v_cmd = 0.0
            return self.final
        return cmd

    def step(
        self,
        pose: ArrayLike,
        t_s: float,
        grid: OccupancyGrid | None = None,
        scan_points_world: ArrayLike | None = None,
    ) -> FollowerCommand:
        """One command for the current ``pose`` ``(3,)`` [x, y, yaw] (world m, rad) at time
        ``t_s`` (s, any monotonic clock); ``grid`` and ``scan_points_world`` ``(M, 2)``
        (world m) are the latest map and scan used for the blockage check."""
        if self.final is not None:
            return self.final
        q = np.asarray(pose, dtype=np.float64).reshape(-1)
        if q.size != 3 or not np.all(np.isfinite(q)):
            raise PlanningError("Follower.step() needs a finite pose [x, y, yaw]")
        t = float(t_s)
        if self.t0 is None:
            self.t0 = t
            self.t_last = t - self.dt_nominal
            self.t_progress = t
        dt = min(max(t - float(self.t_last), 1e-3), 0.5)
        self.t_last = t
        xy, yaw = q[:2], float(q[2])
        s_proj, off = self._project(xy)
        self.s_proj = max(self.s_proj, s_proj) if off < 0.5 else s_proj
        self.cross_track_m = off
        d_goal = float(np.linalg.norm(self.goal - xy))

        near_goal = d_goal <= self.goal_tolerance_m and self.s_end - self.s_proj <= 0.5
        if near_goal and self.v_cmd <= self.a_max * dt + 1e-9:
            return self._emit(0.0, 0.0, "arrived")
        if near_goal:  # brake within the acceleration limit, then report arrival
            return self._emit(self._limit(0.0, dt), 0.0, "following")
        if t - self.t0 > self.timeout_s:
            return self._emit(0.0, 0.0, "timeout")
        if off > self.max_deviation_m:
            return self._emit(0.0, 0.0, "failed")

        # progress / stuck detection
        if self.s_proj > self.best_s + 0.05:
            self.best_s = self.s_proj
            self.t_progress = t
        frac = min(1.0, max(self.v_cmd / self.v_max, 0.3))
        ahead = max(self.lookahead_m * frac, min(0.3, self.lookahead_m))
        target, _ = self.traj.point_at_s(self.s_proj + ahead)
        if d_goal < self.lookahead_m:
            target = self.goal
        alpha = _wrap(math.atan2(target[1] - xy[1], target[0] - xy[0]) - yaw)
        if self.recovery_phase is None and t - self.t_progress > self.stuck_timeout_s:
            self.recoveries += 1
            if self.recoveries > self.max_recoveries:
                return self._emit(0.0, 0.0, "failed")
            back_clear = grid is None or not _occupied_near(
                grid, xy - 0.35 * np.array([math.cos(yaw), math.sin(yaw)]), 0.25
            )
            self.recovery_phase = "backup" if back_clear else "rotate"
            self.phase_end = t + (self.backup_s if back_clear else self.rotate_s)
        if self.recovery_phase is not None:
            if self.recovery_phase == "backup":
                if t < self.phase_end:
                    return self._emit(-self.backup_speed, 0.0, "stuck_recovering")
                self.recovery_phase, self.phase_end = "rotate", t + self.rotate_s
            if t < self.phase_end and abs(alpha) > 0.2:
                w = math.copysign(max(0.3, min(self.w_max, 1.5 * abs(alpha))), alpha)
                return self._emit(0.0, w, "stuck_recovering")
            self.recovery_phase = None
            self.t_progress = t
            self.v_cmd = 0.0

        if self.path_blocked(grid if self.map_blockage else None, scan_points_world):
            return self._emit(0.0, 0.0, "blocked_replan")

        # reference: virtual time advances only while the robot keeps up
        s_ref, v_ref, _ = self.traj.state_at(self.tau)
        if s_ref - self.s_proj < self.max_lag_m:
            self.tau = min(self.tau + dt, self.traj.duration)
            s_ref, v_ref, _ = self.traj.state_at(self.tau)
        v_des = v_ref + self.lag_gain * (s_ref - self.s_proj)
        remaining = max(self.s_end - self.s_proj, d_goal)
        brake = max(remaining - self.goal_tolerance_m, 0.0)
        v_des = min(v_des, math.sqrt(2.0 * 0.5 * self.a_max * brake))
        v_des = max(v_des, 0.05 if remaining > self.goal_tolerance_m else 0.0)
        v_des = min(v_des, self.v_max)

        if self._body_turn and abs(alpha) <= self.body_align_rad:
            self._body_turn = False
        if abs(alpha) > self.rotate_in_place_rad or self._body_turn:
            v = self._limit(0.0, dt)
            w = math.copysign(min(self.w_max, 1.5 * abs(alpha)), alpha)
            if v > 0.0:
                w = float(np.clip(w, -self.w_max, self.w_max))
            return self._emit(v, w, "following")
        ld = max(float(np.linalg.norm(target - xy)), 1e-3)
        kappa = 2.0 * math.sin(alpha) / ld
        v = v_des * max(math.cos(alpha), 0.0)
        if abs(kappa) > 1e-9:
            v = min(v, self.w_max / abs(kappa))
        v = max(0.0, self._limit(v, dt))
        if v > 0.0 and scan_points_world is not None and self.body_radius_m is not None:
            # the path ahead is clear, but the body, off the path, is about to touch
            # (pure pursuit cuts corners; the map may be a few cm off): turn towards the
            # path, or stop and re-plan when already facing it
            hits = self.body_blockers(q, scan_points_world)
            if len(hits) and abs(alpha) > self.body_align_rad:
                # facing off the path: turn in place towards it before driving on
                self._body_turn = True
                self.body_turns += 1
                w = math.copysign(max(0.3, min(self.w_max, 1.5 * abs(alpha))), alpha)
                return self._emit(0.0, w, "following")
            if len(hits):
                self._body_hits = hits
                return self._emit(0.0, 0.0, "blocked_replan")
        w = v * kappa
        if v < 0.1:  # at low speed pure pursuit turns too slowly: add a heading term
            w += (1.0 - v / 0.1) * 1.0 * alpha
        return self._emit(v, w, "following")


def nearest_occupied_m(grid: OccupancyGrid, xy: ArrayLike, r_max: float) -> float:
    """Distance (m) from ``xy`` ``[x, y]`` (the grid's frame, m) to the centre of the
    nearest occupied cell of ``grid``, looking no further than ``r_max`` (m): ``r_max``
    when none is that near. Cells beyond the grid count as not occupied."""
    p = np.asarray(xy, dtype=np.float64).reshape(2)
    rc = math.ceil(r_max / grid.resolution)
    c = grid.world_to_cell(p[None])[0]
    i0, i1 = max(c[0] - rc, 0), min(c[0] + rc + 1, grid.width)
    j0, j1 = max(c[1] - rc, 0), min(c[1] + rc + 1, grid.height)
    if i0 >= i1 or j0 >= j1:
        return float(r_max)
    jj, ii = np.nonzero(grid.occupied_mask()[j0:j1, i0:i1])
    if not len(ii):
        return float(r_max)
    centres = grid.cell_to_world(np.column_stack([ii + i0, jj + j0]))
    return float(min(r_max, np.hypot(*(centres - p).T).min()))


def _occupied_near(grid: OccupancyGrid, xy: NDArray[np.float64], r: float) -> bool:
    rc = math.ceil(r / grid.resolution)
    c = grid.world_to_cell(xy[None])[0]
    i0, i1 = max(c[0] - rc, 0), min(c[0] + rc + 1, grid.width)
    j0, j1 = max(c[1] - rc, 0), min(c[1] + rc + 1, grid.height)
    if i0 >= i1 or j0 >= j1:
        return True
    return bool(grid.occupied_mask()[j0:j1, i0:i1].any())
