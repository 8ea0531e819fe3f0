"""``maslam eval relations|ate`` (trajectory metrics) and ``maslam bench slam``.

The benchmark drives the simulator, so it lives in ``maslam.eval`` (the only layer
that may import every other one). Heavy imports stay inside the commands.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated

import typer

log = logging.getLogger(__name__)

eval_app = typer.Typer(help="Trajectory accuracy metrics.", no_args_is_help=True)


@eval_app.command("relations")
def eval_relations(
    traj: Annotated[Path, typer.Argument(metavar="TRAJ", help="estimated trajectory (TUM)")],
    relations: Annotated[Path, typer.Argument(metavar="RELATIONS", help="t1 t2 dx dy dz r p y")],
    tol_ms: Annotated[float, typer.Option(help="time matching tolerance (ms)")] = 1.0,
) -> None:
    """Kümmerle et al. relation errors: n, trans_mean_m, trans_std_m, rot_mean_deg, rot_std_deg."""
    import json

    from maslam.eval.trajectory_metrics import (
        load_trajectory,
        read_relations,
        relation_errors,
        relation_summary,
    )

    t, p = load_trajectory(traj)
    trans, rot = relation_errors(t, p, read_relations(relations), tol_ns=int(tol_ms * 1e6))
    typer.echo(json.dumps(relation_summary(trans, rot)))


@eval_app.command("ate")
def eval_ate(
    est: Annotated[Path, typer.Argument(metavar="EST", help="estimated trajectory (TUM/JSON)")],
    ref: Annotated[Path, typer.Argument(metavar="REF", help="reference trajectory (TUM/JSON)")],
    tol_ms: Annotated[float, typer.Option(help="time matching tolerance (ms)")] = 1.0,
    align: Annotated[
        bool,
        typer.Option(
            help="fit EST to REF by an SE(2) transform first; --no-align compares them "
            "as given (both must be in one frame)"
        ),
    ] = True,
) -> None:
    """ATE on matched timestamps: n, rmse_m, mean_m, max_m, yaw_rmse_rad, yaw_max_rad."""
    import json

    from maslam.eval.trajectory_metrics import ate, load_trajectory

    te, pe = load_trajectory(est)
    tr, pr = load_trajectory(ref)
    typer.echo(json.dumps(ate(te, pe, tr, pr, tol_ns=int(tol_ms * 1e6), align=align)))


# ---------------------------------------------------------------------- the drive
def route_through(world, goals_xy, *, min_clearance_m: float = 0.45):
    """A collision-free route ``(N, 2)`` (m) from the world's start through ``goals_xy``.

    Shortest paths on the 8-connected grid of cells with at least ``min_clearance_m``
    clearance, with a cost that keeps to the middle of corridors (scipy Dijkstra);
    thinned to a waypoint every ~0.3 m.
    """
    import numpy as np
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    from maslam.eval.errors import EvalError

    g = world.grid
    clr = world.clearance_m
    ok = clr >= min_clearance_m
    h, w = ok.shape
    idx = -np.ones((h, w), dtype=np.int64)
    idx[ok] = np.arange(int(ok.sum()))
    cost_cell = 1.0 + 4.0 * np.clip(1.0 - clr, 0.0, None)
    rows, cols, vals = [], [], []
    for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):
        j0, j1 = max(0, -dj), h - max(0, dj)
        i0, i1 = max(0, -di), w - max(0, di)
        src = idx[j0:j1, i0:i1]
        dst = idx[j0 + dj : j1 + dj, i0 + di : i1 + di]
        m = (src >= 0) & (dst >= 0)
        step = np.hypot(di, dj) * g.resolution
        cs = cost_cell[j0:j1, i0:i1][m]
        cd = cost_cell[j0 + dj : j1 + dj, i0 + di : i1 + di][m]
        rows.append(src[m])
        cols.append(dst[m])
        vals.append(step * 0.5 * (cs + cd))
    n = int(ok.sum())
    graph = coo_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    ).tocsr()
    cells = np.argwhere(ok)  # (n, 2) as (j, i)
    centres = g.cell_to_world(cells[:, ::-1])

    start = int(np.argmin(np.hypot(*(centres - world.start[:2]).T)))
    dist0 = dijkstra(graph, directed=False, indices=start)
    reach = np.isfinite(dist0)
    if reach.sum() < 2:
        raise EvalError(f"{world.name}: no free space around the start pose")

    def nearest(xy):
        d = np.hypot(*(centres - xy).T)
        d[~reach] = np.inf
        return int(np.argmin(d))

    route = [start]
    for goal in goals_xy:
        target = nearest(np.asarray(goal, dtype=float))
        _, pred = dijkstra(graph, directed=False, indices=route[-1], return_predecessors=True)
        if pred[target] < 0 and target != route[-1]:
            raise EvalError(f"no free route to {goal} in {world.name}")
        seg = [target]
        while seg[-1] != route[-1]:
            seg.append(int(pred[seg[-1]]))
        route.extend(seg[::-1][1:])
    pts = centres[np.asarray(route)]
    keep = [0]
    acc = 0.0
    for k in range(1, len(pts)):
        acc += float(np.hypot(*(pts[k] - pts[k - 1])))
        if acc >= 0.3 or k == len(pts) - 1:
            keep.append(k)
            acc = 0.0
    return pts[keep]


def drive_route(
    robot,
    route,
    *,
    speed: float = 0.4,
    dt_s: float = 0.1,
    lookahead: float = 0.35,
    stuck_s: float = 20.0,
):
    """Pure-pursuit drive along ``route`` on the ground-truth pose; yields per scan
    ``(scan, odometry_pose, ground_truth_pose)``. Turns in place when far off heading;
    stops early when no waypoint is passed for ``stuck_s`` robot seconds."""
    import math

    import numpy as np

    k = 0
    last_progress = 0.0
    t = 0.0
    while True:
        p = robot.ground_truth_pose()
        while k < len(route) - 1 and np.hypot(*(route[k] - p[:2])) < lookahead:
            k += 1
            last_progress = t
        d = route[k] - p[:2]
        if k == len(route) - 1 and np.hypot(*d) < 0.15:
            break
        if t - last_progress > stuck_s:
            log.warning("drive stopped: no progress for %.0f s at waypoint %d", stuck_s, k)
            break
        t += dt_s
        err = math.atan2(d[1], d[0]) - p[2]
        err = (err + math.pi) % (2 * math.pi) - math.pi
        if abs(err) > math.radians(35):
            robot.apply_command(0.0, 1.2 * math.copysign(1.0, err))
        else:
            robot.apply_command(speed * max(0.2, math.cos(err)), 2.0 * err)
        for scan in robot.advance(dt_s):
            yield scan, robot.odometry_pose(), robot.ground_truth_pose()


def run_bench_slam(
    *,
    world_name: str = "env2",
    mode: str = "physics",
    seed: int = 0,
    goals: list[tuple[float, float]] | None = None,
    max_route_m: float | None = None,
    posegraphs: bool = True,
    slam_kwargs: dict | None = None,
) -> dict:
    """The SLAM benchmark; returns a dict whose ``summary`` is the JSON line."""
    import os
    import time

    import numpy as np

    from maslam.eval.trajectory_metrics import ate
    from maslam.sim.robot import make_robot
    from maslam.sim.worlds import load_world
    from maslam.slam.datasets import shared_data_dir
    from maslam.slam.pipeline import SlamPipeline

    world = load_world(world_name)
    if goals is None:
        g = world.grid
        x0, y0 = g.origin[0], g.origin[1]
        wx, wy = g.width * g.resolution, g.height * g.resolution
        # out through the building and back by another way: loops and revisits
        goals = [
            (x0 + 0.85 * wx, y0 + 0.75 * wy),
            (x0 + 0.6 * wx, y0 + 0.2 * wy),
            tuple(world.start[:2]),
        ]
    route = route_through(world, goals)
    if max_route_m is not None:  # out along the first max_route_m and back the same way
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(route, axis=0).T))])
        out_leg = route[cum <= max_route_m]
        route = np.vstack([out_leg, out_leg[::-1][1:]])
    robot = make_robot(world, mode, seed=seed)
    slam = SlamPipeline(**(slam_kwargs or {}))
    times, est, gt, odo, upd = [], [], [], [], []
    t_start = time.perf_counter()
    for scan, odom, truth in drive_route(robot, route):
        t0 = time.perf_counter()
        pose = slam.process(scan, odom)
        upd.append((time.perf_counter() - t0) * 1e3)
        slam.grid()  # the exploration loop asks for the map at every decision
        times.append(scan.stamp_ns)
        est.append(pose)
        gt.append(truth)
        odo.append(odom)
    wall = time.perf_counter() - t_start
    if hasattr(robot, "close"):
        robot.close()
    t = np.asarray(times, dtype=np.int64)
    gt_a = np.asarray(gt)
    tt, tp = slam.trajectory()
    e_slam = ate(tt, tp, t, gt_a)
    e_online = ate(t, np.asarray(est), t, gt_a)
    e_odo = ate(t, np.asarray(odo), t, gt_a)
    out: dict = {
        "world": world.name,
        "mode": mode,
        "route_length_m": round(float(np.hypot(*np.diff(route, axis=0).T).sum()), 2),
        "scans": len(times),
        "robot_time_s": round((t[-1] - t[0]) * 1e-9, 2) if len(t) else 0.0,
        "wall_s": round(wall, 2),
        "collisions": int(getattr(robot, "collisions", 0)),
        "slam_stats": {
            k: (round(v, 2) if isinstance(v, float) else v) for k, v in slam.stats.items()
        },
        "ate_online_rmse_m": round(e_online["rmse_m"], 4),
        "ate_max_m": round(e_slam["max_m"], 4),
    }
    summary = {
        "sim_ate_rmse_m": round(e_slam["rmse_m"], 4),
        "sim_odometry_ate_rmse_m": round(e_odo["rmse_m"], 4),
        "sim_improvement_x": round(e_odo["rmse_m"] / max(e_slam["rmse_m"], 1e-9), 1),
        "scan_update_ms_median": round(float(np.median(upd)), 3),
        "scan_update_ms_p95": round(float(np.percentile(upd, 95)), 3),
        "intel_g2o_optimize_s": None,
        "m3500_g2o_optimize_s": None,
    }
    data = shared_data_dir()
    if posegraphs and data is not None:
        from maslam.slam.backend import optimize_g2o

        for key, name in (
            ("intel_g2o_optimize_s", "input_INTEL_g2o.g2o"),
            ("m3500_g2o_optimize_s", "input_M3500_g2o.g2o"),
        ):
            f = data / "posegraphs" / name
            if f.is_file():
                t0 = time.perf_counter()
                _, e0, e1 = optimize_g2o(f)
                summary[key] = round(time.perf_counter() - t0, 3)
                out[key.replace("_optimize_s", "_error")] = [round(e0, 3), round(e1, 3)]
    summary["cpu_load_1min"] = round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None
    summary["targets"] = {
        "sim_ate_rmse_m": "<= 0.10",
        "sim_improvement_x": ">= 5",
        "scan_update_ms_median": "<= 5",
    }
    out["summary"] = summary
    return out


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``maslam eval ...`` and ``maslam bench slam`` to the app."""
    app.add_typer(eval_app, name="eval")

    @bench_app.command("slam")
    def bench_slam(
        world: Annotated[str, typer.Option(help="built-in world")] = "env2",
        mode: Annotated[str, typer.Option(help="physics or fast")] = "physics",
        seed: Annotated[int, typer.Option(help="simulator seed")] = 0,
        posegraphs: Annotated[bool, typer.Option(help="also time the g2o graphs")] = True,
    ) -> None:
        """Scripted sim drive through SLAM (ATE vs odometry, per-scan time) + g2o timings."""
        import json

        res = run_bench_slam(world_name=world, mode=mode, seed=seed, posegraphs=posegraphs)
        summary = res.pop("summary")
        typer.echo(json.dumps(res))
        typer.echo(json.dumps(summary))
