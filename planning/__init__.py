"""maslam.planning: global paths on the inflated grid, smoothed velocity commands and
path following. Never imports torch, pybullet or stable-baselines3.

    cm = Costmap.from_grid(grid)                 # inflate once, reuse for many queries
    res = plan(cm, start_xy, goal_xy)            # PlanResult: ok, path (N, 2) m, reason
    traj = smooth(res.path, Limits(v_max=0.45))  # timed reference (ruckig segments)
    follower = Follower(traj)
    cmd = follower.step(pose, t_s, grid, scan_points_world)  # FollowerCommand(v, w, status)
"""

from maslam.planning.costmap import Costmap
from maslam.planning.errors import PlanningError
from maslam.planning.follower import STATUSES, Follower, FollowerCommand
from maslam.planning.grid_search import grid_shortest_path, polyline_length
from maslam.planning.planner import PLANNER_NAMES, REASONS, PlanResult, plan
from maslam.planning.trajectory import Limits, Trajectory, smooth

__all__ = [
    "PLANNER_NAMES",
    "REASONS",
    "STATUSES",
    "Costmap",
    "Follower",
    "FollowerCommand",
    "Limits",
    "PlanResult",
    "PlanningError",
    "Trajectory",
    "grid_shortest_path",
    "plan",
    "polyline_length",
    "smooth",
]
