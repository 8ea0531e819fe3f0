"""maslam.decision: explorers (frontier, MA-SLAM PPO + AOU), the gymnasium environment
and training."""

from maslam.decision.errors import DecisionError

__all__ = ["DecisionError"]
