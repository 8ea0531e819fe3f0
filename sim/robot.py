"""The simulated robots: a pybullet differential-drive UGV and a fast kinematic twin.

Both implement :class:`~maslam.sim.source.SensorSource`: velocity commands in, 2D lidar
scans (``maslam.slam.LaserScan``), drifting wheel odometry and the ground-truth pose
out, on an integer-nanosecond clock that starts at 0 on :meth:`reset`.

* :class:`PhysicsRobot` - pybullet in DIRECT mode; our URDF (``sim/ugv.urdf``: cylinder
  body of radius 0.25 m, two wheels of radius 0.06 m on a 0.38 m track, two
  frictionless casters) driven by wheel velocity control; the world is one static
  body per wall segment and obstacle; collisions are contacts between the robot and
  any world body. The lidar casts 0.4 m above the ground (above the body, so no ray
  can hit the robot) against those same shapes: exactly, in numpy
  (:class:`~maslam.sim.raycast.ShapeRaycaster`, the default for worlds built from
  segments, boxes and circles), or with pybullet's ``rayTestBatch`` (raster worlds).
* :class:`FastRobot` - the same world, lidar model and odometry model, but exact
  unicycle kinematics on the ground-truth grid (a pose whose footprint touches a
  non-free cell is a collision and the robot stops) and the numpy ray caster;
  :meth:`FastRobot.follow_path` drives a whole path in one call, scanning every
  ``scan_every_m`` metres / ``scan_every_rad`` radians instead of at a fixed rate.

Odometry increments are the robot's true body-frame motion between physics steps (ideal
encoders) passed through :class:`~maslam.sim.odometry.OdometryDrift`, so all odometry
error is the configured drift and it is exactly zero when the drift is off.
"""

from __future__ import annotations

import logging
import math
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.sim.errors import SimError
from maslam.sim.lidar import (
    DEFAULT_BEAMS,
    DEFAULT_FOV_RAD,
    DEFAULT_RANGE_M,
    DEFAULT_RATE_HZ,
    DEFAULT_SIGMA_M,
    LidarModel,
)
from maslam.sim.odometry import (
    DEFAULT_ROT_DRIFT,
    DEFAULT_ROT_PER_M_RAD,
    DEFAULT_TRANS_DRIFT,
    OdometryDrift,
)
from maslam.sim.raycast import GridRaycaster, ShapeRaycaster
from maslam.sim.source import SensorSource
from maslam.sim.worlds import WALL_HEIGHT_M, World
from maslam.slam.scan import LaserScan

if TYPE_CHECKING:
    from maslam.sim.config import SimConfig

log = logging.getLogger(__name__)

#: a pybullet contact point counts as a collision when the bodies are at most this far
#: apart (m); getContactPoints also reports points up to 2 cm apart
CONTACT_TOLERANCE_M = 0.001

__all__ = [
    "FastRobot",
    "PathResult",
    "PhysicsRobot",
    "SensorSource",
    "make_robot",
    "robot_from_config",
]

URDF_PATH = Path(__file__).resolve().parent / "ugv.urdf"
URDF_RADIUS_M = 0.25
WHEEL_RADIUS_M = 0.06
WHEEL_TRACK_M = 0.38
LIDAR_HEIGHT_M = 0.4
MAX_SPEED_MPS = 0.45
MAX_YAW_RATE_RPS = 1.5


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _between(a: NDArray[np.float64], b: NDArray[np.float64]) -> tuple[float, float, float]:
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = float(b[0] - a[0]), float(b[1] - a[1])
    return c * dx + s * dy, -s * dx + c * dy, _wrap(float(b[2] - a[2]))


class _RobotBase:
    """What both robots share: limits, lidar model, odometry, clock and scan schedule."""

    def __init__(
        self,
        world: World,
        *,
        lidar_fov_rad: float = DEFAULT_FOV_RAD,
        lidar_range_m: float = DEFAULT_RANGE_M,
        lidar_beams: int = DEFAULT_BEAMS,
        lidar_rate_hz: float = DEFAULT_RATE_HZ,
        lidar_noise_sigma_m: float = DEFAULT_SIGMA_M,
        lidar_enabled: bool = True,
        odom_trans_drift: float = DEFAULT_TRANS_DRIFT,
        odom_rot_per_m_rad: float = DEFAULT_ROT_PER_M_RAD,
        odom_rot_drift: float = DEFAULT_ROT_DRIFT,
        max_speed_mps: float = MAX_SPEED_MPS,
        max_yaw_rate_rps: float = MAX_YAW_RATE_RPS,
        seed: int | None = 0,
        start: ArrayLike | None = None,
    ) -> None:
        if not max_speed_mps > 0 or not max_yaw_rate_rps > 0:
            raise SimError("robot speed limits must be > 0")
        self.world = world
        self.lidar = LidarModel(
            fov_rad=lidar_fov_rad,
            range_max=lidar_range_m,
            beams=lidar_beams,
            rate_hz=lidar_rate_hz,
            noise_sigma_m=lidar_noise_sigma_m,
        )
        self.lidar_enabled = bool(lidar_enabled)
        self.odometry = OdometryDrift(odom_trans_drift, odom_rot_per_m_rad, odom_rot_drift, seed)
        self.max_speed_mps = float(max_speed_mps)
        self.max_yaw_rate_rps = float(max_yaw_rate_rps)
        self.start = (
            np.asarray(world.start, dtype=np.float64).copy()
            if start is None
            else np.asarray(start, dtype=np.float64).reshape(3).copy()
        )
        self.seed = seed
        self.robot_radius_m = world.robot_radius_m
        self._angles = self.lidar.angles()
        self.time_ns = 0
        self.collisions = 0
        self.in_collision = False
        self.distance_m = 0.0
        self._v = 0.0
        self._w = 0.0

    @classmethod
    def from_config(cls, world: World, cfg: SimConfig, **kwargs: Any) -> Any:
        """Build the robot from the ``sim`` section of the root configuration."""
        return cls(
            world,
            lidar_fov_rad=cfg.lidar_fov_rad,
            lidar_range_m=cfg.lidar_range_m,
            lidar_beams=cfg.lidar_beams,
            lidar_rate_hz=cfg.lidar_rate_hz,
            lidar_noise_sigma_m=cfg.lidar_noise_sigma_m,
            odom_trans_drift=cfg.odom_trans_drift,
            odom_rot_per_m_rad=cfg.odom_rot_per_m_rad,
            odom_rot_drift=cfg.odom_rot_drift,
            max_speed_mps=cfg.max_speed_mps,
            max_yaw_rate_rps=cfg.max_yaw_rate_rps,
            seed=cfg.seed,
            **kwargs,
        )

    # -------------------------------------------------------------- common state
    def _reset_common(self, seed: int | None) -> None:
        if seed is not None:
            self.seed = seed
        self._rng = np.random.default_rng(None if self.seed is None else [self.seed, 1])
        self.odometry.reset(self.start, None if self.seed is None else [self.seed, 2])
        self.time_ns = 0
        self._goal_ns = 0
        self._next_scan_ns = self.lidar.period_ns
        self.collisions = 0
        self.in_collision = False
        self.distance_m = 0.0
        self._v = 0.0
        self._w = 0.0
        # (odometry pose, ground-truth pose) at the time of each scan the last advance()
        # returned, in the same order: odometry read at the end of a control step would be
        # up to one physics step per control step late, which matters in fast turns.
        self.scan_poses: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []

    def apply_command(self, v: float, w: float) -> None:
        """Command ``v`` (m/s) and ``w`` (rad/s), clipped to the speed limits."""
        if not (math.isfinite(v) and math.isfinite(w)):
            raise SimError(f"velocity command must be finite, got v={v}, w={w}")
        self._v = min(max(float(v), -self.max_speed_mps), self.max_speed_mps)
        self._w = min(max(float(w), -self.max_yaw_rate_rps), self.max_yaw_rate_rps)

    @property
    def command(self) -> tuple[float, float]:
        return self._v, self._w

    def odometry_pose(self) -> NDArray[np.float64]:
        return self.odometry.pose

    def _set_collision(self, now: bool) -> None:
        if now and not self.in_collision:
            self.collisions += 1
            log.debug(
                "collision %d at t=%.2f s, true pose %s, command (%.2f m/s, %.2f rad/s)",
                self.collisions,
                self.time_ns * 1e-9,
                np.round(self.ground_truth_pose(), 2).tolist(),
                *self.command,
            )
        self.in_collision = now

    def _noisy_scan(self, ranges: NDArray[np.float32], stamp_ns: int) -> LaserScan:
        return self.lidar.make_scan(ranges, stamp_ns, self._rng)


class PhysicsRobot(_RobotBase):
    """The pybullet UGV in DIRECT mode (its own physics client; call :meth:`close`).

    ``physics_hz`` is the fixed physics step (default 50 Hz, a whole number of steps
    per lidar period is best); ``solver_iterations`` trades contact accuracy for speed;
    ``motor_force_n`` is the wheel motor torque limit (N m); ``lidar_backend`` casts
    the lidar with ``"shapes"`` (exact 2D ray casting against the world's boxes and
    circles: the same ranges as pybullet to 1 mm on 99.9 % of beams, the rest grazing
    a corner within 0.5 mm, and 3-6x faster), ``"pybullet"`` (``rayTestBatch``) or
    ``"auto"`` (shapes for worlds with vector geometry, pybullet for raster worlds,
    whose merged boxes are many); ``ray_threads`` the threads of pybullet's ray cast
    (0 = all cores: about 1.5x faster on two cores; 1 when several runs share the
    machine). Other keyword arguments
    are the shared ones: lidar (fov, range, beams, rate, noise sigma), odometry drift,
    speed limits, seed and an optional start pose.
    """

    def __init__(
        self,
        world: World,
        *,
        physics_hz: float = 50.0,
        solver_iterations: int = 10,
        motor_force_n: float = 10.0,
        ray_threads: int = 0,
        lidar_backend: str = "auto",
        **kwargs: Any,
    ) -> None:
        super().__init__(world, **kwargs)
        import pybullet as pb

        self._pb = pb
        self.physics_dt_ns = round(1e9 / physics_hz)
        self._dt = self.physics_dt_ns * 1e-9
        self._motor_force = float(motor_force_n)
        self._ray_threads = int(ray_threads)
        if lidar_backend not in ("auto", "shapes", "pybullet"):
            raise SimError(f"lidar_backend must be auto, shapes or pybullet, got {lidar_backend!r}")
        self._shapes: ShapeRaycaster | None = None
        if lidar_backend == "shapes" or (lidar_backend == "auto" and world.has_vector_geometry):
            self._shapes = ShapeRaycaster(world.solid_boxes(), world.circles)
        self.lidar_backend = "pybullet" if self._shapes is None else "shapes"
        self._cid = pb.connect(pb.DIRECT)
        if self._cid < 0:
            raise SimError("pybullet could not start a DIRECT physics client")
        pb.setGravity(0, 0, -9.81, physicsClientId=self._cid)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self._dt,
            numSolverIterations=int(solver_iterations),
            numSubSteps=0,
            deterministicOverlappingPairs=1,
            physicsClientId=self._cid,
        )
        self._world_bodies = self._build_world()
        self._robot = self._load_robot()
        self.reset(kwargs.get("seed", 0))

    # ----------------------------------------------------------------- building
    def _build_world(self) -> set[int]:
        pb, cid = self._pb, self._cid
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=cid)
        self._plane = pb.createMultiBody(0, plane, physicsClientId=cid)
        pb.changeDynamics(self._plane, -1, lateralFriction=1.0, physicsClientId=cid)
        bodies: set[int] = set()
        hz = 0.5 * WALL_HEIGHT_M
        for cx, cy, sx, sy, yaw in self.world.solid_boxes():
            shape = pb.createCollisionShape(
                pb.GEOM_BOX, halfExtents=[0.5 * sx, 0.5 * sy, hz], physicsClientId=cid
            )
            q = pb.getQuaternionFromEuler([0.0, 0.0, float(yaw)])
            bodies.add(
                pb.createMultiBody(
                    0, shape, basePosition=[cx, cy, hz], baseOrientation=q, physicsClientId=cid
                )
            )
        for cx, cy, r in self.world.circles:
            shape = pb.createCollisionShape(
                pb.GEOM_CYLINDER, radius=float(r), height=WALL_HEIGHT_M, physicsClientId=cid
            )
            bodies.add(pb.createMultiBody(0, shape, basePosition=[cx, cy, hz], physicsClientId=cid))
        log.debug("pybullet world: %d static bodies", len(bodies))
        return bodies

    def _load_robot(self) -> int:
        pb, cid = self._pb, self._cid
        path = URDF_PATH
        if abs(self.robot_radius_m - URDF_RADIUS_M) > 1e-9:
            text = URDF_PATH.read_text().replace(
                f'radius="{URDF_RADIUS_M}"', f'radius="{self.robot_radius_m:.4f}"'
            )
            self._tmp = tempfile.TemporaryDirectory(prefix="maslam-ugv-")
            path = Path(self._tmp.name) / "ugv.urdf"
            path.write_text(text)
        rid = pb.loadURDF(str(path), basePosition=[0, 0, 0.001], physicsClientId=cid)
        names = {
            pb.getJointInfo(rid, j, physicsClientId=cid)[1].decode(): j
            for j in range(pb.getNumJoints(rid, physicsClientId=cid))
        }
        self._wheels = [names["left_wheel_joint"], names["right_wheel_joint"]]
        for name in ("front_caster_joint", "rear_caster_joint"):
            pb.changeDynamics(
                rid,
                names[name],
                lateralFriction=0.0,
                spinningFriction=0.0,
                rollingFriction=0.0,
                physicsClientId=cid,
            )
        for j in self._wheels:
            pb.changeDynamics(rid, j, lateralFriction=1.0, physicsClientId=cid)
        return rid

    def close(self) -> None:
        """Disconnect the physics client (the robot is unusable afterwards)."""
        if getattr(self, "_cid", -1) >= 0:
            try:
                self._pb.disconnect(physicsClientId=self._cid)
            except Exception:  # pragma: no cover - already gone
                pass
            self._cid = -1

    def __enter__(self) -> PhysicsRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        self.close()

    # ------------------------------------------------------------------ control
    def reset(self, seed: int | None = None) -> None:
        """Robot back at the start pose, at rest; clock 0; noise re-seeded."""
        pb, cid = self._pb, self._cid
        self._reset_common(seed)
        q = pb.getQuaternionFromEuler([0.0, 0.0, float(self.start[2])])
        pb.resetBasePositionAndOrientation(
            self._robot, [self.start[0], self.start[1], 0.001], q, physicsClientId=cid
        )
        pb.resetBaseVelocity(self._robot, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        for j in self._wheels:
            pb.resetJointState(self._robot, j, 0.0, 0.0, physicsClientId=cid)
        self._send_wheels()
        for _ in range(5):  # settle on the ground
            pb.stepSimulation(physicsClientId=cid)
        pb.resetBasePositionAndOrientation(
            self._robot,
            [self.start[0], self.start[1], self._read_z()],
            q,
            physicsClientId=cid,
        )
        pb.resetBaseVelocity(self._robot, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        self._gt = self._read_pose()

    def _read_z(self) -> float:
        return float(
            self._pb.getBasePositionAndOrientation(self._robot, physicsClientId=self._cid)[0][2]
        )

    def _read_pose(self) -> NDArray[np.float64]:
        pos, q = self._pb.getBasePositionAndOrientation(self._robot, physicsClientId=self._cid)
        x, y, z, w = q
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        return np.array([pos[0], pos[1], yaw])

    def _send_wheels(self) -> None:
        half = 0.5 * WHEEL_TRACK_M
        wl = (self._v - self._w * half) / WHEEL_RADIUS_M
        wr = (self._v + self._w * half) / WHEEL_RADIUS_M
        self._pb.setJointMotorControlArray(
            self._robot,
            self._wheels,
            self._pb.VELOCITY_CONTROL,
            targetVelocities=[wl, wr],
            forces=[self._motor_force, self._motor_force],
            physicsClientId=self._cid,
        )

    def apply_command(self, v: float, w: float) -> None:
        super().apply_command(v, w)
        self._send_wheels()

    def advance(self, dt_s: float) -> list[LaserScan]:
        """Step the physics for ``dt_s`` seconds (whole physics steps; the remainder is
        carried over to the next call) and return the scans taken meanwhile."""
        if not dt_s >= 0:
            raise SimError(f"advance needs dt >= 0 s, got {dt_s}")
        pb, cid, rid = self._pb, self._cid, self._robot
        self._goal_ns += round(dt_s * 1e9)
        scans: list[LaserScan] = []
        self.scan_poses = []
        world_bodies = self._world_bodies
        while self.time_ns + self.physics_dt_ns <= self._goal_ns:
            pb.stepSimulation(physicsClientId=cid)
            self.time_ns += self.physics_dt_ns
            gt = self._read_pose()
            d = _between(self._gt, gt)
            self.distance_m += math.hypot(d[0], d[1])
            self.odometry.update_xyt(d[0], d[1], d[2])
            self._gt = gt
            contacts = pb.getContactPoints(bodyA=rid, physicsClientId=cid)
            # Bullet keeps manifold points up to its contact-breaking threshold (2 cm)
            # *apart*; a collision is a point at which the bodies touch or penetrate
            self._set_collision(
                any(c[2] in world_bodies and c[8] <= CONTACT_TOLERANCE_M for c in contacts)
            )
            if self.time_ns >= self._next_scan_ns:
                if self.lidar_enabled:
                    scans.append(self.scan())
                    self.scan_poses.append((self.odometry.pose, self._gt.copy()))
                self._next_scan_ns += self.lidar.period_ns
        return scans

    def true_ranges(self, pose: ArrayLike | None = None) -> NDArray[np.float32]:
        """Noise-free lidar ranges (m, ``inf`` = no return) from ``pose`` (default: now)."""
        p = self._gt if pose is None else np.asarray(pose, dtype=np.float64).reshape(3)
        rmax = self.lidar.range_max
        if self._shapes is not None:
            return self._shapes.cast(p, self._angles, rmax)
        th = p[2] + self._angles
        z = LIDAR_HEIGHT_M
        frm = np.column_stack([np.full(th.size, p[0]), np.full(th.size, p[1]), np.full(th.size, z)])
        to = np.column_stack(
            [p[0] + rmax * np.cos(th), p[1] + rmax * np.sin(th), np.full(th.size, z)]
        )
        res = self._pb.rayTestBatch(
            frm.tolist(), to.tolist(), numThreads=self._ray_threads, physicsClientId=self._cid
        )
        frac = np.fromiter((r[2] for r in res), dtype=np.float64, count=len(res))
        ids = np.fromiter((r[0] for r in res), dtype=np.int64, count=len(res))
        out = np.where(ids >= 0, frac * rmax, np.inf)
        return out.astype(np.float32)

    def scan(self) -> LaserScan:
        """A (noisy) scan taken now, stamped with the current time."""
        return self._noisy_scan(self.true_ranges(), self.time_ns)

    def ground_truth_pose(self) -> NDArray[np.float64]:
        return self._gt.copy()

    def set_pose(self, pose: ArrayLike) -> None:
        """Teleport the robot (ground truth only; odometry is not told)."""
        p = np.asarray(pose, dtype=np.float64).reshape(3)
        q = self._pb.getQuaternionFromEuler([0.0, 0.0, float(p[2])])
        self._pb.resetBasePositionAndOrientation(
            self._robot, [p[0], p[1], self._read_z()], q, physicsClientId=self._cid
        )
        self._gt = self._read_pose()


def split_polyline(path_xy: ArrayLike, part_m: float) -> list[NDArray[np.float64]]:
    """Cut a polyline ``(N, 2)`` (m) into consecutive pieces of ``part_m`` of arc length
    (the last one shorter); each piece starts where the previous one ended and keeps the
    polyline's vertices in between. A polyline of one point gives one piece."""
    pts = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
    if not part_m > 0:
        raise SimError(f"part length must be > 0 m, got {part_m}")
    if len(pts) < 2:
        return [pts.copy()]
    seg = np.hypot(*np.diff(pts, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(cum[-1])
    n = max(1, math.ceil(total / part_m - 1e-9))
    cuts = np.minimum(np.arange(1, n + 1) * part_m, total)
    cuts[-1] = total
    pieces: list[NDArray[np.float64]] = []
    prev_s, prev_pt = 0.0, pts[0]
    for c in cuts:
        inner = (cum > prev_s + 1e-12) & (cum < c - 1e-12)
        k = int(np.searchsorted(cum, c, side="left"))
        if k >= len(pts) or cum[k] - c > 1e-12:
            i = max(k - 1, 0)
            f = (c - cum[i]) / seg[i] if seg[i] > 0 else 0.0
            end = pts[i] + f * (pts[i + 1] - pts[i])
        else:
            end = pts[k]
        pieces.append(np.vstack([prev_pt, pts[inner], end]))
        prev_s, prev_pt = float(c), end
    return pieces


@dataclass
class PathResult:
    """What :meth:`FastRobot.follow_path` produced.

    ``scans[k]`` was taken at ``poses[k]`` (ground truth, world frame) with odometry
    ``odom_poses[k]`` (odom frame); ``length_m`` is the distance driven, ``time_s`` the
    robot time it took at the speed limits; ``completed`` is False when a collision
    stopped the robot before the end of the path.
    """

    scans: list[LaserScan]
    poses: NDArray[np.float64]
    odom_poses: NDArray[np.float64]
    length_m: float
    time_s: float
    completed: bool


class _Recording:
    """Scans (with ground-truth and odometry poses) taken along one fast-mode motion, and
    the :class:`PathResult` they make; ``finish`` re-arms the robot's scan clock."""

    def __init__(self, robot: FastRobot) -> None:
        self.robot = robot
        self.scans: list[LaserScan] = []
        self.poses: list[NDArray[np.float64]] = []
        self.odoms: list[NDArray[np.float64]] = []
        self.t0 = robot.time_ns
        self.d0 = robot.distance_m

    def take(self) -> None:
        r = self.robot
        self.poses.append(r._gt.copy())
        self.odoms.append(r.odometry.pose)
        if r.lidar_enabled:
            self.scans.append(r.scan())

    def finish(self, completed: bool) -> PathResult:
        r = self.robot
        r._goal_ns = max(r._goal_ns, r.time_ns)
        r._next_scan_ns = r.time_ns + r.lidar.period_ns
        return PathResult(
            scans=self.scans,
            poses=np.asarray(self.poses).reshape(-1, 3),
            odom_poses=np.asarray(self.odoms).reshape(-1, 3),
            length_m=r.distance_m - self.d0,
            time_s=(r.time_ns - self.t0) * 1e-9,
            completed=completed,
        )


class FastRobot(_RobotBase):
    """Kinematic robot on the ground-truth grid with the numpy lidar (training mode).

    ``step_s`` is the integration step of :meth:`advance` (exact arcs; default 0.02 s);
    ``scan_every_m`` / ``scan_every_rad`` the default scan spacing of
    :meth:`follow_path` and :meth:`turn` (travel, in-place turning).
    """

    def __init__(
        self,
        world: World,
        *,
        step_s: float = 0.02,
        scan_every_m: float = 0.25,
        scan_every_rad: float = math.radians(30.0),
        **kwargs: Any,
    ) -> None:
        super().__init__(world, **kwargs)
        if not step_s > 0:
            raise SimError(f"step_s must be > 0, got {step_s}")
        if not (scan_every_m > 0 and scan_every_rad > 0):
            raise SimError("scan spacing must be > 0 (scan_every_m, scan_every_rad)")
        self.step_ns = round(step_s * 1e9)
        self.scan_every_m = float(scan_every_m)
        self.scan_every_rad = float(scan_every_rad)
        self._caster = GridRaycaster(world.grid)
        self._clear = world.clearance_m
        self.reset(kwargs.get("seed", 0))

    def reset(self, seed: int | None = None) -> None:
        self._reset_common(seed)
        self._gt = self.start.copy()

    def ground_truth_pose(self) -> NDArray[np.float64]:
        return self._gt.copy()

    def set_pose(self, pose: ArrayLike) -> None:
        """Teleport the robot (ground truth only; odometry is not told)."""
        self._gt = np.asarray(pose, dtype=np.float64).reshape(3).copy()

    def clearance_at(self, x: float, y: float) -> float:
        """Clearance (m) of the cell under ``(x, y)``; 0 outside the grid."""
        g = self.world.grid
        ij = g.world_to_cell([[x, y]])[0]
        if not (0 <= ij[0] < g.width and 0 <= ij[1] < g.height):
            return 0.0
        return float(self._clear[ij[1], ij[0]])

    def pose_is_free(self, x: float, y: float) -> bool:
        """True when the footprint centred at ``(x, y)`` (m) touches no non-free cell."""
        return self.clearance_at(x, y) >= self.robot_radius_m

    def true_ranges(self, pose: ArrayLike | None = None) -> NDArray[np.float32]:
        p = self._gt if pose is None else np.asarray(pose, dtype=np.float64).reshape(3)
        return self._caster.cast(p, self._angles, self.lidar.range_max)

    def scan(self) -> LaserScan:
        return self._noisy_scan(self.true_ranges(), self.time_ns)

    def _move(self, delta: NDArray[np.float64]) -> bool:
        """Apply a body-frame motion if the new pose is free, or if it at least increases
        the clearance (backing out of a contact); count a collision when not free."""
        c, s = math.cos(self._gt[2]), math.sin(self._gt[2])
        nx = self._gt[0] + c * delta[0] - s * delta[1]
        ny = self._gt[1] + s * delta[0] + c * delta[1]
        if (delta[0] != 0.0 or delta[1] != 0.0) and not self.pose_is_free(nx, ny):
            # In contact: count it, and allow only motion that backs away from the obstacle.
            self._set_collision(True)
            if self.clearance_at(nx, ny) <= self.clearance_at(self._gt[0], self._gt[1]):
                return False
        else:
            self._set_collision(False)
        self._gt = np.array([nx, ny, _wrap(self._gt[2] + delta[2])])
        self.distance_m += math.hypot(delta[0], delta[1])
        self.odometry.update_xyt(float(delta[0]), float(delta[1]), float(delta[2]))
        return True

    def advance(self, dt_s: float) -> list[LaserScan]:
        """Integrate the command for ``dt_s`` s (exact arcs, steps of ``step_s``)."""
        if not dt_s >= 0:
            raise SimError(f"advance needs dt >= 0 s, got {dt_s}")
        self._goal_ns += round(dt_s * 1e9)
        scans: list[LaserScan] = []
        self.scan_poses = []
        while self.time_ns < self._goal_ns:
            h_ns = min(
                self.step_ns, self._goal_ns - self.time_ns, self._next_scan_ns - self.time_ns
            )
            h = h_ns * 1e-9
            dth = self._w * h
            if abs(dth) < 1e-9:
                delta = np.array([self._v * h, 0.0, dth])
            else:
                rad = self._v / self._w
                delta = np.array([rad * math.sin(dth), rad * (1.0 - math.cos(dth)), dth])
            self._move(delta)
            self.time_ns += h_ns
            if self.time_ns >= self._next_scan_ns:
                if self.lidar_enabled:
                    scans.append(self.scan())
                    self.scan_poses.append((self.odometry.pose, self._gt.copy()))
                self._next_scan_ns += self.lidar.period_ns
        return scans

    def _turn_in_place(
        self, turn: float, scan_every_rad: float, since_rad: float, take: Any
    ) -> tuple[float, bool]:
        """Turn by ``turn`` rad at the yaw-rate limit, calling ``take()`` each time
        ``scan_every_rad`` of turning has accumulated; returns the turn since the last
        scan and whether a scan was taken."""
        scanned = False
        n_turn = max(1, math.ceil(abs(turn) / scan_every_rad - 1e-9))
        for _ in range(n_turn if abs(turn) > 1e-12 else 0):
            da = turn / n_turn
            self._move(np.array([0.0, 0.0, da]))
            self.time_ns += round(abs(da) / self.max_yaw_rate_rps * 1e9)
            since_rad += abs(da)
            if since_rad >= scan_every_rad - 1e-9:
                take()
                since_rad, scanned = 0.0, True
        return since_rad, scanned

    def turn(self, angle_rad: float, scan_every_rad: float | None = None) -> PathResult:
        """Turn in place by ``angle_rad`` (counter-clockwise positive) at the yaw-rate
        limit, scanning every ``scan_every_rad`` (default: the robot's) of turning and at
        the end."""
        scan_every_rad = self.scan_every_rad if scan_every_rad is None else scan_every_rad
        if not scan_every_rad > 0:
            raise SimError("turn needs scan_every_rad > 0")
        rec = _Recording(self)
        since_rad, _ = self._turn_in_place(float(angle_rad), scan_every_rad, 0.0, rec.take)
        if since_rad > 0 or not rec.poses:
            rec.take()
        return rec.finish(completed=True)

    def back_off(self, distance_m: float = 0.2, want_clearance_m: float = 0.1) -> PathResult:
        """Drive (backwards or forwards, without turning) up to ``distance_m`` along the
        heading axis in the direction that gains clearance, until the clearance exceeds
        the footprint by ``want_clearance_m``: how a robot that stopped touching-close
        to a wall makes room before its next path (a scan at the end)."""
        rec = _Recording(self)
        here = self.clearance_at(self._gt[0], self._gt[1])
        c, s = math.cos(self._gt[2]), math.sin(self._gt[2])
        step = self.world.grid.resolution * 0.5
        gains = []
        for sgn in (-1.0, 1.0):
            gains.append(
                self.clearance_at(
                    self._gt[0] + sgn * 2 * step * c, self._gt[1] + sgn * 2 * step * s
                )
            )
        sgn = -1.0 if gains[0] >= gains[1] else 1.0
        moved = 0.0
        while (
            moved < distance_m - 1e-9
            and here < self.robot_radius_m + want_clearance_m
            and max(gains) > here
        ):
            if not self._move(np.array([sgn * step, 0.0, 0.0])):
                break
            self.time_ns += round(step / self.max_speed_mps * 1e9)
            moved += step
            here = self.clearance_at(self._gt[0], self._gt[1])
        rec.take()
        return rec.finish(completed=moved > 0)

    def follow_path(
        self,
        path_xy: ArrayLike,
        scan_every_m: float | None = None,
        scan_every_rad: float | None = None,
        *,
        scan_at_start: bool = True,
    ) -> PathResult:
        """Drive along a polyline ``(N, 2)`` (m, world frame) and scan along the way.

        The robot turns in place towards each next vertex, then drives straight, at its
        speed limits (the clock advances by the time this takes). Scans are taken every
        ``scan_every_m`` of travel, every ``scan_every_rad`` of in-place turning, at the
        start (if ``scan_at_start``) and at the end. A vertex farther than
        ``0.5 * robot radius`` from the current pose is reached through straight
        motion; if the footprint would touch a non-free cell the robot stops there and
        ``completed`` is False.
        """
        pts = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
        scan_every_m = self.scan_every_m if scan_every_m is None else scan_every_m
        scan_every_rad = self.scan_every_rad if scan_every_rad is None else scan_every_rad
        if not (scan_every_m > 0 and scan_every_rad > 0):
            raise SimError("follow_path needs scan_every_m > 0 and scan_every_rad > 0")
        rec = _Recording(self)
        take = rec.take
        if scan_at_start:
            take()
        since_m, since_rad = 0.0, 0.0
        completed = True
        # straight motion in sub-steps that divide the scan spacing and are <= 1 cell
        sub = scan_every_m / math.ceil(scan_every_m / self.world.grid.resolution - 1e-9)
        for target in pts:
            dx, dy = target[0] - self._gt[0], target[1] - self._gt[1]
            dist = math.hypot(dx, dy)
            if dist < 1e-9:
                continue
            turn = _wrap(math.atan2(dy, dx) - self._gt[2])
            since_rad, scanned = self._turn_in_place(turn, scan_every_rad, since_rad, take)
            if scanned:
                since_m = 0.0
            heading = math.atan2(dy, dx)
            left = dist
            while left > 1e-9 and completed:
                ds = min(sub, left)
                if left - ds < 1e-9:
                    ds = left
                # drive towards the exact target (no accumulated heading error)
                if not self._move(np.array([ds, 0.0, 0.0])):
                    completed = False
                    break
                left -= ds
                if left <= 1e-9:
                    self._gt[0], self._gt[1] = float(target[0]), float(target[1])
                self._gt[2] = heading
                self.time_ns += round(ds / self.max_speed_mps * 1e9)
                since_m += ds
                if since_m >= scan_every_m - 1e-9:
                    take()
                    since_m, since_rad = 0.0, 0.0
            if not completed:
                break
        if since_m > 0 or since_rad > 0 or not rec.poses:
            take()
        return rec.finish(completed)

    def follow_path_in_parts(
        self,
        path_xy: ArrayLike,
        part_m: float,
        scan_every_m: float | None = None,
        *,
        scan_at_start: bool = True,
    ) -> Iterator[PathResult]:
        """Follow a polyline ``(N, 2)`` (m, world frame) like :meth:`follow_path`, in
        parts of ``part_m`` of path length, yielding each part's :class:`PathResult`.

        Between parts a caller can update its map and stop following by not asking for
        the next part (physics mode re-checks its target about every metre the same
        way). Each part ends with a scan; the iteration ends after a part that did not
        complete (a collision).
        """
        if not part_m > 0:
            raise SimError(f"follow_path_in_parts needs part_m > 0, got {part_m}")
        pts = np.asarray(path_xy, dtype=np.float64).reshape(-1, 2)
        start = self._gt[:2].copy()
        for k, part in enumerate(split_polyline(np.vstack([start, pts]), part_m)):
            res = self.follow_path(part[1:], scan_every_m, scan_at_start=scan_at_start and k == 0)
            yield res
            if not res.completed:
                return


def robot_from_config(cfg: SimConfig, world: World | None = None) -> PhysicsRobot | FastRobot:
    """The robot the ``sim`` config section describes (its world loaded when not given)."""
    from maslam.sim.worlds import load_world

    if world is None:
        world = load_world(cfg.world, robot_radius_m=cfg.robot_radius_m)
    if cfg.mode == "physics":
        return PhysicsRobot.from_config(
            world,
            cfg,
            physics_hz=cfg.physics_hz,
            ray_threads=cfg.ray_threads,
            lidar_backend=cfg.lidar_backend,
        )
    if cfg.mode == "fast":
        return FastRobot.from_config(
            world,
            cfg,
            scan_every_m=cfg.fast_scan_every_m,
            scan_every_rad=cfg.fast_scan_every_rad,
        )
    raise SimError(f"sim.mode must be physics or fast, got {cfg.mode!r}")


def make_robot(world: World, mode: str = "physics", **kwargs: Any) -> PhysicsRobot | FastRobot:
    """``PhysicsRobot`` for ``mode="physics"``, ``FastRobot`` for ``mode="fast"``."""
    if mode == "physics":
        return PhysicsRobot(world, **kwargs)
    if mode == "fast":
        return FastRobot(world, **kwargs)
    raise SimError(f"unknown sim mode {mode!r} (use physics or fast)")
