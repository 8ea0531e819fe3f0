"""``maslam bench planning``: the global planner against the grid search on env1..env4
(or on saved maps, e.g. the SLAM maps of exploration runs).

For each world: the ground-truth grid is inflated once (robot radius + margin), then
``--pairs`` random start/goal pairs (seeded; both in the start's traversable component,
at least ``--min-dist`` apart) are planned with the chosen OMPL planner and with the grid
search. Reported side by side, from one run: success rate over the pairs the grid search
solves, mean ratio of the path length to the grid-optimal length (the 8-connected
Dijkstra path), p95 / mean planning time, how often OMPL needed the grid fallback, and an
independent dense-sampling collision check of every returned path. One warm-up query per
planner and world builds the cached graph / OMPL set-up and is not timed. The last line
is one JSON object.
"""

from __future__ import annotations

import itertools
import json
from typing import Annotated

import typer


def run_bench(
    worlds: list[str],
    *,
    pairs: int = 100,
    seed: int = 0,
    planner: str = "rrtconnect",
    time_budget_s: float = 0.05,
    min_dist_m: float = 1.0,
) -> tuple[list[dict], dict]:
    """Run the benchmark; returns (per-world rows, summary)."""
    import numpy as np

    from maslam.eval.config import load_config
    from maslam.eval.errors import EvalError
    from maslam.planning import Costmap, grid_shortest_path, plan, polyline_length
    from maslam.sim.worlds import load_world
    from maslam.slam.grid import OccupancyGrid

    cfg = load_config().planning
    rows: list[dict] = []
    all_ok: list[bool] = []
    all_ratio: list[float] = []
    all_ms: list[float] = []
    all_gms: list[float] = []
    all_gratio: list[float] = []
    for wi, name in enumerate(worlds):
        from_file = name.endswith((".yaml", ".yml"))
        w = None if from_file else load_world(name)
        g = OccupancyGrid.load(name) if w is None else w.grid
        cm = Costmap.from_grid(
            g,
            robot_radius_m=cfg.robot_radius_m,
            margin_m=cfg.inflation_margin_m,
            unknown_traversable=cfg.unknown_traversable,
        )
        if w is None:  # a saved map (a SLAM run's map.yaml): its largest free component
            sizes = np.bincount(cm.labels.ravel())
            sizes[0] = 0
            if sizes.max(initial=0) == 0:
                raise EvalError(f"{name}: no traversable cell at this footprint")
            comp = cm.labels == int(np.argmax(sizes))
        else:
            s_ij = g.world_to_cell(w.start[None, :2])[0]
            if not cm.cells_traversable(s_ij[None])[0]:
                near = cm.nearest_traversable()
                s_ij = np.array([near[1, s_ij[1], s_ij[0]], near[0, s_ij[1], s_ij[0]]])
            comp = cm.labels == cm.labels[s_ij[1], s_ij[0]]
        jj, ii = np.nonzero(comp)
        rng = np.random.default_rng(seed + 1000 * wi)
        kw = {
            "time_budget_s": time_budget_s,
            "comfort_clearance_m": cfg.comfort_clearance_m,
            "seed": seed,
        }
        centres = g.cell_to_world(np.column_stack([ii, jj]))
        plan(cm, centres[0], centres[-1], planner=planner, **kw)  # warm-up (not timed)
        plan(cm, centres[0], centres[-1], planner="grid", **kw)
        ok, ratio, ms, gms, gratio, fallback, invalid = [], [], [], [], [], 0, 0
        solved = 0
        while solved < pairs:
            a, b = rng.integers(len(ii), size=2)
            pa, pb = centres[a], centres[b]
            if np.linalg.norm(pa - pb) < min_dist_m:
                continue
            cells = grid_shortest_path(cm, np.array([ii[a], jj[a]]), np.array([ii[b], jj[b]]))
            if cells is None:
                continue
            solved += 1
            ref = polyline_length(g.cell_to_world(cells))
            r = plan(cm, pa, pb, planner=planner, **kw)
            gr = plan(cm, pa, pb, planner="grid", **kw)
            ok.append(r.ok)
            ms.append(r.plan_ms)
            gms.append(gr.plan_ms)
            if r.ok:
                ratio.append(r.length_m / ref)
                fallback += r.planner == "grid"
                invalid += not _dense_valid(cm, r.path)
            if gr.ok:
                gratio.append(gr.length_m / ref)
                invalid += not _dense_valid(cm, gr.path)
        row = {
            "world": name,
            "pairs": solved,
            "success_rate": float(np.mean(ok)),
            "length_ratio_mean": float(np.mean(ratio)) if ratio else float("nan"),
            "length_ratio_max": float(np.max(ratio)) if ratio else float("nan"),
            "plan_ms_p95": float(np.percentile(ms, 95)),
            "plan_ms_mean": float(np.mean(ms)),
            "grid_length_ratio_mean": float(np.mean(gratio)) if gratio else float("nan"),
            "grid_plan_ms_p95": float(np.percentile(gms, 95)),
            "grid_plan_ms_mean": float(np.mean(gms)),
            "grid_fallbacks": int(fallback),
            "invalid_paths": int(invalid),
        }
        rows.append(row)
        all_ok += ok
        all_ratio += ratio
        all_ms += ms
        all_gms += gms
        all_gratio += gratio
    summary = {
        "bench": "planning",
        "planner": planner,
        "worlds": worlds,
        "pairs": len(all_ok),
        "success_rate": float(np.mean(all_ok)),
        "length_ratio_mean": float(np.mean(all_ratio)),
        "plan_ms_p95": float(np.percentile(all_ms, 95)),
        "plan_ms_mean": float(np.mean(all_ms)),
        "grid_success_rate": 1.0,
        "grid_length_ratio_mean": float(np.mean(all_gratio)),
        "grid_plan_ms_p95": float(np.percentile(all_gms, 95)),
        "grid_plan_ms_mean": float(np.mean(all_gms)),
        "grid_fallbacks": int(sum(r["grid_fallbacks"] for r in rows)),
        "invalid_paths": int(sum(r["invalid_paths"] for r in rows)),
        "time_budget_s": time_budget_s,
        "seed": seed,
    }
    return rows, summary


def _dense_valid(cm, path, step: float = 0.01) -> bool:  # type: ignore[no-untyped-def]
    import numpy as np

    pts = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
        pts.append(a + (b - a) * np.linspace(0.0, 1.0, n)[:, None])
    return bool(cm.points_valid(np.vstack(pts)).all())


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``maslam bench planning`` to the app."""

    @bench_app.command("planning")
    def bench_planning(
        worlds: Annotated[
            str,
            typer.Option(
                help="comma-separated world names or saved maps (a run's map.yaml: its "
                "largest free component)"
            ),
        ] = "env1,env2,env3,env4",
        pairs: Annotated[int, typer.Option(help="start/goal pairs per world")] = 100,
        seed: Annotated[int, typer.Option(help="seed of the pairs and of OMPL")] = 0,
        planner: Annotated[
            str, typer.Option(help="rrtconnect, prmstar, bitstar, rrtstar or grid")
        ] = "rrtconnect",
        time_budget_s: Annotated[float, typer.Option(help="OMPL budget per query (s)")] = 0.05,
        min_dist_m: Annotated[float, typer.Option(help="minimum start-goal distance")] = 1.0,
    ) -> None:
        """OMPL planner vs grid search on the built-in worlds (success, length, time)."""
        rows, summary = run_bench(
            [w.strip() for w in worlds.split(",") if w.strip()],
            pairs=pairs,
            seed=seed,
            planner=planner,
            time_budget_s=time_budget_s,
            min_dist_m=min_dist_m,
        )
        for row in rows:
            typer.echo(json.dumps(row))
        typer.echo(json.dumps(summary))
