"""``maslam`` commands of maslam.eval (metrics, benchmarks that span modules).

Benchmarks that need several layers (for example the SLAM benchmark, which drives the
simulator) live in ``maslam.eval`` because only the top layer may import them all.
"""

from __future__ import annotations

import typer


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""
