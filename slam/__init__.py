"""maslam.slam: SLAM front-end/back-end, log readers and writers, and the shared value
types (:class:`Pose2` helpers, :class:`LaserScan`, :class:`OccupancyGrid`).

This package never imports torch, pybullet or stable-baselines3.
"""

from maslam.slam import pose2
from maslam.slam.errors import ConfigError, InputError, MapFileError, MaslamError, SlamError
from maslam.slam.grid import OccupancyGrid
from maslam.slam.pose2 import Pose2
from maslam.slam.scan import LaserScan

__all__ = [
    "ConfigError",
    "InputError",
    "LaserScan",
    "MapFileError",
    "MaslamError",
    "OccupancyGrid",
    "Pose2",
    "SlamError",
    "pose2",
]
