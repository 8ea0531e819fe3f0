"""``maslam`` commands of maslam.decision. Heavy imports stay inside the commands.

``maslam train`` lives in :mod:`maslam.eval.commands` (it reads the root config).
"""

from __future__ import annotations

import logging

import typer

log = logging.getLogger(__name__)


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""
