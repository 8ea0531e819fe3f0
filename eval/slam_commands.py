"""``maslam map``, ``replay`` and ``convert``: the CLI of maslam.slam.

It lives in maslam.eval because it composes the root config and run directories (an upper
layer); maslam.slam itself never imports maslam.eval. Heavy imports stay inside commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

map_app = typer.Typer(help="Read, inspect and render occupancy-grid maps.", no_args_is_help=True)


def load_any_map(path: Path, resolution: float | None = None):  # -> OccupancyGrid
    """A map from a map_server YAML, or from a PGM/PNG image with ``resolution`` (m/px).

    An image with a YAML of the same stem beside it is read through that YAML.
    """
    from maslam.slam.errors import MapFileError
    from maslam.slam.grid import OccupancyGrid

    if path.suffix in (".yaml", ".yml"):
        return OccupancyGrid.load(path)
    if not path.exists():
        raise MapFileError(f"{path}: map file not found")
    sidecar = path.with_suffix(".yaml")
    if resolution is None and sidecar.is_file():
        return OccupancyGrid.load(sidecar)
    if resolution is None:
        raise MapFileError(f"{path}: an image map needs --resolution (m/px) or a YAML beside it")
    return OccupancyGrid.from_image(path, resolution)


def map_summary(grid) -> dict[str, float | int | list[float]]:
    a = grid.cell_area_m2
    return {
        "width_cells": grid.width,
        "height_cells": grid.height,
        "resolution_m": grid.resolution,
        "origin": [float(v) for v in grid.origin],
        "extent_m": [grid.width * grid.resolution, grid.height * grid.resolution],
        "free_m2": round(float(grid.free_mask().sum()) * a, 3),
        "occupied_m2": round(float(grid.occupied_mask().sum()) * a, 3),
        "unknown_m2": round(float(grid.unknown_mask().sum()) * a, 3),
    }


@map_app.command("info")
def map_info(
    path: Annotated[Path, typer.Argument(help="map_server YAML, or a PGM/PNG image")],
    resolution: Annotated[float | None, typer.Option(help="m/px for a bare image")] = None,
) -> None:
    """Print a map's size and its free/occupied/unknown areas as JSON."""
    import json

    typer.echo(json.dumps(map_summary(load_any_map(path, resolution))))


@map_app.command("render")
def map_render(
    path: Annotated[Path, typer.Argument(help="map_server YAML, or a PGM/PNG image")],
    out: Annotated[Path, typer.Option(help="output folder")] = Path("runs/map"),
    resolution: Annotated[float | None, typer.Option(help="m/px for a bare image")] = None,
) -> None:
    """Write map.png, map.pgm + map.yaml and summary.json for a map."""
    render_map_job(path, out, resolution)


def render_map_job(path: Path, out: Path, resolution: float | None) -> Path:
    import json
    import logging

    from maslam.eval.config import load_config
    from maslam.eval.rundir import prepare_run_dir

    log = logging.getLogger("maslam.map")
    grid = load_any_map(path, resolution)
    out = prepare_run_dir(out, load_config())
    grid.save_png(out / "map.png")
    grid.save(out / "map.yaml")
    summary = {"source": str(path), **map_summary(grid)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    log.info("map %s: %d x %d cells", path, grid.width, grid.height)
    return out


def replay(
    log_file: Annotated[Path, typer.Argument(metavar="LOG", help="bag, CARMEN log or Intel JSON")],
    out: Annotated[Path, typer.Option(help="output folder")] = Path("runs/replay"),
    scan_topic: Annotated[str | None, typer.Option(help="LaserScan/PointCloud2 topic")] = None,
    odom_topic: Annotated[str | None, typer.Option(help="nav_msgs/Odometry topic")] = None,
    no_odometry: Annotated[bool, typer.Option(help="ignore odometry (scan-only)")] = False,
    config: Annotated[Path | None, typer.Option("--config", "-c", help="YAML file")] = None,
    progress: Annotated[bool, typer.Option(help="show a progress bar")] = True,
    figure: Annotated[bool, typer.Option(help="also write figure.png (map + path)")] = False,
    decide: Annotated[
        bool,
        typer.Option(
            "--decide",
            help="shadow mode: the explorer decides every --decide-every keyframes "
            "(decisions.json, decisions.png)",
        ),
    ] = False,
    decide_every: Annotated[int, typer.Option(min=1, help="keyframes between decisions")] = 20,
    method: Annotated[str, typer.Option(help="explorer used by --decide")] = "ma-slam",
    weights: Annotated[
        Path | None, typer.Option(help="ma-slam policy for --decide (default: shipped)")
    ] = None,
) -> None:
    """Replay a log through SLAM: map.pgm/.yaml/.png, trajectory.tum, graph.g2o, summary.json.

    With ``--decide``, the explorer (``ma-slam`` by default) also decides along the log
    without driving anything (shadow mode) and its waypoints are drawn over the map.
    """
    import json

    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

    from maslam.eval.config import load_config
    from maslam.eval.rundir import prepare_run_dir
    from maslam.slam.replay import pipeline_from_config, replay_log

    cfg = load_config(config)
    shadow = None
    if decide:
        from maslam.decision.explorer import explorer_accepts, make_explorer
        from maslam.eval.run_explore import config_as_used
        from maslam.eval.shadow import ShadowDecider

        kwargs: dict = {"robot_radius_m": cfg.planning.robot_radius_m}
        if method == "ma-slam":
            kwargs["weights"] = weights or cfg.decision.weights
        if explorer_accepts(method, "structure"):
            kwargs["structure"] = cfg.structure
        explorer = make_explorer(method, **kwargs)
        cfg = config_as_used(cfg, explorer)
        shadow = ShadowDecider(explorer, every_keyframes=decide_every)
    out = prepare_run_dir(out, cfg)
    slam = pipeline_from_config(cfg.slam)
    with Progress(
        TextColumn("replay"),
        BarColumn(),
        MofNCompleteColumn(),
        disable=not progress,
        transient=True,
    ) as bar:
        task = bar.add_task("replay", total=None)
        summary = replay_log(
            log_file,
            out,
            scan_topic=scan_topic,
            odom_topic=odom_topic,
            use_odometry=not no_odometry,
            pipeline=slam,
            figure=figure,
            progress=lambda n: bar.update(task, completed=n),
            on_scan=shadow,
        )
    if shadow is not None:
        summary["shadow"] = shadow.write(
            slam, out, title=f"{log_file.name}: {method} decisions (shadow mode)"
        )
    typer.echo(json.dumps(summary))


def convert(
    log_file: Annotated[Path, typer.Argument(metavar="LOG", help="bag, CARMEN log or Intel JSON")],
    out: Annotated[Path, typer.Argument(metavar="OUT", help="OUT.bag (ros1) or a new folder")],
    fmt: Annotated[str, typer.Option("--format", help="ros1, ros2-mcap or ros2-sqlite3")] = "ros1",
    scan_topic: Annotated[str | None, typer.Option(help="LaserScan topic of an input bag")] = None,
    odom_topic: Annotated[str | None, typer.Option(help="Odometry topic of an input bag")] = None,
) -> None:
    """Write a log as a ROS 1 or ROS 2 bag (LaserScan on /scan, Odometry on /odom, /tf)."""
    import json

    from maslam.slam.readers import open_log
    from maslam.slam.writers import write_bag

    reader = open_log(log_file, scan_topic=scan_topic, odom_topic=odom_topic)
    counts = write_bag(out, reader, fmt)
    typer.echo(json.dumps({"out": str(out), "format": fmt, **counts}))


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""
    app.add_typer(map_app, name="map")
    app.command("replay")(replay)
    app.command("convert")(convert)
