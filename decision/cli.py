"""``maslam`` commands of maslam.decision. Heavy imports stay inside the commands."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated

import typer

log = logging.getLogger(__name__)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""

    @app.command("train")
    def train_cmd(
        timesteps: Annotated[
            int, typer.Option(min=1, help="decisions (env steps) to train; ~18/s on one core")
        ] = 100_000,
        seed: Annotated[int, typer.Option(help="seed of the policy and the environment")] = 0,
        out: Annotated[Path, typer.Option(help="output folder")] = Path("runs/train"),
        checkpoint_every: Annotated[
            int, typer.Option(min=0, help="decisions between checkpoints (0: none)")
        ] = 10_000,
        eval_every: Annotated[
            int, typer.Option(min=0, help="decisions between held-out evaluations (0: none)")
        ] = 10_000,
        eval_episodes: Annotated[int, typer.Option(min=1, help="episodes per evaluation")] = 4,
        n_steps: Annotated[
            int | None, typer.Option(min=2, help="rollout length per PPO update")
        ] = None,
        progress: Annotated[bool, typer.Option(help="show a progress bar")] = True,
    ) -> None:
        """Train the MA-SLAM policy (RecurrentPPO, fast mode) on env1 + generated offices."""
        from maslam.decision.config import DecisionConfig
        from maslam.decision.train import train

        cfg = DecisionConfig()
        if n_steps is not None:
            cfg = DecisionConfig.model_validate({**cfg.model_dump(), "n_steps": n_steps})
        res = train(
            timesteps,
            out,
            seed=seed,
            cfg=cfg,
            checkpoint_every=checkpoint_every,
            eval_every=eval_every,
            eval_episodes=eval_episodes,
            progress_bar=progress,
        )
        typer.echo(
            f"trained {res.timesteps} decisions ({res.episodes} episodes) in {res.wall_s:.1f} s: "
            f"{res.model_path}"
        )
