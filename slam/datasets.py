"""Where the shared third-party data lives (``../shared/data`` beside the checkout)."""

from __future__ import annotations

import os
from pathlib import Path


def shared_data_dir() -> Path | None:
    """The shared data folder, or ``None`` when it is absent.

    Looked up in order: ``$MASLAM_DATA``; ``../shared/data`` relative to the current
    directory; ``../shared/data`` relative to the source checkout (editable installs).
    """
    env = os.environ.get("MASLAM_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(Path.cwd() / ".." / "shared" / "data")
    candidates.append(Path(__file__).resolve().parents[1] / ".." / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c.resolve()
    return None
