"""``maslam bench decision``: latency of one ma-slam decision, as the run loop pays it.

One decision = structured map (M', L) + policy forward pass (LSTM state carried) + AOU
(costmap, reachability, snapping) + the global plan to the chosen target, on one core
(torch and numpy/BLAS limited to one thread). The maps are the ones the policy itself
produces: :class:`~maslam.decision.env.ExploreEnv` (fast simulator, ground-truth mapping)
runs episodes on the given worlds, each step first times
:meth:`MaSlamExplorer.decide` + :func:`maslam.planning.plan` on the current map and pose,
then drives the env with the action the policy chose. The environment's own step (driving,
mapping) is not timed.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)


def run_bench_decision(
    *,
    worlds: Sequence[str] = ("env2", "env3", "env4"),
    decisions_per_world: int = 40,
    weights: str | Path | None = None,
    untrained: bool = False,
    seed: int = 0,
    planner: str = "grid",
    time_budget_s: float = 0.05,
    branch_model: str | Path | None = None,
) -> dict[str, Any]:
    """Time ``decisions_per_world`` decisions on each world; returns the JSON summary.

    ``untrained``: a freshly initialised policy instead of the weights (same network,
    same cost; for a checkout without shipped weights). ``branch_model``: the learned
    branch test timed with it (a file; ``decision.branch_model``).
    """
    import torch
    from threadpoolctl import threadpool_limits

    from maslam.decision.config import DecisionConfig
    from maslam.decision.env import ExploreEnv
    from maslam.decision.masl import MaSlamExplorer
    from maslam.planning.planner import plan

    torch.set_num_threads(1)
    cfg = DecisionConfig()
    model = None
    if untrained:
        from maslam.decision.policy import make_model

        model = make_model(ExploreEnv(cfg, worlds=[worlds[0]]), cfg, seed=seed)
    explorer = MaSlamExplorer(weights=weights, model=model, branch_model=branch_model or None)
    # the maps are driven in the frame, window and L the policy was trained with
    cfg = cfg.model_copy(update=explorer.decision_fields())
    total: list[float] = []
    planning: list[float] = []
    per_world: dict[str, float] = {}
    with threadpool_limits(1):
        for wi, name in enumerate(worlds):
            env = ExploreEnv(
                cfg,
                worlds=[name],
                episode_length=decisions_per_world,
                structure=explorer.structure,
            )
            env.reset(seed=seed + wi)
            explorer.reset(seed)
            explorer.explorable_area_m2 = env.world.explorable_area_m2 if env.world else None
            times: list[float] = []
            for _ in range(decisions_per_world):
                pose = env.robot.ground_truth_pose()
                t0 = time.perf_counter()
                d = explorer.decide(env.grid, pose, env.state)
                t1 = time.perf_counter()
                if d is None:
                    break
                plan(
                    env.grid,
                    pose,
                    d.target,
                    planner=planner,
                    time_budget_s=time_budget_s,
                    seed=seed,
                    goal_snap_m=0.5,
                )
                t2 = time.perf_counter()
                times.append((t2 - t0) * 1e3)
                planning.append((t2 - t1) * 1e3)
                _, _, term, trunc, _ = env.step(np.asarray(d.info["action"], dtype=np.float32))
                if term or trunc:
                    break
            total += times
            per_world[name] = round(float(np.mean(times)), 2) if times else float("nan")
            log.info(
                "%s: %d decisions, mean %.1f ms, p95 %.1f ms",
                name,
                len(times),
                np.mean(times) if times else float("nan"),
                np.percentile(times, 95) if times else float("nan"),
            )
    if not total:
        from maslam.decision.errors import DecisionError

        raise DecisionError("bench decision: no decision was taken (L empty at once?)")
    return {
        "bench": "decision",
        "weights": "untrained" if untrained else str(explorer.weights),
        "worlds": list(worlds),
        "decisions": len(total),
        "decision_ms_mean": round(float(np.mean(total)), 3),
        "decision_ms_p95": round(float(np.percentile(total, 95)), 3),
        "plan_ms_mean": round(float(np.mean(planning)), 3),
        "plan_ms_p95": round(float(np.percentile(planning, 95)), 3),
        "decision_ms_mean_per_world": per_world,
        "aou_fire_rate": round(explorer.aou.fire_rate, 3),
        "planner": planner,
        "branch_model": None if explorer.branch_model is None else str(explorer.branch_model.path),
        "branch_firsts": int(explorer.branch_firsts),
        "threads": 1,
        "target": {"decision_ms_p95": "<= 100"},
    }
