"""Configuration of the SLAM module, and the strict base model all module configs share."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class StrictModel(BaseModel):
    """Base of every config model: unknown fields are errors, assignments are validated."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


class SlamConfig(StrictModel):
    """SLAM front-end, back-end and mapping parameters (metres, radians, seconds)."""

    map_resolution_m: float = Field(0.1, gt=0, description="occupancy grid cell size (m)")
    keyframe_distance_m: float = Field(0.2, gt=0, description="new keyframe after this travel")
    keyframe_angle_rad: float = Field(0.2, gt=0, description="new keyframe after this turn")
    keyframe_odometry_factor: float | None = Field(
        2.0,
        ge=1,
        description="with odometry, also a new keyframe when the odometry has moved this "
        "many times a keyframe threshold since the last one while the estimate has not (a "
        "scan match stuck on the last keyframe then moves on). null: off",
    )
    max_range_m: float = Field(8.0, gt=0, description="beams beyond this are not mapped")
    loop_closure: bool = Field(True, description="search for and add loop closures")
    robust_kernel: str = Field("cauchy", description="loop-closure kernel: cauchy or huber")
    match_range_m: float = Field(30.0, gt=0, description="beams beyond this are not matched (m)")
    local_map_keyframes: int = Field(
        10, ge=1, description="recent keyframes that form the scan-matching target"
    )
    local_map_travel_m: float | None = Field(
        None,
        gt=0,
        description="the scan-matching target also takes every older keyframe within this "
        "much travel (m) of the newest, up to local_map_max_keyframes (a failed match is "
        "then retried against the newest local_map_keyframes); null: only those (default; "
        "docs/slam.md, 'A wider scan-matching window')",
    )
    local_map_max_keyframes: int = Field(
        60, ge=1, description="most keyframes in the scan-matching target (travel window)"
    )
    loop_submap_half: int = Field(
        15, ge=0, description="keyframes each side of a loop candidate in its target submap"
    )
    loop_min_inlier_ratio: float = Field(
        0.6, gt=0, le=1, description="loop closure: share of scan points within 0.1 m"
    )
    loop_max_rmse_m: float = Field(
        0.03, gt=0, description="loop closure: max ICP RMSE (m), about 1.5x the lidar noise"
    )
    front_cap_sigmas: tuple[float, float, float] | None = Field(
        (0.003, 0.003, 0.0015),
        description="scan-to-map ICP: the scan term's information against the odometry "
        "prior is capped so its strongest direction has these std devs (m, m, rad), its "
        "shape kept; along a corridor the odometry then holds the estimate. null: uncapped",
    )
    loop_max_correction_m: float | None = Field(
        0.5,
        ge=0,
        description="loop closure: the largest correction (m) of the current estimate "
        "relative to a candidate keyframe, plus loop_max_correction_per_m per m of path "
        "between them; a parallel wall a room away can fit a scan too. null: no limit",
    )
    loop_max_correction_per_m: float = Field(
        0.02,
        ge=0,
        description="loop closure: the allowed correction grows by this (m per m of travel "
        "from the candidate keyframe to the current one): the front end's drift",
    )
    loop_confirm_above_m: float | None = Field(
        0.5,
        ge=0,
        description="loop closure: a closure that corrects the estimate by more than this "
        "(m) waits: a later closure of another keyframe to the same stretch of old path "
        "that agrees takes it into the graph; one that disagrees, or none within "
        "loop_confirm_keyframes, drops it. null: off",
    )
    loop_confirm_tolerance_m: float = Field(
        0.35, gt=0, description="loop confirmation: corrections agree within this (m)"
    )
    loop_confirm_tolerance_rad: float = Field(
        0.1, gt=0, description="loop confirmation: and within this heading (rad)"
    )
    loop_confirm_keyframes: int = Field(
        40,
        ge=1,
        description="loop confirmation: a waiting closure that no closure confirmed within "
        "this many keyframes is dropped",
    )
    loop_confirm_region_m: float = Field(
        10.0,
        gt=0,
        description="loop confirmation: closures whose candidates lie within this travel (m) "
        "of each other on the old path speak for the same place",
    )
    loop_free_space_max: float | None = Field(
        0.08,
        gt=0,
        le=1,
        description="loop closure: rejected when more than this share of the scan's points, "
        "laid at the fitted pose, lie where the beams of three of the submap's scans passed "
        "(a wrong copy of a repetitive place fits walls but not free space; "
        "maslam.slam.freespace). null: off",
    )
    loop_every_keyframes: int = Field(
        2, ge=1, description="search loop closures at every k-th keyframe only"
    )
    loop_cooldown_keyframes: int = Field(
        2, ge=0, description="no new loop search until this many keyframes after a closure"
    )
    estimate_full_every: int = Field(
        10,
        ge=1,
        description="the front end reads every pose back from iSAM2 every k-th keyframe, "
        "the newest ones only in between (1: every time). Outputs (map, trajectory) always "
        "read every pose, without changing the run",
    )
    min_update_distance_m: float = Field(
        0.2,
        ge=0,
        description="with odometry, scans that moved less than this since the last matched "
        "scan (and turned less than min_update_angle_rad) are placed by odometry, not matched",
    )
    min_update_angle_rad: float = Field(
        0.2, ge=0, description="see min_update_distance_m (rad); 0 and 0: match every scan"
    )
