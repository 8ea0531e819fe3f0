"""maslam.sim: the pybullet UGV with a 2D lidar, worlds, and a fast kinematic mode."""

from maslam.sim.errors import SimError, WorldError

__all__ = ["SimError", "WorldError"]
