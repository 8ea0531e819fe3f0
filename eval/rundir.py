"""Run directories: every run writes its resolved config beside its outputs."""

from __future__ import annotations

from pathlib import Path

from maslam.eval.config import MaslamConfig
from maslam.eval.errors import EvalError


def prepare_run_dir(out: str | Path, config: MaslamConfig) -> Path:
    """Create ``out`` (parents too) and write ``config.yaml``; refuse a path that is a file."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise EvalError(f"{out}: output folder is an existing file")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise EvalError(f"{out}: cannot create output folder ({e.strerror})") from e
    (out / "config.yaml").write_text(config.to_yaml())
    return out
