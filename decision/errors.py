from maslam.slam.errors import MaslamError


class DecisionError(MaslamError):
    """Raised by explorers, the environment and training."""
