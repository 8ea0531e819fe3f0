"""maslam.planning: global paths on the inflated grid, smoothed velocity commands and
path following. Never imports torch, pybullet or stable-baselines3."""

from maslam.planning.errors import PlanningError

__all__ = ["PlanningError"]
