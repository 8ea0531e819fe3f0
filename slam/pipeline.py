"""The online 2D SLAM pipeline: front-end + pose graph + occupancy map.

``SlamPipeline.process(scan, odom_pose)`` is called once per :class:`LaserScan` (10 Hz
in the exploration loop, or as fast as a log replays). Each scan is registered
(point-to-line ICP) against a local map made of the last keyframes, starting from
the wheel-odometry increment when odometry is given (scan-only mode otherwise: a
constant-velocity guess). A scan that has moved ``keyframe_distance_m`` or turned
``keyframe_angle_rad`` since the last keyframe becomes a keyframe: a new pose in the
iSAM2 graph, tied to the previous keyframe by a scan-match ``BetweenFactor``, then
checked for loop closures against older keyframes near its estimate (verified by ICP
fitness, added under a Cauchy kernel). Keyframe scans are rasterised into a log-odds
map. Every pose is in the map frame: the frame of the first pose (the first scan's
sensor pose is ``[0, 0, 0]``).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from maslam.slam import pose2
from maslam.slam.backend import PoseGraph
from maslam.slam.errors import ConfigError
from maslam.slam.freespace import free_space_conflict
from maslam.slam.grid import OccupancyGrid
from maslam.slam.mapping import KeyframeMapper
from maslam.slam.registration import (
    PointMap,
    RegistrationResult,
    cap_information,
    icp_2d,
    voxel_downsample,
)
from maslam.slam.scan import LaserScan

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass
class _Keyframe:
    key: int
    stamp_ns: int
    points: FloatArray  # (M, 2) sensor frame, downsampled, for matching
    dist_travelled: float  # along the trajectory, at this keyframe (m)


def _info_from_sigmas(sx: float, sy: float, syaw: float) -> FloatArray:
    return np.diag([1.0 / sx**2, 1.0 / sy**2, 1.0 / syaw**2])


def _add_cov_floor(info: FloatArray, floor_sigmas: tuple[float, float, float]) -> FloatArray:
    """``inv(inv(info) + diag(floor^2))``: a scan match is never trusted beyond the floor."""
    try:
        cov = np.linalg.inv(info + np.eye(3) * 1e-9)
    except np.linalg.LinAlgError:
        cov = np.eye(3) * 1e3
    cov = 0.5 * (cov + cov.T) + np.diag(np.square(floor_sigmas))
    return np.linalg.inv(cov)


class SlamPipeline:
    """Incremental 2D graph SLAM over :class:`LaserScan` s (see the module docstring).

    Keyword arguments (metres, radians, seconds):
      map_resolution_m: occupancy cell size; max_range_m: beams beyond are not mapped;
      match_range_m: beams beyond are not used for matching;
      keyframe_distance_m / keyframe_angle_rad: keyframe thresholds;
      keyframe_odometry_factor: with odometry, a scan also becomes a keyframe when
        the odometry has moved this many times either threshold since the newest
        keyframe while the estimate has not. A scan match that keeps snapping back
        onto the newest keyframe (a corridor whose side walls the local map lacks just
        past a door: the scan's wall points there match the cross wall) otherwise
        never adds the keyframe that would fill the gap, and the estimate stands still
        while the robot drives on. The keyframe takes the matched pose, so wheels
        spinning against an obstacle only add a keyframe. None: off;
      local_map_keyframes: how many recent keyframes form the matching target at
        least; local_map_travel_m (default None: off): also every older keyframe within
        that much travel of the newest, at most local_map_max_keyframes (a failed match
        is then retried against the newest local_map_keyframes alone);
      voxel_m: downsampling of scan points for matching;
      odom_sigma_xy_m / odom_sigma_yaw_rad + odom_sigma_per_m / odom_sigma_per_rad:
        odometry noise (fixed + proportional to the increment), the ICP prior;
      match_floor_sigmas: covariance floor (std devs) added to every sequential
        scan-match factor; loop_floor_sigmas: the same for loop-closure factors;
      loop_closure: search loop closures; loop_radius_m (+ loop_radius_per_m of
        travel since the last accepted closure, capped at loop_radius_max_m);
      loop_min_travel_m: a candidate must lie this far back along the trajectory;
      loop_max_candidates: ICP checks per keyframe; loop_cooldown_keyframes: no new
        search until this many keyframes after an accepted closure;
      loop_every_keyframes: search only at every k-th keyframe (consecutive keyframes
        see nearly the same place, so this halves the search cost at k=2);
      loop_min_inlier_ratio / loop_max_rmse_m: ICP verification thresholds;
      loop_min_constraint_ratio: reject a closure whose translational information is
        this degenerate (smallest / largest eigenvalue; corridors slide);
      loop_max_correction_m / loop_max_correction_per_m: the drift a closure may
        correct: it must move the current estimate (relative to the candidate keyframe)
        by at most ``loop_max_correction_m + loop_max_correction_per_m x`` the travel
        (m) from the candidate keyframe to the current one. A parallel wall one room
        over can fit a scan as well as the right one; the front end does not drift
        that far over a short stretch of path (None: only the search radius bounds
        the correction);
      loop_confirm_above_m / loop_confirm_tolerance_m / loop_confirm_tolerance_rad /
        loop_confirm_keyframes / loop_confirm_region_m: a closure that corrects the
        estimate by more than ``loop_confirm_above_m`` (m) waits for the next closure
        of another keyframe to the same stretch of old path (candidates within
        ``loop_confirm_region_m`` of travel): agreeing within the tolerances, both go
        in; disagreeing, or neither within ``loop_confirm_keyframes`` keyframes, it is
        dropped (see :meth:`_confirm`; None: every verified closure goes in at once).
        ``loop_log``'s ``accepted`` says whether a closure went in at its own check;
      loop_unique_offsets_m / loop_unique_skip_ratio / loop_unique_above_m: the
        ambiguity test (ICP restarts this far along the weakest direction), skipped
        for closures whose eigenvalue ratio is at least the skip ratio or whose
        correction is below ``loop_unique_above_m``;
      loop_recheck_above_m / loop_recheck_above_rad: a closure that corrects the
        estimate by more than this is re-checked from the estimate itself: ICP with
        a ``loop_recheck_gate_m`` gate started at the graph's guess must not find a
        second good fit there (else the closure is rejected as inconsistent);
      robust_kernel / robust_k: kernel of loop-closure factors;
      max_speed_mps: an ICP result implying a faster motion than this is rejected;
      max_gap_s: a longer pause between scans resets the motion model;
      min_update_distance_m / min_update_angle_rad: with odometry, a scan whose
        odometry increment since the last *matched* scan is below both is not matched:
        its pose is that scan's pose composed with the odometry increment, and it
        joins the trajectory (the "minimum travel" gate of slam_toolbox / GMapping's
        linear/angular update). 0 matches every scan;
      front_gate_m / front_gate_decay / front_tolerance: the scan-to-local-map ICP's
        first correspondence gate (m), its shrink factor per iteration, and its
        convergence tolerance (m and rad per step); front_cap_sigmas: caps the scan
        term's pull against the odometry prior in that ICP (see ``icp_2d``'s
        ``cap_sigmas``; None: uncapped);
      estimate_full_every: after a keyframe, the front end reads back from iSAM2 only
        the newest ``local_map_keyframes + 2`` estimates, and all of them every this
        many keyframes (1: all of them every time). Between full reads its older poses
        are those of the last full read, also after a loop closure has moved them a
        little: the local map uses the fresh newest ones, the loop search tolerates the
        rest. The outputs (``grid``, ``keyframe_poses``, ``trajectory``,
        ``write_graph``) read every pose fresh, in a copy of their own: when and how
        often a caller asks for them does not change the run.
    """

    def __init__(
        self,
        *,
        map_resolution_m: float = 0.1,
        max_range_m: float = 8.0,
        match_range_m: float = 30.0,
        keyframe_distance_m: float = 0.2,
        keyframe_angle_rad: float = 0.2,
        keyframe_odometry_factor: float | None = 2.0,
        local_map_keyframes: int = 10,
        local_map_travel_m: float | None = None,
        local_map_max_keyframes: int = 60,
        voxel_m: float = 0.05,
        odom_sigma_xy_m: float = 0.02,
        odom_sigma_yaw_rad: float = 0.01,
        odom_sigma_per_m: float = 0.1,
        odom_sigma_per_rad: float = 0.1,
        match_floor_sigmas: tuple[float, float, float] = (0.05, 0.05, 0.02),
        loop_floor_sigmas: tuple[float, float, float] = (0.05, 0.05, 0.02),
        loop_closure: bool = True,
        loop_radius_m: float = 1.5,
        loop_radius_per_m: float = 0.05,
        loop_radius_max_m: float = 5.0,
        loop_min_travel_m: float = 8.0,
        loop_max_candidates: int = 2,
        loop_cooldown_keyframes: int = 2,
        loop_every_keyframes: int = 2,
        loop_submap_half: int = 15,
        loop_min_inlier_ratio: float = 0.6,
        loop_max_rmse_m: float = 0.03,
        loop_min_constraint_ratio: float = 0.1,
        loop_max_correction_m: float | None = 0.5,
        loop_max_correction_per_m: float = 0.02,
        loop_confirm_above_m: float | None = 0.5,
        loop_confirm_tolerance_m: float = 0.35,
        loop_confirm_tolerance_rad: float = 0.1,
        loop_confirm_keyframes: int = 40,
        loop_confirm_region_m: float = 10.0,
        loop_free_space_max: float | None = 0.08,
        loop_unique_above_m: float = 0.0,
        shaped_information: bool = True,
        loop_unique_offsets_m: tuple[float, ...] = (0.6,),
        loop_unique_skip_ratio: float = 0.5,
        loop_recheck_above_m: float = 0.15,
        loop_recheck_above_rad: float = 0.05,
        loop_recheck_gate_m: float = 0.3,
        robust_kernel: str = "cauchy",
        robust_k: float = 1.0,
        max_speed_mps: float = 3.0,
        max_gap_s: float = 5.0,
        min_update_distance_m: float = 0.2,
        min_update_angle_rad: float = 0.2,
        front_gate_m: float = 1.0,
        front_gate_decay: float = 0.6,
        front_tolerance: float = 1e-4,
        front_cap_sigmas: tuple[float, float, float] | None = (0.003, 0.003, 0.0015),
        estimate_full_every: int = 10,
    ) -> None:
        self.front_gate = (float(front_gate_m), float(front_gate_decay), float(front_tolerance))
        self.front_cap = None if front_cap_sigmas is None else tuple(map(float, front_cap_sigmas))
        self.min_update = (float(min_update_distance_m), float(min_update_angle_rad))
        self.match_range_m = match_range_m
        self.kf_dist = keyframe_distance_m
        self.kf_angle = keyframe_angle_rad
        if keyframe_odometry_factor is not None and not keyframe_odometry_factor >= 1:
            raise ConfigError(
                f"keyframe_odometry_factor must be >= 1 or None, got {keyframe_odometry_factor}"
            )
        self.kf_odom_factor = keyframe_odometry_factor
        self.local_n = max(1, local_map_keyframes)
        if local_map_travel_m is not None and not local_map_travel_m > 0:
            raise ConfigError(f"local_map_travel_m must be > 0 m or None, got {local_map_travel_m}")
        if local_map_travel_m is not None and local_map_max_keyframes < self.local_n:
            raise ConfigError(
                f"local_map_max_keyframes ({local_map_max_keyframes}) must be >= "
                f"local_map_keyframes ({self.local_n})"
            )
        self.local_travel = local_map_travel_m
        self.local_max = local_map_max_keyframes if local_map_travel_m is not None else self.local_n
        self.voxel_m = voxel_m
        self.odom_sig = (odom_sigma_xy_m, odom_sigma_yaw_rad, odom_sigma_per_m, odom_sigma_per_rad)
        self.match_floor = match_floor_sigmas
        self.loop_floor = loop_floor_sigmas
        self.loop_closure = loop_closure
        self.loop_radius = (loop_radius_m, loop_radius_per_m, loop_radius_max_m)
        self.loop_min_travel = loop_min_travel_m
        self.loop_max_candidates = loop_max_candidates
        self.loop_cooldown = loop_cooldown_keyframes
        self.loop_every = max(1, int(loop_every_keyframes))
        self._last_loop_key = -(10**9)
        self.loop_half = loop_submap_half
        self.loop_min_inlier = loop_min_inlier_ratio
        self.loop_max_rmse = loop_max_rmse_m
        self.loop_min_ratio = loop_min_constraint_ratio
        self.loop_max_correction = (
            None
            if loop_max_correction_m is None
            else (float(loop_max_correction_m), float(loop_max_correction_per_m))
        )
        self.loop_confirm_above = loop_confirm_above_m
        self.loop_confirm_tol = (float(loop_confirm_tolerance_m), float(loop_confirm_tolerance_rad))
        self.loop_confirm_keyframes = int(loop_confirm_keyframes)
        self.loop_confirm_region = float(loop_confirm_region_m)
        if loop_free_space_max is not None and not 0 < loop_free_space_max <= 1:
            raise ConfigError(
                f"loop_free_space_max must be in (0, 1] or None, got {loop_free_space_max}"
            )
        self.loop_free_space_max = loop_free_space_max
        # a large-correction closure waiting for a second one that agrees:
        # (candidate key, key, T_j_key, information, world correction [dx, dy, dyaw])
        self._pending: tuple[int, int, FloatArray, FloatArray, FloatArray] | None = None
        # the keyframe and correction of the last confirmation: further closures of
        # that keyframe (other candidates, searched before the graph moved) that agree
        # go in too
        self._confirmed: tuple[int, FloatArray] | None = None
        self.loop_unique_above = loop_unique_above_m
        self._floor = cap_information if shaped_information else _add_cov_floor
        self.loop_unique_offsets = tuple(loop_unique_offsets_m)
        self.loop_unique_skip_ratio = loop_unique_skip_ratio
        self.loop_recheck_above = loop_recheck_above_m
        self.loop_recheck_above_rad = loop_recheck_above_rad
        self.loop_recheck_gate = loop_recheck_gate_m
        self.max_speed = max_speed_mps
        self.max_gap_ns = int(max_gap_s * 1e9)
        self.graph = PoseGraph(
            robust_kernel=robust_kernel,
            robust_k=robust_k,
            tail_keys=self.local_max + 2,
            full_every=estimate_full_every,
            lazy_loops=estimate_full_every > 1,
        )
        self.mapper = KeyframeMapper(map_resolution_m, max_range_m=max_range_m)
        self._kfs: list[_Keyframe] = []
        self._kf_travel: list[float] = []  # _Keyframe.dist_travelled, for vector maths
        self._kf_est: FloatArray = np.zeros((0, 3))  # cached estimates, keyframe order
        self._local: PointMap | None = None
        self._local_dirty = True
        self._times: list[int] = []
        self._anchor: list[int] = []  # keyframe index of each scan
        self._rel: list[FloatArray] = []  # pose of each scan in its keyframe's frame
        self._last_pose: FloatArray | None = None
        self._last_odom: FloatArray | None = None
        self._kf_odom: FloatArray | None = None  # odometry pose at the newest keyframe
        self._last_stamp: int | None = None  # last matched scan
        self._seen_stamp: int | None = None  # last scan of any kind
        self._odom_only_pose: FloatArray | None = None
        self._velocity = np.zeros(3)  # per-second body increment (scan-only prediction)
        self._travel = 0.0
        self._travel_at_last_loop = 0.0
        self.stats: dict[str, float] = {
            "scans": 0,
            "keyframes": 0,
            "keyframes_by_odometry": 0,
            "loop_closures_accepted": 0,
            "loop_closures_rejected": 0,
            "loop_candidates_tested": 0,
            "loop_closures_ambiguous": 0,
            "loop_closures_inconsistent": 0,
            "loop_closures_implausible": 0,
            "loop_closures_free_space": 0,
            "loop_closures_pending": 0,
            "loop_closures_confirmed": 0,
            "loop_closures_unconfirmed": 0,
            "loop_closures_dropped": 0,
            "registration_failures": 0,
            "registration_retries": 0,
            "skipped_scans_few_points": 0,
            "skipped_scans_bad_timestamp": 0,
            "scans_odometry_only": 0,
            "time_gaps": 0,
            "invalid_beams": 0,
            "update_ms_total": 0.0,
        }
        self.loop_edges: list[tuple[int, int]] = []
        # (candidate key, key, ICP T_j_key, travel since the last closure (m), accepted)
        self.loop_log: list[tuple[int, int, FloatArray, float, bool]] = []

    # ------------------------------------------------------------------ helpers
    def _odom_information(self, delta: FloatArray) -> FloatArray:
        sxy, syaw, pm, pr = self.odom_sig
        d = float(np.hypot(delta[0], delta[1]))
        a = abs(float(delta[2]))
        sx = sxy + pm * d
        sa = syaw + pr * a + 0.02 * d
        return _info_from_sigmas(sx, sx, sa)

    def _scan_points(self, scan: LaserScan) -> tuple[FloatArray, NDArray[np.bool_]]:
        valid = scan.valid_mask()
        r = scan.ranges
        with np.errstate(invalid="ignore"):
            use = valid & (r <= self.match_range_m) & (r > 0.05)
        a = scan.angles()[use]
        rr = r[use].astype(np.float64)
        pts = np.column_stack([rr * np.cos(a), rr * np.sin(a)])
        return voxel_downsample(pts, self.voxel_m), valid

    def _refresh_estimates(self) -> None:
        # Older keyframes may be stale after a loop closure (read back every
        # estimate_full_every keyframes): fine for the local map (the newest ones are
        # fresh) and the loop-candidate search. Outputs read their own fresh copy
        # (_output_estimates), which leaves this cache alone.
        self._kf_est = self.graph.estimates(stale_ok=True)

    def _output_estimates(self) -> FloatArray:
        """Every keyframe's current estimate, read fresh for an output (and the map
        moved with them). It leaves the front end's own cached estimates as they are,
        so when and how often a caller asks for outputs does not change the run."""
        est = self.graph.current_estimates()
        self.mapper.update_poses(est)
        return est

    def _local_start(self) -> int:
        """Index of the oldest keyframe in the scan-matching target: the newest
        ``local_map_keyframes``, and with ``local_map_travel_m`` also every older one
        within that much travel of the newest, at most ``local_map_max_keyframes``."""
        n = len(self._kfs)
        lo = max(0, n - self.local_n)
        if self.local_travel is None or lo == 0:
            return lo
        floor = max(0, n - self.local_max)
        travel = np.asarray(self._kf_travel[floor:lo], dtype=np.float64)
        within = np.flatnonzero(self._kf_travel[-1] - travel <= self.local_travel)
        return floor + int(within[0]) if len(within) else lo

    def _target_from(self, lo: int) -> PointMap:
        """The points of keyframes ``lo`` to the newest, in the map frame, as a target."""
        pts = [
            pose2.transform_points(self._kf_est[i], self._kfs[i].points)
            for i in range(lo, len(self._kfs))
        ]
        return PointMap(voxel_downsample(np.vstack(pts), self.voxel_m))

    def _local_map(self) -> PointMap:
        if self._local is None or self._local_dirty:
            self._local = self._target_from(self._local_start())
            self._local_dirty = False
        return self._local

    # ------------------------------------------------------------------ main entry
    def process(self, scan: LaserScan, odom_pose: FloatArray | None = None) -> FloatArray:
        """Add one scan (and the odometry pose at its time, any fixed frame) -> map pose."""
        t0 = time.perf_counter()
        stamp = int(scan.stamp_ns)
        if self._seen_stamp is not None and stamp <= self._seen_stamp:
            self.stats["skipped_scans_bad_timestamp"] += 1
            return self._current_pose()
        odom = None if odom_pose is None else np.asarray(odom_pose, dtype=np.float64)
        if odom is not None and not np.all(np.isfinite(odom)):
            odom = None
        prev_seen, self._seen_stamp = self._seen_stamp, stamp
        if (
            odom is not None
            and self._last_odom is not None
            and self._last_pose is not None
            and prev_seen is not None
            and stamp - prev_seen <= self.max_gap_ns
        ):
            inc = pose2.between(self._last_odom, odom)
            if np.hypot(inc[0], inc[1]) < self.min_update[0] and abs(inc[2]) < self.min_update[1]:
                pose = pose2.compose(self._last_pose, inc)
                self._record(stamp, pose)
                self._odom_only_pose = pose
                self.stats["scans"] += 1
                self.stats["scans_odometry_only"] += 1
                self.stats["update_ms_total"] += (time.perf_counter() - t0) * 1e3
                return pose.copy()
        self._odom_only_pose = None
        pts, valid = self._scan_points(scan)
        self.stats["invalid_beams"] += int((~valid).sum())
        self.stats["scans"] += 1
        if self._last_pose is None:
            pose = np.zeros(3)
            self._new_keyframe(scan, pts, valid, pose)
            self._kf_odom = odom
            self.graph.add_prior(0, pose, _info_from_sigmas(1e-3, 1e-3, 1e-4))
            self.graph.optimize()
            self._refresh_estimates()
            self._finish(stamp, pose, odom, t0)
            return pose.copy()

        dt_ns = stamp - self._last_stamp
        gap = prev_seen is None or stamp - prev_seen > self.max_gap_ns
        if gap:
            self.stats["time_gaps"] += 1
            self._velocity[:] = 0.0
        if odom is not None and self._last_odom is not None:
            delta = pose2.between(self._last_odom, odom)
            prior = self._odom_information(delta)
        else:
            delta = self._velocity * (dt_ns * 1e-9)
            prior = _info_from_sigmas(1.0, 1.0, 0.5) * (0.0 if gap else 1.0)
        guess = pose2.compose(self._last_pose, delta)

        pose = guess
        if len(pts) < 10:
            self.stats["skipped_scans_few_points"] += 1
            res = None
        else:
            res = self._register(pts, guess, prior, dt_ns)
            if res is None and odom is None and np.any(delta):
                # Scan-only: the constant-velocity guess may be what failed; try from
                # standing still, and stand still if that fails too (an unverified
                # velocity extrapolated scan after scan runs away).
                res = self._register(pts, self._last_pose, prior, dt_ns)
                pose = self._last_pose.copy()
            if res is None:
                self.stats["registration_failures"] += 1
            else:
                pose = res.pose
        # keyframe decision
        kf_pose = self._kf_est[-1]
        rel = pose2.between(kf_pose, pose)
        new_kf = np.hypot(rel[0], rel[1]) >= self.kf_dist or abs(rel[2]) >= self.kf_angle or gap
        if not new_kf and self._odometry_says_keyframe(odom):
            new_kf = True
            self.stats["keyframes_by_odometry"] += 1
        if new_kf:
            self._kf_odom = odom
            prev = len(self._kfs) - 1
            if res is not None:
                info = self._floor(res.information, self.match_floor) + prior
            else:
                info = prior if np.any(prior) else _info_from_sigmas(1.0, 1.0, 0.5)
            key = self._new_keyframe(scan, pts, valid, pose)
            self.graph.add_between(prev, key, rel, info)
            if self.loop_closure:
                self._search_loops(key, pose)
            self.graph.optimize()
            self._refresh_estimates()
            pose = self._kf_est[-1].copy()
        self._finish(stamp, pose, odom, t0)
        return pose.copy()

    def _odometry_says_keyframe(self, odom: FloatArray | None) -> bool:
        """Whether the odometry moved ``keyframe_odometry_factor`` times a keyframe
        threshold since the newest keyframe (see the class docstring)."""
        if self.kf_odom_factor is None or odom is None or self._kf_odom is None:
            return False
        rel = pose2.between(self._kf_odom, odom)
        f = self.kf_odom_factor
        moved = np.hypot(rel[0], rel[1]) >= f * self.kf_dist
        return bool(moved or abs(rel[2]) >= f * self.kf_angle)

    def _register(
        self, pts: FloatArray, guess: FloatArray, prior: FloatArray, dt_ns: int
    ) -> RegistrationResult | None:
        """Scan-to-local-map ICP from ``guess``; None when the fit is poor or too fast.

        With the travel window (``local_map_travel_m``) a failed fit is tried again
        against the newest ``local_map_keyframes`` alone: older keyframes can pull ICP
        off when the guess is far out (one such scan broke the Intel log, docs/slam.md).
        """
        res = self._fit(pts, self._local_map(), guess, prior, dt_ns)
        if res is None and len(self._kfs) - self._local_start() > self.local_n:
            self.stats["registration_retries"] += 1
            newest = self._target_from(max(0, len(self._kfs) - self.local_n))
            res = self._fit(pts, newest, guess, prior, dt_ns)
        return res

    def _fit(
        self, pts: FloatArray, target: PointMap, guess: FloatArray, prior: FloatArray, dt_ns: int
    ) -> RegistrationResult | None:
        res = icp_2d(
            pts,
            target,
            guess,
            prior_information=prior,
            max_correspondence_m=self.front_gate[0],
            gate_decay=self.front_gate[1],
            tolerance=self.front_gate[2],
            cap_sigmas=self.front_cap,
        )
        jump = np.hypot(*(res.pose[:2] - self._last_pose[:2]))
        limit = self.max_speed * max(dt_ns * 1e-9, 0.1) + 0.2
        if res.inlier_ratio < 0.25 or not np.isfinite(res.rmse) or jump > limit:
            return None
        return res

    def _current_pose(self) -> FloatArray:
        """The pose of the latest accepted scan (matched or odometry-only)."""
        p = self._odom_only_pose if self._odom_only_pose is not None else self._last_pose
        return np.zeros(3) if p is None else p.copy()

    def _record(self, stamp: int, pose: FloatArray) -> None:
        """Add a scan's pose to the trajectory, relative to the newest keyframe."""
        ki = len(self._kfs) - 1
        self._times.append(stamp)
        self._anchor.append(ki)
        self._rel.append(pose2.between(self._kf_est[ki], pose))

    def _finish(self, stamp: int, pose: FloatArray, odom: FloatArray | None, t0: float) -> None:
        if self._last_pose is not None and self._last_stamp is not None:
            dt = (stamp - self._last_stamp) * 1e-9
            if 0 < dt < self.max_gap_ns * 1e-9:
                v = pose2.between(self._last_pose, pose) / dt
                speed = float(np.hypot(v[0], v[1]))
                if speed > self.max_speed:  # the prediction never outruns the speed gate
                    v[:2] *= self.max_speed / speed
                self._velocity = v
        self._record(stamp, pose)
        if self._last_pose is not None:
            self._travel += float(np.hypot(*(pose[:2] - self._last_pose[:2])))
        self._last_pose = pose.copy()
        self._last_stamp = stamp
        if odom is not None:
            self._last_odom = odom.copy()
        self.stats["update_ms_total"] += (time.perf_counter() - t0) * 1e3

    def _new_keyframe(
        self, scan: LaserScan, pts: FloatArray, valid: NDArray[np.bool_], pose: FloatArray
    ) -> int:
        key = len(self._kfs)
        self._kfs.append(_Keyframe(key, int(scan.stamp_ns), pts, self._travel))
        self._kf_travel.append(float(self._travel))
        self.graph.add_pose(key, pose)
        self._kf_est = np.vstack([self._kf_est, pose[None, :]])
        r = scan.ranges
        with np.errstate(invalid="ignore"):
            no_ret = np.isposinf(r) | (r > scan.range_max)
        self.mapper.add_keyframe(key, pose, r, scan.angles(), valid, no_ret)
        self._local_dirty = True
        self.stats["keyframes"] += 1
        return key

    # ------------------------------------------------------------------ loops
    def _search_loops(self, key: int, pose: FloatArray) -> None:
        self._expire_pending(key)
        if key - self._last_loop_key < self.loop_cooldown or key % self.loop_every:
            return
        r0, per_m, rmax = self.loop_radius
        since = self._travel - self._travel_at_last_loop  # m, fixed for this search
        radius = min(rmax, r0 + per_m * since)
        n_old = key - self.local_n
        if n_old <= 0:
            return
        travel = np.asarray(self._kf_travel[:n_old])
        far_back = (self._travel - travel) >= self.loop_min_travel
        est = self._kf_est[:n_old]
        d = np.hypot(est[:, 0] - pose[0], est[:, 1] - pose[1])
        cand = np.flatnonzero(far_back & (d <= radius))
        if len(cand) == 0:
            return
        cand = cand[np.argsort(d[cand])][: self.loop_max_candidates]
        src = self._kfs[key].points
        for j in cand:
            self.stats["loop_candidates_tested"] += 1
            lo, hi = max(0, j - self.loop_half), min(n_old, j + self.loop_half + 1)
            tj = pose2.inverse(est[j])
            rel = [pose2.compose(tj, est[i]) for i in range(lo, hi)]  # in j's frame
            sub = [pose2.transform_points(t, self._kfs[lo + n].points) for n, t in enumerate(rel)]
            target = PointMap(voxel_downsample(np.vstack(sub), self.voxel_m))
            guess = pose2.between(est[j], pose)
            between = self._travel - self._kf_travel[int(j)]  # m of path from j to here
            origins = np.array([t[:2] for t in rel])
            ok, res = self._verify_loop(src, target, guess, radius, between, submap=(origins, sub))
            if not ok:
                self.loop_log.append((int(j), key, res.pose.copy(), since, False))
                self.stats["loop_closures_rejected"] += 1
                continue
            info = self._floor(res.information, self.loop_floor)
            implied = pose2.compose(est[j], res.pose)  # this keyframe, as the closure has it
            if not self._confirm(int(j), key, res.pose, info, implied, pose):
                self.loop_log.append((int(j), key, res.pose.copy(), since, False))
                continue  # waits for a second closure that agrees
            self.loop_log.append((int(j), key, res.pose.copy(), since, True))
            self._add_loop(int(j), key, res.pose, info)

    def _add_loop(self, j: int, key: int, t_jk: FloatArray, info: FloatArray) -> None:
        self.graph.add_between(j, key, t_jk, info, robust=True)
        self.loop_edges.append((j, key))
        self.stats["loop_closures_accepted"] += 1
        self._travel_at_last_loop = self._travel
        self._last_loop_key = key

    def _agree(self, a: FloatArray, b: FloatArray) -> bool:
        """Whether two corrections [dx, dy, dyaw] (m, rad) agree within the tolerances."""
        tol_m, tol_rad = self.loop_confirm_tol
        return bool(
            np.hypot(a[0] - b[0], a[1] - b[1]) <= tol_m
            and abs(float(pose2.wrap_angle(a[2] - b[2]))) <= tol_rad
        )

    def _expire_pending(self, key: int, now: bool = False) -> None:
        """A waiting closure that no second closure confirmed within
        ``loop_confirm_keyframes`` keyframes (or, with ``now``, before a newer one takes
        its place) is dropped. On the corridor bed such closures were more often wrong
        than right (``docs/slam.md``)."""
        pend = self._pending
        if pend is not None and (now or key - pend[1] > self.loop_confirm_keyframes):
            self.stats["loop_closures_unconfirmed"] += 1
            self._pending = None

    def _confirm(
        self,
        j: int,
        key: int,
        t_jk: FloatArray,
        info: FloatArray,
        corrected: FloatArray,
        pose: FloatArray,
    ) -> bool:
        """Whether a verified closure goes into the graph now (``loop_confirm_above_m``).

        ``corrected`` is the pose (map frame) of keyframe ``key`` that the closure
        implies, ``pose`` its current estimate; their difference is the closure's
        correction. A correction larger than ``loop_confirm_above_m`` waits. A later
        closure of another keyframe to the same stretch of old path (candidates at most
        ``loop_confirm_region_m`` of travel apart; another place may have drifted by
        another amount) either agrees with it (within ``loop_confirm_tolerance_m`` /
        ``_rad``: both go in) or disagrees (typically a small one: the estimate was
        right; the waiting one is dropped). With neither for ``loop_confirm_keyframes``
        keyframes it is dropped too (:meth:`_expire_pending`). A scan that faces a wall the
        submap never saw can fit a parallel wall one room over; as the robot moves on,
        its next closures land on the right place, while the closures after real drift
        repeat the same correction.
        """
        if self.loop_confirm_above is None:
            return True
        corr = np.array(
            [
                corrected[0] - pose[0],
                corrected[1] - pose[1],
                float(pose2.wrap_angle(corrected[2] - pose[2])),
            ]
        )
        if self._confirmed is not None and self._confirmed[0] == key:
            if self._agree(corr, self._confirmed[1]):
                return True  # another candidate of the keyframe that confirmed
        pend = self._pending
        if pend is not None and pend[1] == key:
            return False  # the same scan against a neighbouring submap confirms nothing
        same_place = pend is not None and (
            abs(self._kf_travel[j] - self._kf_travel[pend[0]]) <= self.loop_confirm_region
        )
        if pend is not None and same_place:
            self._pending = None
            if self._agree(corr, pend[4]):
                self._add_loop(pend[0], pend[1], pend[2], pend[3])
                self.stats["loop_closures_confirmed"] += 1
                self._confirmed = (key, corr)
                return True
            self.stats["loop_closures_dropped"] += 1  # the waiting one was wrong
        big = bool(np.hypot(corr[0], corr[1]) > self.loop_confirm_above)
        if big and self._pending is not None:  # a large one elsewhere replaces the old
            self._expire_pending(key, now=True)
        if big:
            self._pending = (j, key, t_jk.copy(), info.copy(), corr)
            self.stats["loop_closures_pending"] += 1
            return False
        return True

    def loop_correction_limit(self, path_between_m: float) -> float:
        """The largest correction (m) a closure may make between keyframes this far apart.

        ``loop_max_correction_m + loop_max_correction_per_m x path_between_m``, where
        ``path_between_m`` is the travel (m) from the candidate keyframe to the current
        one: the front end's drift over that stretch bounds how wrong the graph's
        relative estimate can be. ``inf`` when the limit is off.
        """
        if self.loop_max_correction is None:
            return float("inf")
        base, grow = self.loop_max_correction
        return base + grow * path_between_m

    def _verify_loop(
        self,
        src: FloatArray,
        target: PointMap,
        guess: FloatArray,
        radius: float,
        path_between: float,
        submap: tuple[FloatArray, list[FloatArray]] | None = None,
    ) -> tuple[bool, RegistrationResult]:
        """Register a keyframe's scan ``src`` to a candidate's submap and judge the fit.

        ``guess`` is the graph's relative pose (candidate frame), ``radius`` the search
        radius (m), ``path_between`` the travel (m) from the candidate to the keyframe.
        The checks, in order: fit quality (inliers, RMSE), the correction within the
        radius, a non-degenerate constraint, the correction within
        :meth:`loop_correction_limit`; for corrections of at least
        ``loop_recheck_above_m`` / ``_rad``, with ``submap`` (the sensor positions (K, 2)
        and end points of the submap's scans, candidate frame) and
        ``loop_free_space_max``, the free-space conflict (:mod:`maslam.slam.freespace`);
        then for large or half-constrained corrections the ambiguity and the consistency
        re-checks.
        Counts the last four rejection reasons in ``stats``.
        """
        res = icp_2d(
            src,
            target,
            guess,
            max_correspondence_m=min(2.0, radius),
            min_correspondence_m=0.15,
            max_iterations=50,
        )
        corr = pose2.between(guess, res.pose)
        ev = np.linalg.eigvalsh(0.5 * (res.information[:2, :2] + res.information[:2, :2].T))
        shift = float(np.hypot(corr[0], corr[1]))
        ok = (
            res.inlier_ratio >= self.loop_min_inlier
            and res.rmse <= self.loop_max_rmse
            and shift <= radius
            and ev[0] >= self.loop_min_ratio * max(ev[1], 1e-12)
        )
        if ok and shift > self.loop_correction_limit(path_between):
            self.stats["loop_closures_implausible"] += 1
            ok = False
        big = shift >= self.loop_recheck_above or abs(corr[2]) >= self.loop_recheck_above_rad
        if ok and big and submap is not None and self.loop_free_space_max is not None:
            conflict = free_space_conflict(src, res.pose, submap[0], submap[1])
            if conflict.in_free > self.loop_free_space_max:
                self.stats["loop_closures_free_space"] += 1
                ok = False
        well_posed = ev[0] >= self.loop_unique_skip_ratio * max(ev[1], 1e-12)
        if ok and ((not well_posed and shift >= self.loop_unique_above) or big):
            ok = self._unique(src, target, res, radius)
        if ok and big:
            ok = self._consistent_with_guess(src, target, res, guess)
        return bool(ok), res

    def _consistent_with_guess(
        self, src: FloatArray, target: PointMap, res: RegistrationResult, guess: FloatArray
    ) -> bool:
        """False when the graph's own estimate ``guess`` also fits well, away from ``res``.

        A closure that moves the estimate far is only trusted if the place where the
        graph already puts the robot does *not* fit: ICP restarted at ``guess`` with a
        tight gate (it cannot slide away) must not settle on a different good fit.
        Two good fits (the estimate and the closure) mean the place is repetitive (a
        corridor with doors, a 180 deg scan in a symmetric room), and the wide-gate
        search may have slid to the wrong copy.
        """
        r = icp_2d(
            src,
            target,
            guess,
            max_correspondence_m=self.loop_recheck_gate,
            min_correspondence_m=0.1,
            max_iterations=30,
        )
        d = pose2.between(res.pose, r.pose)
        other = np.hypot(d[0], d[1]) > 0.5 * self.loop_recheck_above or abs(d[2]) > (
            0.5 * self.loop_recheck_above_rad
        )
        if other and r.inlier_ratio >= 0.9 * self.loop_min_inlier and r.rmse <= self.loop_max_rmse:
            self.stats["loop_closures_inconsistent"] += 1
            return False
        return True

    def _unique(
        self, src: FloatArray, target: PointMap, res: RegistrationResult, radius: float
    ) -> bool:
        """False when ICP started beside the result settles on another well-fitting pose.

        Repetitive or half-constrained places (a corridor with one weak corner) give
        several good fits; ICP is restarted ``loop_unique_offsets_m`` away along the
        weakest translational direction of the result's information (both ways), and
        the closure is kept only if no restart finds a different good fit.
        """
        _w, v = np.linalg.eigh(0.5 * (res.information[:2, :2] + res.information[:2, :2].T))
        weak = v[:, 0]
        for d in self.loop_unique_offsets:
            for sgn in (1.0, -1.0):
                off = np.array([sgn * d * weak[0], sgn * d * weak[1], 0.0])
                start = pose2.compose(res.pose, off)
                r = icp_2d(
                    src,
                    target,
                    start,
                    max_correspondence_m=min(1.0, radius),
                    min_correspondence_m=0.15,
                    max_iterations=30,
                )
                if (
                    r.inlier_ratio >= 0.9 * self.loop_min_inlier
                    and r.rmse <= self.loop_max_rmse
                    and np.hypot(*pose2.between(res.pose, r.pose)[:2]) > 0.15
                ):
                    self.stats["loop_closures_ambiguous"] += 1
                    return False
        return True

    # ------------------------------------------------------------------ outputs
    def grid(self) -> OccupancyGrid:
        """The current occupancy map (world frame = frame of the first pose)."""
        self._output_estimates()
        return self.mapper.grid()

    def keyframe_poses(self) -> FloatArray:
        """Current estimates of all keyframe poses ``(K, 3)``."""
        return self._output_estimates()

    def keyframe_times(self) -> NDArray[np.int64]:
        return np.array([k.stamp_ns for k in self._kfs], dtype=np.int64)

    def trajectory(self) -> tuple[NDArray[np.int64], FloatArray]:
        """``(times_ns (N,), poses (N, 3))`` of every processed scan, graph-corrected."""
        if not self._times:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 3))
        est = self._output_estimates()
        anchor = np.asarray(self._anchor)
        poses = pose2.compose(est[anchor], np.asarray(self._rel))
        return np.asarray(self._times, dtype=np.int64), poses

    def write_graph(self, path):
        """Write the pose graph (keyframes) as g2o."""
        return self.graph.write_g2o(path)
