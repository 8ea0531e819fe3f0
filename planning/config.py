"""Parameters of the global planner, trajectory smoother and path follower.

Units: metres, seconds, radians; speeds m/s, accelerations m/s^2, jerks m/s^3.
"""

from __future__ import annotations

from pydantic import Field

from maslam.slam.config import StrictModel


class PlanningConfig(StrictModel):
    # ------------------------------------------------------------- global planner
    planner: str = Field(
        "grid",
        description="the exploration loop's planner in physics mode: grid (the string-pulled "
        "Dijkstra search: shortest, deterministic; default since session 23), rrtconnect, "
        "prmstar, bitstar, rrtstar (OMPL; plan() itself defaults to rrtconnect)",
    )
    time_budget_s: float = Field(0.05, gt=0, description="OMPL solve time budget")
    robot_radius_m: float = Field(0.25, gt=0, description="footprint radius used for inflation")
    inflation_margin_m: float = Field(
        0.05, ge=0, description="extra clearance beyond the radius (m)"
    )
    unknown_traversable: bool = Field(False, description="plan through unknown cells")
    comfort_clearance_m: float = Field(
        0.1,
        ge=0,
        description="extra clearance (beyond radius + margin) that path corners are pushed "
        "towards where the free space allows it (m); 0 disables the push",
    )
    goal_snap_m: float = Field(
        0.5,
        ge=0,
        description="a known goal inside the inflation zone (beside a wall) moves to the "
        "nearest traversable cell the start can reach within this distance (m); 0 reports "
        "goal_blocked instead (used by the exploration loop)",
    )
    grid_fallback: bool = Field(
        True, description="use the grid search when OMPL finds no path within the budget"
    )
    seed: int = Field(0, description="seed of OMPL's random sampling")
    # ----------------------------------------------------------------- trajectory
    v_max: float = Field(0.45, gt=0, description="max linear speed (m/s)")
    a_max: float = Field(0.5, gt=0, description="max linear acceleration (m/s^2)")
    j_max: float = Field(2.0, gt=0, description="max linear jerk (m/s^3)")
    w_max: float = Field(1.5, gt=0, description="max angular speed (rad/s)")
    corner_radius_m: float = Field(
        0.25,
        gt=0,
        description="corner speed = w_max * corner_radius_m / turn angle (capped at v_max)",
    )
    # ------------------------------------------------------------------- follower
    control_rate_hz: float = Field(10.0, gt=0, description="follower command rate")
    stuck_timeout_s: float = Field(5.0, gt=0, description="no progress for this long = stuck")
    lookahead_m: float = Field(0.5, gt=0, description="pure-pursuit lookahead at full speed")
    goal_tolerance_m: float = Field(0.15, gt=0, description="arrived within this distance")
    blocked_check_m: float = Field(1.5, gt=0, description="path length checked for blockage")
    blocked_clearance_m: float = Field(
        0.2, gt=0, description="an obstacle this close to the path ahead blocks it (m)"
    )
    max_deviation_m: float = Field(1.0, gt=0, description="cross-track error that fails")
    max_recoveries: int = Field(3, ge=0, description="stuck recoveries before failing")
