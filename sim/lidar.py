"""The 2D lidar model shared by the physics and the fast mode: beam layout and noise.

Defaults are a UST-10LX-class scanner cut to the paper's sensor: 180 deg field of view,
8 m range, 360 beams, 10 Hz, Gaussian range noise with sigma 0.02 m. Beam ``i`` points
at ``-fov/2 + i * fov/(beams-1)`` (both ends included) in the sensor frame, which is the
robot's base frame (the sensor sits on the robot's vertical axis, above its body).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.sim.errors import SimError
from maslam.slam.scan import LaserScan

DEFAULT_FOV_RAD = math.pi
DEFAULT_RANGE_M = 8.0
DEFAULT_BEAMS = 360
DEFAULT_RATE_HZ = 10.0
DEFAULT_SIGMA_M = 0.02
DEFAULT_RANGE_MIN_M = 0.05


@dataclass(frozen=True)
class LidarModel:
    """Beam geometry and range noise of the simulated lidar (m, rad, Hz)."""

    fov_rad: float = DEFAULT_FOV_RAD
    range_max: float = DEFAULT_RANGE_M
    beams: int = DEFAULT_BEAMS
    rate_hz: float = DEFAULT_RATE_HZ
    noise_sigma_m: float = DEFAULT_SIGMA_M
    range_min: float = DEFAULT_RANGE_MIN_M
    frame_id: str = "laser"

    def __post_init__(self) -> None:
        if not (0 < self.fov_rad <= 2 * math.pi):
            raise SimError(f"lidar fov must lie in (0, 2 pi] rad, got {self.fov_rad}")
        if not self.range_max > self.range_min >= 0:
            raise SimError(f"lidar needs 0 <= range_min < range_max, got {self.range_max}")
        if self.beams < 2:
            raise SimError(f"lidar needs at least 2 beams, got {self.beams}")
        if not self.rate_hz > 0:
            raise SimError(f"lidar rate must be > 0 Hz, got {self.rate_hz}")
        if not self.noise_sigma_m >= 0:
            raise SimError(f"lidar noise sigma must be >= 0 m, got {self.noise_sigma_m}")

    @property
    def angle_min(self) -> float:
        return -0.5 * self.fov_rad

    @property
    def angle_increment(self) -> float:
        return self.fov_rad / (self.beams - 1)

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.rate_hz)

    def angles(self) -> NDArray[np.float64]:
        """Beam angles (rad) in the sensor frame, shape ``(beams,)``."""
        return self.angle_min + np.arange(self.beams) * self.angle_increment

    def make_scan(
        self, true_ranges: ArrayLike, stamp_ns: int, rng: np.random.Generator | None
    ) -> LaserScan:
        """A LaserScan from noise-free ranges (``inf`` = no return) plus Gaussian noise.

        Noise is added to finite ranges only (``rng`` None or sigma 0: no noise); noisy
        values are floored at ``range_min``; ``inf`` stays ``inf`` (masked out by
        :meth:`LaserScan.valid_mask`).
        """
        r = np.asarray(true_ranges, dtype=np.float64).copy()
        if rng is not None and self.noise_sigma_m > 0:
            z = rng.standard_normal(r.size)
            fin = np.isfinite(r)
            r[fin] = np.maximum(r[fin] + self.noise_sigma_m * z[fin], self.range_min)
        r[r > self.range_max] = np.inf
        return LaserScan(
            r.astype(np.float32),
            self.angle_min,
            self.angle_increment,
            self.range_min,
            self.range_max,
            int(stamp_ns),
            self.frame_id,
        )
