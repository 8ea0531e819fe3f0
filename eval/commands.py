"""``maslam`` commands of maslam.eval (metrics, benchmarks that span modules).

Benchmarks that need several layers (for example the SLAM benchmark, which drives the
simulator) live in ``maslam.eval`` because only the top layer may import them all.
Each ``bench_<module>`` file registers its own commands.
"""

from __future__ import annotations

import typer

from maslam.eval import bench_planning, bench_slam, bench_structure


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""
    for mod in (bench_slam, bench_structure, bench_planning):
        mod.register(app, bench_app)
