"""``maslam`` commands of maslam.sim. Heavy imports stay inside the commands."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""

    @app.command("worlds")
    def worlds(
        files: Annotated[
            list[Path] | None,
            typer.Argument(help="world / floor-plan files to describe (default: built-ins)"),
        ] = None,
        resolution: Annotated[
            float | None,
            typer.Option(help="m per cell (needed for plain images and .npy arrays)"),
        ] = None,
        as_json: Annotated[bool, typer.Option("--json", help="one JSON object per line")] = False,
        render: Annotated[
            Path | None, typer.Option(help="also save a picture of the worlds (PNG) here")
        ] = None,
    ) -> None:
        """List the built-in worlds (or the given files) with their explorable area in m^2."""
        from maslam.sim.worlds import BUILTIN_WORLDS, load_world

        sources: list[str | Path] = list(files) if files else list(BUILTIN_WORLDS)
        loaded = []
        if not as_json:
            typer.echo(f"{'world':<12} {'explorable_m2':>13} {'size_m':>13}  start [x y yaw]")
        for src in sources:
            w = load_world(src, resolution=resolution)
            loaded.append(w)
            g = w.grid
            size = f"{g.width * g.resolution:.1f}x{g.height * g.resolution:.1f}"
            start = " ".join(f"{v:.2f}" for v in w.start)
            if as_json:
                row = {
                    "world": w.name,
                    "explorable_area_m2": round(w.explorable_area_m2, 2),
                    "grid_size_m": [g.width * g.resolution, g.height * g.resolution],
                    "start": [round(float(v), 3) for v in w.start],
                    "source": w.source,
                }
                typer.echo(json.dumps(row))
            else:
                typer.echo(f"{w.name:<12} {w.explorable_area_m2:>13.1f} {size:>13}  {start}")
        if render is not None:
            from maslam.sim.render import render_worlds

            render_worlds(loaded, render)

    @bench_app.command("sim")
    def bench_sim(
        robot_seconds: Annotated[float, typer.Option(help="physics run length (robot s)")] = 60.0,
        scans: Annotated[int, typer.Option(help="fast-mode scans to time")] = 300,
        world: Annotated[str, typer.Option(help="world name or file")] = "env1",
        seed: Annotated[int, typer.Option(help="seed of poses and noise")] = 0,
    ) -> None:
        """Physics real-time factor and fast-mode scan / 5 m drive times, in one run."""
        from maslam.sim.bench import run_bench

        result = run_bench(world, robot_seconds=robot_seconds, n_scans=scans, seed=seed)
        for k, v in result.items():
            if k != "summary":
                typer.echo(f"{k}: {v}")
        typer.echo(json.dumps(result["summary"]))
