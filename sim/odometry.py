"""Wheel-odometry drift model: proportional translational and rotational errors.

Each motion increment ``(dx, dy, dyaw)`` of the robot (in its own frame at the start
of the increment) is turned into the odometry's increment as

* ``ds' = ds (1 + e_s) + k_t sqrt(ds * 1 m) z1``             (along the motion)
* ``dyaw' = dyaw (1 + e_r) + b ds + k_r sqrt(|dyaw| * 1 rad) z2 + k_m sqrt(ds * 1 m) z3``

where ``ds = hypot(dx, dy)``, ``z*`` are fresh standard normals and the systematic
parts ``e_s ~ N(0, k_t)``, ``e_r ~ N(0, k_r)``, ``b ~ N(0, k_m)`` (rad per metre) are
drawn once per run from the seed. With ``k_t`` = 0.02, ``k_m`` = 1 deg/m and ``k_r`` =
0.02 (the defaults) the odometry is off by about 2 % of the distance travelled and
about 1 deg per metre plus 2 % of the rotation, and the random-walk parts do not
depend on the increment size. All draws happen whatever the magnitudes, so for one
seed the error scales linearly with them, and it is exactly zero when they are zero.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.sim.errors import SimError

DEFAULT_TRANS_DRIFT = 0.02
DEFAULT_ROT_PER_M_RAD = math.radians(1.0)
DEFAULT_ROT_DRIFT = 0.02


class OdometryDrift:
    """Integrates true motion increments into a drifting odometry pose (odom frame).

    The odom frame coincides with the world frame at :meth:`reset` (odometry starts at
    the start pose).
    """

    def __init__(
        self,
        trans_drift: float = DEFAULT_TRANS_DRIFT,
        rot_per_m_rad: float = DEFAULT_ROT_PER_M_RAD,
        rot_drift: float = DEFAULT_ROT_DRIFT,
        seed: int | None = 0,
    ) -> None:
        for name, v in (
            ("trans_drift", trans_drift),
            ("rot_per_m_rad", rot_per_m_rad),
            ("rot_drift", rot_drift),
        ):
            if not (math.isfinite(v) and v >= 0):
                raise SimError(f"odometry {name} must be >= 0, got {v}")
        self.trans_drift = float(trans_drift)
        self.rot_per_m_rad = float(rot_per_m_rad)
        self.rot_drift = float(rot_drift)
        self.reset(np.zeros(3), seed)

    @property
    def enabled(self) -> bool:
        return self.trans_drift > 0 or self.rot_per_m_rad > 0 or self.rot_drift > 0

    def reset(self, start_pose: ArrayLike, seed: int | None = 0) -> None:
        self._rng = np.random.default_rng(seed)
        z = self._rng.standard_normal(3)
        self._scale_err = self.trans_drift * z[0]
        self._rot_err = self.rot_drift * z[1]
        self._yaw_bias = self.rot_per_m_rad * z[2]
        self._pose = np.asarray(start_pose, dtype=np.float64).reshape(3).copy()
        self._buf: list[list[float]] = []
        self._k = 0
        self.distance_m = 0.0

    @property
    def pose(self) -> NDArray[np.float64]:
        """The odometry pose ``[x, y, yaw]`` (odom frame)."""
        return self._pose.copy()

    def _normals(self) -> tuple[float, float, float]:
        if self._k >= len(self._buf):
            self._buf = self._rng.standard_normal((512, 3)).tolist()
            self._k = 0
        z = self._buf[self._k]
        self._k += 1
        return z[0], z[1], z[2]

    def noisy_delta(self, delta: ArrayLike) -> NDArray[np.float64]:
        """The odometry's reading of a true body-frame increment ``[dx, dy, dyaw]``."""
        dx, dy, dth = (float(v) for v in np.asarray(delta, dtype=np.float64).reshape(3))
        return np.array(self._noisy(dx, dy, dth))

    def _noisy(self, dx: float, dy: float, dth: float) -> tuple[float, float, float]:
        z0, z1, z2 = self._normals()
        ds = math.hypot(dx, dy)
        self.distance_m += ds
        if ds > 0:
            f = 1.0 + self._scale_err + self.trans_drift * z0 / math.sqrt(ds)
            dx, dy = dx * f, dy * f
        dth = (
            dth * (1.0 + self._rot_err)
            + self._yaw_bias * ds
            + self.rot_drift * math.sqrt(abs(dth)) * z1
            + self.rot_per_m_rad * math.sqrt(ds) * z2
        )
        return dx, dy, dth

    def update(self, delta: ArrayLike) -> NDArray[np.float64]:
        """Add one true increment ``[dx, dy, dyaw]`` (body frame); returns the new pose."""
        d = np.asarray(delta, dtype=np.float64).reshape(3)
        self.update_xyt(float(d[0]), float(d[1]), float(d[2]))
        return self._pose.copy()

    def update_xyt(self, dx: float, dy: float, dth: float) -> None:
        """:meth:`update` for scalars (the simulators' per-step fast path)."""
        ndx, ndy, ndth = self._noisy(dx, dy, dth)
        p = self._pose
        c, s = math.cos(p[2]), math.sin(p[2])
        x = p[0] + c * ndx - s * ndy
        y = p[1] + s * ndx + c * ndy
        th = (p[2] + ndth + math.pi) % (2.0 * math.pi) - math.pi
        self._pose = np.array([x, y, th])
