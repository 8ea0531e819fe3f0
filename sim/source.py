"""The one robot interface the SLAM and exploration code sees (sim or recorded log).

A :class:`SensorSource` is driven by velocity commands and advanced in time; it returns
the lidar scans produced in each interval and exposes its wheel odometry and, when it
has one, the ground-truth pose. The physics robot, the fast kinematic robot and a
recorded-log replayer all implement it, so their users cannot tell them apart.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from maslam.slam.scan import LaserScan


@runtime_checkable
class SensorSource(Protocol):
    """A robot (simulated or replayed): commands in, scans and odometry out.

    Frames: ``odometry_pose`` is in the odom frame, which coincides with the world frame
    at the start pose; ``ground_truth_pose`` is in the world frame (``None`` for a log
    without ground truth). Poses are ``[x, y, yaw]`` (m, rad); ``time_ns`` is the
    source's clock in integer nanoseconds (0 after :meth:`reset` for the simulators).
    """

    time_ns: int
    collisions: int

    def reset(self, seed: int | None = None) -> None:
        """Back to the start pose and time 0; ``seed`` re-seeds every noise draw."""
        ...

    def apply_command(self, v: float, w: float) -> None:
        """Command forward speed ``v`` (m/s) and yaw rate ``w`` (rad/s); clipped to limits."""
        ...

    def advance(self, dt_s: float) -> list[LaserScan]:
        """Advance the clock by ``dt_s`` seconds; return the scans stamped in that interval."""
        ...

    def odometry_pose(self) -> NDArray[np.float64]:
        """The current wheel-odometry pose ``(3,)`` in the odom frame."""
        ...

    def ground_truth_pose(self) -> NDArray[np.float64] | None:
        """The current true pose ``(3,)`` in the world frame, or ``None`` if unknown."""
        ...
