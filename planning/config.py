"""Parameters of the global planner, trajectory smoother and path follower."""

from __future__ import annotations

from pydantic import Field

from maslam.slam.config import StrictModel


class PlanningConfig(StrictModel):
    planner: str = Field("rrtconnect", description="rrtconnect, prmstar, bitstar, rrtstar, grid")
    time_budget_s: float = Field(0.05, gt=0, description="OMPL solve time budget")
    robot_radius_m: float = Field(0.25, gt=0, description="footprint radius used for inflation")
    inflation_margin_m: float = Field(0.05, ge=0, description="extra clearance beyond radius")
    unknown_traversable: bool = Field(False, description="plan through unknown cells")
    v_max: float = Field(0.45, gt=0, description="max linear speed (m/s)")
    a_max: float = Field(0.5, gt=0, description="max linear acceleration (m/s^2)")
    j_max: float = Field(2.0, gt=0, description="max linear jerk (m/s^3)")
    w_max: float = Field(1.5, gt=0, description="max angular speed (rad/s)")
    control_rate_hz: float = Field(10.0, gt=0, description="follower command rate")
    stuck_timeout_s: float = Field(5.0, gt=0, description="no progress for this long = stuck")
