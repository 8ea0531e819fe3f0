"""``maslam bench slam``: placeholder until the slam benchmark lands."""

from __future__ import annotations

import typer


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``maslam bench slam`` (and any related commands) to the app."""
