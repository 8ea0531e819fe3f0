"""Helpers of the simulator tests: small analytic worlds and the noise-off settings."""

from __future__ import annotations

from maslam.sim.worlds import World, world_from_dict

NOISE_OFF = {
    "lidar_noise_sigma_m": 0.0,
    "odom_trans_drift": 0.0,
    "odom_rot_per_m_rad": 0.0,
    "odom_rot_drift": 0.0,
}


def box_world(w: float = 6.0, h: float = 4.0, start=(2.05, 1.55, 0.3)) -> World:
    """A closed w x h room (wall centre lines on the rectangle, 0.2 m thick)."""
    doc = {
        "name": "box",
        "walls": [[0, 0, w, 0], [w, 0, w, h], [w, h, 0, h], [0, h, 0, 0]],
        "start": list(start),
    }
    return world_from_dict(doc, where="box.yaml")
