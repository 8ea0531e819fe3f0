"""Simulator parameters: robot, lidar and odometry noise (realistic defaults)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field

from maslam.slam.config import StrictModel


class SimConfig(StrictModel):
    """Simulator settings; lengths m, angles rad, rates Hz; drifts are fractions."""

    mode: str = Field("physics", description="physics (pybullet) or fast (kinematic)")
    lidar_fov_rad: float = Field(math.pi, gt=0, description="lidar field of view")
    lidar_range_m: float = Field(8.0, gt=0, description="lidar maximum range")
    lidar_beams: int = Field(360, ge=2, description="beams per scan")
    lidar_rate_hz: float = Field(10.0, gt=0, description="scan rate in physics mode")
    lidar_noise_sigma_m: float = Field(0.02, ge=0, description="Gaussian range noise")
    odom_trans_drift: float = Field(0.02, ge=0, description="translational drift, fraction")
    odom_rot_per_m_rad: float = Field(math.radians(1.0), ge=0, description="yaw drift per metre")
    odom_rot_drift: float = Field(0.02, ge=0, description="rotational drift, fraction")
    max_speed_mps: float = Field(0.45, gt=0, description="robot speed limit")
    seed: int = Field(0, description="seed of every random draw in the simulator")
    max_yaw_rate_rps: float = Field(1.5, gt=0, description="robot yaw-rate limit (rad/s)")
    robot_radius_m: float = Field(0.25, gt=0, description="footprint radius (m)")
    physics_hz: float = Field(50.0, gt=0, description="pybullet fixed step rate (Hz)")
    ray_threads: int = Field(
        0, ge=0, description="physics mode: pybullet lidar ray-cast threads (0 = all cores)"
    )
    lidar_backend: Literal["auto", "shapes", "pybullet"] = Field(
        "auto",
        description="physics mode lidar: shapes (exact numpy casting against the world's "
        "boxes and circles), pybullet (rayTestBatch), or auto (shapes for vector worlds)",
    )
    world: str = Field("env1", description="built-in world name or world / floor-plan file")
    fast_scan_every_m: float = Field(0.25, gt=0, description="fast mode: scan spacing (m)")
    fast_scan_every_rad: float = Field(
        math.radians(30.0), gt=0, description="fast mode: scan spacing when turning (rad)"
    )
