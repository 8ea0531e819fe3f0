from maslam.slam.errors import MaslamError


class PlanningError(MaslamError):
    """Raised by the planner, the smoother and the follower."""
