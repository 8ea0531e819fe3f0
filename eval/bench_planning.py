"""``maslam bench planning``: placeholder until the planning benchmark lands."""

from __future__ import annotations

import typer


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``maslam bench planning`` (and any related commands) to the app."""
