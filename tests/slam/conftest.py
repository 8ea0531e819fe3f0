"""Synthetic lidar worlds for the SLAM tests: line-segment rooms and a scripted drive."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest

from maslam.slam import pose2
from maslam.slam.scan import LaserScan


def raycast(segments: np.ndarray, pose: np.ndarray, angles: np.ndarray, max_range: float):
    """Exact ranges from ``pose`` along ``angles`` (sensor frame) to segments ``(S, 4)``."""
    a = angles + pose[2]
    d = np.column_stack([np.cos(a), np.sin(a)])  # (B, 2)
    p0 = segments[:, :2]
    e = segments[:, 2:] - p0  # (S, 2)
    w = p0 - pose[:2]  # (S, 2)
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (B, S)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / den
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / den
    ok = (np.abs(den) > 1e-12) & (t > 1e-6) & (u >= 0) & (u <= 1)
    t = np.where(ok, t, np.inf).min(axis=1)
    return np.where(t <= max_range, t, np.inf).astype(np.float32)


def box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]


def office_segments() -> np.ndarray:
    """A 12 m x 8 m room with an inner block and a few pillars (not self-similar)."""
    segs = box(-2, -2, 10, 6)
    segs += box(2.5, 1.0, 5.5, 3.0)
    segs += box(-1.2, 4.5, -0.6, 5.1)
    segs += box(8.0, -1.4, 8.6, -0.9)
    segs += [[7.0, 4.2, 9.0, 5.5], [0.5, -2.0, 0.5, -1.0]]
    return np.asarray(segs, dtype=np.float64)


@dataclass
class Drive:
    times_ns: np.ndarray
    truth: np.ndarray  # (N, 3)
    odom: np.ndarray  # (N, 3) noisy, drifting
    scans: list[LaserScan]


def loop_poses(n_laps: float = 1.0, step_m: float = 0.1) -> np.ndarray:
    """A rounded-rectangle loop around the inner block, sampled every ``step_m``."""
    way = np.array([[0.5, 0.0], [7.5, 0.0], [7.5, 4.3], [0.5, 4.3], [0.5, 0.0]])
    pts = []
    for a, b in itertools.pairwise(way):
        n = max(int(np.hypot(*(b - a)) / step_m), 1)
        for k in range(n):
            pts.append(a + (b - a) * k / n)
    pts = np.asarray(pts)
    total = int(len(pts) * n_laps)
    pts = np.vstack([pts] * (math.ceil(n_laps) + 1))[:total]
    yaw = np.arctan2(np.diff(pts[:, 1], append=pts[0, 1]), np.diff(pts[:, 0], append=pts[0, 0]))
    # smooth the corners so the heading changes over a few scans
    yaw = np.unwrap(yaw)
    k = np.ones(5) / 5
    yaw = np.convolve(np.pad(yaw, 2, mode="edge"), k, mode="valid")
    return np.column_stack([pts, pose2.wrap_angle(yaw)])


def make_drive(
    segments: np.ndarray,
    truth: np.ndarray,
    *,
    seed: int = 0,
    n_beams: int = 360,
    fov: float = 2 * math.pi,
    max_range: float = 8.0,
    range_noise: float = 0.01,
    odom_noise: tuple[float, float] = (0.02, 0.01),
    dt_s: float = 0.1,
) -> Drive:
    rng = np.random.default_rng(seed)
    if fov >= 2 * math.pi - 1e-9:
        inc = 2 * math.pi / n_beams
        amin = -math.pi
    else:
        inc = fov / (n_beams - 1)
        amin = -fov / 2
    angles = amin + np.arange(n_beams) * inc
    times = (1_000_000_000 + np.arange(len(truth)) * int(dt_s * 1e9)).astype(np.int64)
    scans = []
    odom = [truth[0].copy()]
    for i, p in enumerate(truth):
        r = raycast(segments, p, angles, max_range)
        r = r + rng.normal(0, range_noise, r.shape).astype(np.float32)
        scans.append(LaserScan(r, amin, inc, 0.05, max_range, int(times[i])))
        if i:
            d = pose2.between(truth[i - 1], p)
            d = (
                d
                + rng.normal(0, 1, 3)
                * np.array(
                    [
                        odom_noise[0] * abs(d[0]) + 1e-3,
                        odom_noise[0] * abs(d[0]) + 1e-3,
                        odom_noise[1] * abs(d[0]) + odom_noise[1] * abs(d[2]) + 1e-3,
                    ]
                )
                + np.array([0.0, 0.0, 0.004 * abs(d[0]) / 0.1])
            )  # systematic yaw drift
            odom.append(pose2.compose(odom[-1], d))
    return Drive(times, truth, np.asarray(odom), scans)


@pytest.fixture(scope="session")
def office() -> np.ndarray:
    return office_segments()


@pytest.fixture(scope="session")
def loop_drive(office: np.ndarray) -> Drive:
    """1.2 laps of the office at 0.1 m per scan, 360 beams, drifting odometry."""
    return make_drive(office, loop_poses(1.2))


@pytest.fixture(scope="session")
def raycast_fn():
    """The exact segment ray caster, ``(segments, pose, angles, max_range) -> ranges``."""
    return raycast


@pytest.fixture(scope="session")
def drive_fn():
    """``(segments, truth_poses, **kw) -> Drive``: scans and drifting odometry along a path."""
    return make_drive


@pytest.fixture(scope="session")
def loop_poses_fn():
    return loop_poses
