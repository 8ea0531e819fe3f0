"""``maslam`` commands of maslam.structure. Heavy imports stay inside the commands."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Annotated

import typer

log = logging.getLogger(__name__)

KTH_PLAN = "floorplans/kth/50052750/occ_map.npy"


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""
    structure_app = typer.Typer(
        help="The structured map and boundary points.", no_args_is_help=True
    )
    app.add_typer(structure_app, name="structure")

    @structure_app.command("figure")
    def figure(
        out: Annotated[Path, typer.Option(help="PNG to write")] = Path(
            "docs/figures/structure_boundary.png"
        ),
        map_yaml: Annotated[
            Path | None, typer.Option("--map", help="map_server YAML (default: KTH plan)")
        ] = None,
        x: Annotated[float | None, typer.Option(help="robot x (m), with --map")] = None,
        y: Annotated[float | None, typer.Option(help="robot y (m), with --map")] = None,
        explored_m: Annotated[float, typer.Option(help="KTH plan: known radius (m)")] = 15.0,
    ) -> None:
        """Boundary points before (direct extraction) and after (structured map) processing."""
        import numpy as np

        from maslam.slam.datasets import shared_data_dir
        from maslam.slam.grid import OccupancyGrid
        from maslam.structure.errors import StructureError
        from maslam.structure.figures import demo_grid, partial_plan, render_boundary_figure

        if map_yaml is not None:
            grid = OccupancyGrid.load(map_yaml)
            if x is None or y is None:
                raise StructureError(f"{map_yaml}: give the robot position with --x and --y")
            pose = np.array([x, y, 0.0])
            source = str(map_yaml)
        else:
            d = shared_data_dir()
            plan = d / KTH_PLAN if d is not None else None
            if plan is not None and plan.is_file():
                grid, pose = partial_plan(plan, explored_m)
                source = f"{plan} known within {explored_m} m"
            else:
                log.warning("KTH plan not found; drawing the built-in demo grid")
                grid, pose = demo_grid()
                source = "built-in demo grid"
        path = render_boundary_figure(grid, pose, out)
        typer.echo(f"boundary figure ({source}): {path}")
