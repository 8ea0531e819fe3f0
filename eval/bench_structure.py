"""``maslam bench structure``: placeholder until the structure benchmark lands."""

from __future__ import annotations

import typer


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``maslam bench structure`` (and any related commands) to the app."""
