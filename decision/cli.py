"""``maslam`` commands of maslam.decision. Heavy imports stay inside the commands.

``maslam train`` lives in :mod:`maslam.eval.commands` (it reads the root config).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Annotated

import typer

log = logging.getLogger(__name__)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""

    @bench_app.command("decision")
    def bench_decision(
        worlds: Annotated[str, typer.Option(help="comma-separated world names")] = (
            "env2,env3,env4"
        ),
        decisions: Annotated[int, typer.Option(min=1, help="decisions per world")] = 40,
        weights: Annotated[
            Path | None, typer.Option(help="policy file (default: the shipped weights)")
        ] = None,
        untrained: Annotated[
            bool, typer.Option("--untrained", help="time a freshly initialised policy")
        ] = False,
        seed: Annotated[int, typer.Option(help="seed of the episodes and the planner")] = 0,
        planner: Annotated[
            str,
            typer.Option(help="global planner timed with the decision (the loop's default: grid)"),
        ] = "grid",
        branch_model: Annotated[
            str,
            typer.Option(
                help="the learned branch test timed with it: a file of maslam train-branch, "
                "or '' (none)"
            ),
        ] = "",
    ) -> None:
        """Latency of one ma-slam decision (structured map + policy + AOU + global plan),
        one core; the last line is one JSON object."""
        from maslam.planning.planner import PLANNER_NAMES

        if planner not in PLANNER_NAMES:
            raise typer.BadParameter(f"one of {', '.join(PLANNER_NAMES)}", param_hint="--planner")
        from maslam.decision.bench import run_bench_decision

        res = run_bench_decision(
            worlds=[w for w in worlds.split(",") if w],
            decisions_per_world=decisions,
            weights=weights,
            untrained=untrained,
            seed=seed,
            planner=planner,
            branch_model=branch_model or None,
        )
        typer.echo(json.dumps(res))
