"""``maslam`` commands of maslam.eval: ``explore`` and the benchmarks that span modules.

Benchmarks that need several layers (for example the SLAM benchmark, which drives the
simulator) live in ``maslam.eval`` because only the top layer may import them all.
Each ``bench_<module>`` file registers its own commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from maslam.eval import bench_planning, bench_slam, bench_structure


def explore(
    world: Annotated[str, typer.Option(help="built-in world name or a world/floor-plan file")] = (
        "env2"
    ),
    method: Annotated[str, typer.Option(help="explorer (see the registry)")] = "frontier",
    seed: Annotated[int, typer.Option(help="seed of the run")] = 0,
    out: Annotated[Path | None, typer.Option(help="output folder")] = None,
    mode: Annotated[str, typer.Option(help="physics or fast")] = "physics",
    max_time: Annotated[float | None, typer.Option(help="robot-time limit (s)")] = None,
    resolution: Annotated[
        float | None, typer.Option(help="m/px for image or .npy floor plans")
    ] = None,
    gif: Annotated[bool, typer.Option("--gif", help="also write an animation")] = False,
    config: Annotated[Path | None, typer.Option("--config", "-c", help="YAML config")] = None,
) -> None:
    """Explore a world with SLAM in the loop; write metrics, maps, trajectories, plots."""
    from maslam.eval.config import load_config
    from maslam.eval.run_explore import run_explore_command

    cfg = load_config(config)
    out = out or Path("runs") / f"explore-{Path(world).stem}-{method}-{seed}"
    metrics = run_explore_command(
        cfg,
        world=world,
        method=method,
        seed=seed,
        out=out,
        mode=mode,
        max_time_s=max_time,
        resolution=resolution,
        gif=gif,
    )
    t93 = metrics["time_to_93_s"]
    typer.echo(
        f"{metrics['world']} / {metrics['method']} / seed {seed}: "
        f"{100 * metrics['stop_completeness']:.1f} % at {metrics['stop_time_s']:.0f} s, "
        f"93 % at {'never' if t93 is None else f'{t93:.0f} s'}; outputs: {out.resolve()}"
    )
    if metrics["partial"]:
        raise typer.Exit(130)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""
    app.command("explore")(explore)
    for mod in (bench_slam, bench_structure, bench_planning):
        mod.register(app, bench_app)
