"""The 2D laser scan value type (ROS ``sensor_msgs/LaserScan`` semantics)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.slam.errors import InputError


@dataclass(frozen=True, eq=False)
class LaserScan:
    """One planar lidar sweep in the sensor frame.

    Beam ``i`` points at ``angle_min + i * angle_increment`` (rad, counter-clockwise
    from the sensor's x axis) and measured ``ranges[i]`` metres. A beam is valid when
    its range is finite and ``range_min <= r <= range_max``; NaN, inf, negative and
    out-of-range readings are kept in ``ranges`` but masked out by :meth:`valid_mask`.
    ``stamp_ns`` is the acquisition time in integer nanoseconds.
    """

    ranges: NDArray[np.float32]
    angle_min: float
    angle_increment: float
    range_min: float = 0.0
    range_max: float = float("inf")
    stamp_ns: int = 0
    frame_id: str = "laser"
    intensities: NDArray[np.float32] | None = field(default=None)

    def __post_init__(self) -> None:
        r = np.asarray(self.ranges, dtype=np.float32).reshape(-1)
        object.__setattr__(self, "ranges", r)
        if r.size == 0:
            raise InputError("a LaserScan needs at least one beam")
        if not np.isfinite(self.angle_min) or not np.isfinite(self.angle_increment):
            raise InputError("LaserScan angle_min and angle_increment must be finite")
        if self.angle_increment == 0.0:
            raise InputError("LaserScan angle_increment must be non-zero")
        if not (self.range_min >= 0.0) or not (self.range_max > self.range_min):
            raise InputError(
                f"LaserScan needs 0 <= range_min < range_max, got {self.range_min}, "
                f"{self.range_max}"
            )
        object.__setattr__(self, "stamp_ns", int(self.stamp_ns))
        if self.intensities is not None:
            it = np.asarray(self.intensities, dtype=np.float32).reshape(-1)
            if it.shape != r.shape:
                raise InputError("LaserScan intensities must match ranges in length")
            object.__setattr__(self, "intensities", it)

    @classmethod
    def from_fov(
        cls,
        ranges: ArrayLike,
        fov_rad: float,
        *,
        range_max: float,
        range_min: float = 0.0,
        stamp_ns: int = 0,
    ) -> LaserScan:
        """A scan whose beams span ``[-fov/2, +fov/2]`` symmetrically (both ends included)."""
        r = np.asarray(ranges, dtype=np.float32).reshape(-1)
        inc = fov_rad / max(len(r) - 1, 1)
        return cls(r, -fov_rad / 2.0, inc, range_min, range_max, stamp_ns)

    @property
    def n_beams(self) -> int:
        return int(self.ranges.size)

    @property
    def angle_max(self) -> float:
        return self.angle_min + (self.n_beams - 1) * self.angle_increment

    def angles(self) -> NDArray[np.float64]:
        """Beam angles in radians, shape ``(n_beams,)``."""
        return self.angle_min + np.arange(self.n_beams) * self.angle_increment

    def valid_mask(self) -> NDArray[np.bool_]:
        """True for beams with a finite range in ``[range_min, range_max]``."""
        r = self.ranges
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min) & (r <= self.range_max) & (r >= 0)

    def points(self) -> NDArray[np.float64]:
        """Valid beam end points ``(M, 2)`` in metres, in the sensor frame."""
        m = self.valid_mask()
        a = self.angles()[m]
        r = self.ranges[m].astype(np.float64)
        return np.column_stack([r * np.cos(a), r * np.sin(a)])
