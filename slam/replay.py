"""Offline replay of a recorded log through :class:`SlamPipeline`, and its output folder.

``replay_log(log, out)`` writes ``map.pgm``, ``map.yaml``, ``map.png``,
``trajectory.tum``, ``graph.g2o`` and ``summary.json`` (scan/keyframe/loop counts,
log duration, wall time, realtime factor, and the counts of input that was skipped
or repaired), and ``figure.png`` on request. 3D point clouds go through kiss-icp
odometry, and a horizontal slice of each cloud becomes the 2D scan.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.slam.pipeline import SlamPipeline
from maslam.slam.readers import LogFrame, open_log
from maslam.slam.scan import LaserScan
from maslam.slam.writers import write_map, write_summary, write_tum

log = logging.getLogger(__name__)


def cloud_to_scan(
    points: NDArray[np.float64],
    stamp_ns: int,
    *,
    z_band_m: float = 0.25,
    n_beams: int = 720,
    range_max_m: float = 30.0,
) -> LaserScan:
    """A 360 degree 2D scan from the points of a 3D cloud within ``|z| <= z_band_m``.

    Each beam keeps the nearest point in its angular bin; empty bins are ``inf``.
    """
    p = points[np.abs(points[:, 2]) <= z_band_m]
    inc = 2 * math.pi / n_beams
    r = np.full(n_beams, np.inf, dtype=np.float32)
    if len(p):
        rng = np.hypot(p[:, 0], p[:, 1])
        b = np.floor((np.arctan2(p[:, 1], p[:, 0]) + math.pi) / inc).astype(np.int64) % n_beams
        np.minimum.at(r, b, rng.astype(np.float32))
    return LaserScan(r, -math.pi + inc / 2, inc, 0.05, range_max_m, stamp_ns)


def pipeline_from_config(cfg: Any | None = None, **overrides: Any) -> SlamPipeline:
    """A :class:`SlamPipeline` with the :class:`~maslam.slam.config.SlamConfig` values."""
    from maslam.slam.config import SlamConfig

    c = cfg if cfg is not None else SlamConfig()
    kw: dict[str, Any] = {
        "map_resolution_m": c.map_resolution_m,
        "keyframe_distance_m": c.keyframe_distance_m,
        "keyframe_angle_rad": c.keyframe_angle_rad,
        "keyframe_odometry_factor": c.keyframe_odometry_factor,
        "max_range_m": c.max_range_m,
        "loop_closure": c.loop_closure,
        "robust_kernel": c.robust_kernel,
        "match_range_m": c.match_range_m,
        "local_map_keyframes": c.local_map_keyframes,
        "local_map_travel_m": c.local_map_travel_m,
        "local_map_max_keyframes": c.local_map_max_keyframes,
        "loop_submap_half": c.loop_submap_half,
        "loop_min_inlier_ratio": c.loop_min_inlier_ratio,
        "loop_max_rmse_m": c.loop_max_rmse_m,
        "loop_every_keyframes": c.loop_every_keyframes,
        "loop_max_correction_m": c.loop_max_correction_m,
        "loop_max_correction_per_m": c.loop_max_correction_per_m,
        "loop_confirm_above_m": c.loop_confirm_above_m,
        "loop_confirm_tolerance_m": c.loop_confirm_tolerance_m,
        "loop_confirm_tolerance_rad": c.loop_confirm_tolerance_rad,
        "loop_free_space_max": c.loop_free_space_max,
        "loop_confirm_keyframes": c.loop_confirm_keyframes,
        "loop_confirm_region_m": c.loop_confirm_region_m,
        "front_cap_sigmas": c.front_cap_sigmas,
        "loop_cooldown_keyframes": c.loop_cooldown_keyframes,
        "estimate_full_every": c.estimate_full_every,
        "min_update_distance_m": c.min_update_distance_m,
        "min_update_angle_rad": c.min_update_angle_rad,
    }
    kw.update(overrides)
    return SlamPipeline(**kw)


def replay_log(
    log_path: str | Path,
    out: str | Path,
    *,
    scan_topic: str | None = None,
    odom_topic: str | None = None,
    use_odometry: bool = True,
    pipeline: SlamPipeline | None = None,
    progress: Callable[[int], None] | None = None,
    figure: bool = False,
    on_scan: Callable[[SlamPipeline, NDArray[np.float64]], None] | None = None,
) -> dict[str, Any]:
    """Run a log through SLAM and write the output folder; returns the summary dict.

    ``on_scan(pipeline, pose)`` is called after every processed scan with the pose it
    returned (map frame): a hook for shadow-mode decisions on a recorded log.
    """
    reader = open_log(log_path, scan_topic=scan_topic, odom_topic=odom_topic)
    slam = pipeline if pipeline is not None else pipeline_from_config()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kiss = None
    first_ns: int | None = None
    last_ns: int | None = None
    odom_used = 0
    t0 = time.perf_counter()
    frame: LogFrame
    for n, frame in enumerate(reader, start=1):
        scan = frame.scan
        odom = frame.odom if use_odometry else None
        if frame.cloud is not None:
            if kiss is None:
                from maslam.slam.registration import KissIcp3D

                kiss = KissIcp3D()
            odom = kiss.register(frame.cloud)
            scan = cloud_to_scan(frame.cloud, frame.stamp_ns)
        if scan is None:
            continue
        pose = slam.process(scan, odom)
        if on_scan is not None:
            on_scan(slam, pose)
        odom_used += odom is not None
        t = scan.stamp_ns
        first_ns = t if first_ns is None else min(first_ns, t)
        last_ns = t if last_ns is None else max(last_ns, t)
        if progress is not None:
            progress(n)
    if slam.stats["scans"] == 0:
        from maslam.slam.readers import LogReadError

        raise LogReadError(f"{log_path}: no scans in the log")
    grid = slam.grid()
    wall = time.perf_counter() - t0
    times, poses = slam.trajectory()
    write_map(out, grid)
    write_tum(out / "trajectory.tum", times, poses)
    slam.write_graph(out / "graph.g2o")
    duration = (last_ns - first_ns) * 1e-9 if first_ns is not None else 0.0
    st = slam.stats
    steps = np.diff(poses[:, :2], axis=0)
    dts = np.diff(times) * 1e-9
    speeds = np.hypot(steps[:, 0], steps[:, 1]) / np.maximum(dts, 1e-9)
    max_step_speed = float(speeds.max()) if len(speeds) else 0.0
    summary: dict[str, Any] = {
        "log": str(log_path),
        "scans": int(st["scans"]),
        "keyframes": int(st["keyframes"]),
        "loop_closures_accepted": int(st["loop_closures_accepted"]),
        "loop_closures_rejected": int(st["loop_closures_rejected"]),
        "loop_closures_ambiguous": int(st["loop_closures_ambiguous"]),
        "loop_closures_inconsistent": int(st["loop_closures_inconsistent"]),
        "loop_closures_implausible": int(st["loop_closures_implausible"]),
        "loop_closures_free_space": int(st["loop_closures_free_space"]),
        "loop_closures_pending": int(st["loop_closures_pending"]),
        "loop_closures_confirmed": int(st["loop_closures_confirmed"]),
        "loop_closures_unconfirmed": int(st["loop_closures_unconfirmed"]),
        "loop_closures_dropped": int(st["loop_closures_dropped"]),
        "log_duration_s": round(duration, 6),
        "wall_s": round(wall, 4),
        "realtime_factor": round(duration / wall, 2) if wall > 0 else None,
        "mode": "odometry" if odom_used else "scan-only",
        "skipped_scans_bad_timestamp": int(st["skipped_scans_bad_timestamp"]),
        "skipped_scans_few_points": int(st["skipped_scans_few_points"]),
        "registration_failures": int(st["registration_failures"]),
        "registration_retries": int(st["registration_retries"]),
        "keyframes_by_odometry": int(st["keyframes_by_odometry"]),
        "time_gaps": int(st["time_gaps"]),
        "invalid_beams": int(st["invalid_beams"]),
        "path_length_m": round(float(np.hypot(steps[:, 0], steps[:, 1]).sum()), 4),
        "max_speed_between_scans_mps": round(max_step_speed, 4),
        "scan_update_ms_mean": round(st["update_ms_total"] / max(st["scans"], 1), 4),
        "map_rebuilds": int(slam.mapper.rebuilds),
        "map_partial_updates": int(slam.mapper.partial_updates),
        **{k: int(v) for k, v in reader.stats.items()},
    }
    if figure:
        from maslam.slam.plots import plot_map_and_trajectory

        plot_map_and_trajectory(
            grid,
            poses,
            out / "figure.png",
            title=(
                f"{Path(log_path).name}: {summary['scans']} scans, {summary['keyframes']} "
                f"keyframes, {summary['loop_closures_accepted']} loop closures "
                f"({summary['mode']})"
            ),
            keyframes=slam.keyframe_poses(),
            loop_edges=slam.loop_edges,
        )
    write_summary(out / "summary.json", summary)
    log.info(
        "replayed %d scans (%d keyframes, %d loop closures) in %.2f s: %.1fx real time",
        summary["scans"],
        summary["keyframes"],
        summary["loop_closures_accepted"],
        wall,
        summary["realtime_factor"] or 0.0,
    )
    return summary
