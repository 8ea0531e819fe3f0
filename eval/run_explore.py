"""Wiring of one ``maslam explore`` run from the root config (world, robot, SLAM,
explorer, loop, outputs)."""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any

from maslam.eval.config import MaslamConfig
from maslam.eval.errors import EvalError

log = logging.getLogger(__name__)


class _Progress:
    """A live one-line progress display on a terminal, a log line a minute otherwise."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self._last_log = -1e9

    def __call__(self, rec: Any) -> None:
        cov = rec.coverage.coverage[-1] if rec.coverage.coverage else 0.0
        t = rec.coverage.times_s[-1] if rec.coverage.times_s else 0.0
        line = (
            f"coverage {100 * cov:5.1f} % | robot time {t:7.1f} s | "
            f"path {rec.length_m:6.1f} m | decisions {rec.decisions}"
        )
        if self.tty:
            sys.stderr.write("\r" + line)
            sys.stderr.flush()
        elif t - self._last_log >= 60.0:
            self._last_log = t
            log.info(line)

    def close(self) -> None:
        if self.tty:
            sys.stderr.write("\n")


def run_explore_command(
    cfg: MaslamConfig,
    *,
    world: str,
    method: str,
    seed: int,
    out: Path,
    mode: str,
    max_time_s: float | None,
    resolution: float | None = None,
    gif: bool = False,
    live_progress: bool = True,
) -> dict[str, Any]:
    """Run one exploration as ``maslam explore`` does and write its outputs to ``out``;
    returns the metrics dict (``metrics.json``). ``max_time_s``: robot-time limit (s;
    None: ``eval.max_time_s``). ``live_progress``: show the coverage / robot time line
    while it runs (off for benchmark workers, whose parent reports finished runs)."""
    from maslam.decision.explorer import explorer_accepts, make_explorer
    from maslam.eval.explore import ExplorationRun, summarise, write_outputs
    from maslam.eval.rundir import prepare_run_dir
    from maslam.planning import Limits
    from maslam.sim.robot import robot_from_config
    from maslam.sim.worlds import load_world
    from maslam.slam.replay import pipeline_from_config

    if mode not in ("physics", "fast"):
        raise EvalError(f"unknown mode {mode!r}; valid modes: physics, fast")
    w = load_world(world, resolution=resolution, robot_radius_m=cfg.sim.robot_radius_m)
    if cfg.planning.robot_radius_m < cfg.sim.robot_radius_m:
        log.warning(
            "planning.robot_radius_m %.3f m < sim.robot_radius_m %.3f m: paths may touch walls",
            cfg.planning.robot_radius_m,
            cfg.sim.robot_radius_m,
        )
    # Explorers judge reachability with the bare footprint; the planner adds the margin.
    kwargs: dict[str, Any] = {"robot_radius_m": cfg.planning.robot_radius_m}
    if method == "ma-slam":
        kwargs.update(
            weights=cfg.decision.weights,
            explorable_area_m2=w.explorable_area_m2,
            aou=cfg.decision.aou,
            aou_refine_m=cfg.decision.aou_refine_m,
            boundary_repair_m=cfg.decision.boundary_repair_m,
            local_first_m=cfg.decision.local_first_m,
            local_first_min_view_m2=cfg.decision.local_first_min_view_m2,
            local_first_max_view_m2=cfg.decision.local_first_max_view_m2,
            local_first_detour_m=cfg.decision.local_first_detour_m,
            behind_first_m=cfg.decision.behind_first_m,
            behind_first_min_view_m2=cfg.decision.behind_first_min_view_m2,
            behind_first_max_m2=cfg.decision.behind_first_max_m2,
            behind_first_share=cfg.decision.behind_first_share,
            hidden_view=cfg.decision.hidden_view,
            stop_min_view_m2=cfg.decision.stop_min_view_m2,
            stop_view_per_m=cfg.decision.stop_view_per_m,
            endgame_nearest_view_m2=cfg.decision.endgame_nearest_view_m2,
        )
    elif explorer_accepts(method, "repair_m"):
        kwargs["repair_m"] = cfg.decision.boundary_repair_m
    if explorer_accepts(method, "branch_model") and cfg.decision.branch_model:
        kwargs.update(
            branch_model=cfg.decision.branch_model, branch_threshold=cfg.decision.branch_threshold
        )
    if explorer_accepts(method, "world"):
        # a privileged explorer (oracle): the truth, and the lidar it plans its views for
        kwargs.update(
            world=w,
            # the route is planned for the stop fraction (below 1: the last cells of a
            # world are never all seen)
            coverage=_planned_to(cfg),
            range_m=cfg.sim.lidar_range_m,
            fov_rad=cfg.sim.lidar_fov_rad,
        )
    if explorer_accepts(method, "structure"):
        # the structured map the explorer builds follows the config's structure section
        kwargs["structure"] = cfg.structure
    explorer = make_explorer(method, **kwargs)
    cfg = config_as_used(cfg, explorer)
    out = prepare_run_dir(out, cfg)
    explorer.reset(seed)
    # the sim section describes the robot (lidar, odometry noise, speed limits); the
    # command line's seed and mode win
    robot = robot_from_config(cfg.sim.model_copy(update={"seed": seed, "mode": mode}), w)
    slam = pipeline_from_config(cfg.slam)
    p = cfg.planning
    progress = _Progress() if live_progress else None
    leftover = None
    levels = [q for q in cfg.eval.leftover_at if q < _planned_to(cfg)]
    if len(levels) < len(cfg.eval.leftover_at):
        log.warning(
            "eval.leftover_at: levels at or above %.2f (the fraction the rest is planned "
            "to) are left out",
            _planned_to(cfg),
        )
    if levels:
        from maslam.eval.leftover import LeftoverProbe

        leftover = LeftoverProbe(
            w,
            levels,
            coverage=_planned_to(cfg),
            range_m=cfg.sim.lidar_range_m,
            fov_rad=cfg.sim.lidar_fov_rad,
            robot_radius_m=cfg.planning.robot_radius_m,
        )
    run = ExplorationRun(
        w,
        explorer,
        robot,
        slam,
        mode=mode,
        seed=seed,
        max_time_s=max_time_s or cfg.eval.max_time_s,
        stop_coverage=cfg.eval.stop_at_completeness,
        control_rate_hz=p.control_rate_hz,
        limits=Limits(v_max=p.v_max, a_max=p.a_max, j_max=p.j_max, w_max=p.w_max),
        plan_time_budget_s=p.time_budget_s,
        # fast mode (training, tests) keeps the deterministic grid search
        planner=p.planner if mode == "physics" else None,
        robot_radius_m=p.robot_radius_m,
        inflation_margin_m=max(p.inflation_margin_m, cfg.eval.explore_margin_m),
        fallback_margins_m=cfg.eval.explore_fallback_margins_m,
        goal_snap_m=p.goal_snap_m,
        squeeze_m=cfg.eval.explore_squeeze_m,
        trapped_fraction=cfg.eval.explore_trapped_fraction,
        squeeze_frontier_m=cfg.eval.explore_squeeze_frontier_m,
        tight_speed_mps=cfg.eval.explore_tight_speed_mps,
        tight_lookahead_m=cfg.eval.explore_tight_lookahead_m,
        push_spacing_m=cfg.eval.explore_push_spacing_m,
        body_radius_m=cfg.sim.robot_radius_m,
        body_check_m=cfg.eval.explore_body_check_m,
        make_room_after=cfg.eval.explore_make_room_after,
        retire_view_fraction=cfg.eval.explore_retire_view_fraction,
        retire_view_min_m2=cfg.eval.explore_retire_view_min_m2,
        recheck_period_s=cfg.eval.explore_recheck_period_s,
        look_around_m2=cfg.decision.look_around_m2,
        lidar_fov_rad=cfg.sim.lidar_fov_rad,
        lidar_range_m=cfg.sim.lidar_range_m,
        frame_every_s=10.0 if gif else None,
        progress=progress,
        structure=cfg.structure,
        leftover=leftover,
        record_inputs=bool(cfg.eval.record),
    )
    try:
        record = run.run()
    finally:
        if progress is not None:
            progress.close()
        close = getattr(robot, "close", None)
        if close is not None:
            close()
    metrics = summarise(record, slam, w.start, tuple(cfg.eval.coverage_thresholds), world=w)
    aou = getattr(explorer, "aou", None)
    if aou is not None:  # the learned explorer: how often the AOU replaced the policy
        metrics.update(
            aou_calls=int(aou.calls),
            aou_fired=int(aou.fired),
            aou_by_reason=dict(aou.by_reason),
            direct_fallbacks=int(getattr(explorer, "fallbacks", 0)),
            aou_refined=int(getattr(explorer, "refined", 0)),
            branch_firsts=int(getattr(explorer, "branch_firsts", 0)),
            view_stops=int(getattr(explorer, "view_stops", 0)),
            nearest_firsts=int(getattr(explorer, "nearest_firsts", 0)),
            local_firsts=int(getattr(explorer, "local_firsts", 0)),
            behind_firsts=int(getattr(explorer, "behind_firsts", 0)),
        )
    if record.inputs is not None:
        metrics["recording"] = write_recording(out, record, cfg.eval.record)
    write_outputs(out, record, slam, w, metrics)
    return metrics


def write_recording(out: Path, record: Any, fmt: str) -> dict[str, Any]:
    """Write the run's SLAM inputs (``record.inputs``) as a bag in the run folder
    ``out``: ``recording.bag`` (ros1) or the folder ``recording`` (ros2-mcap,
    ros2-sqlite3), LaserScan on /scan, the wheel odometry on /odom and /tf. An earlier
    recording there is replaced. Returns what ``metrics.json`` says of it (its file
    name, relative to the run folder, the format and the message counts)."""
    import shutil

    from maslam.slam.writers import write_bag

    path = Path(out) / ("recording.bag" if fmt == "ros1" else "recording")
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    counts = write_bag(path, record.inputs, fmt)
    log.info("recording: %d scans -> %s", counts["scans"], path)
    return {"file": path.name, "format": fmt, "scans": counts["scans"], "odom": counts["odom"]}


def _planned_to(cfg: MaslamConfig) -> float:
    """The fraction privileged routes are planned to (the oracle's, the leftover's): the
    stop fraction, or 0.93; below 1, since the last cells of a world are never all seen."""
    return min(cfg.eval.stop_at_completeness or 0.93, 0.99)


def config_as_used(cfg: MaslamConfig, explorer: Any) -> MaslamConfig:
    """``cfg`` with the choices the explorer made itself, for the run directory: the
    ma-slam explorer builds L with its weights' structure parameters (those the config
    does not set explicitly), and acts in the frame and observation window its weights
    were trained with."""
    used = getattr(explorer, "structure", None)
    if isinstance(used, type(cfg.structure)) and used != cfg.structure:
        cfg = cfg.model_copy(update={"structure": used})
    fields = getattr(explorer, "decision_fields", None)
    if callable(fields):
        cfg = cfg.model_copy(update={"decision": cfg.decision.model_copy(update=fields())})
    return cfg
