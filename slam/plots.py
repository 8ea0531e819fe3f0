"""Figures of replay results: the occupancy map with the trajectory drawn over it."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.slam.grid import OccupancyGrid


def plot_map_and_trajectory(
    grid: OccupancyGrid,
    poses: NDArray[np.float64],
    path: str | Path,
    *,
    title: str = "",
    reference: NDArray[np.float64] | None = None,
    keyframes: NDArray[np.float64] | None = None,
    loop_edges: list[tuple[int, int]] | None = None,
) -> Path:
    """Write a PNG of ``grid`` (world frame, metres) with ``poses`` ``(N, 3)`` over it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    img = grid.to_rgb()
    x0, y0 = grid.origin[0], grid.origin[1]
    ext = [x0, x0 + grid.width * grid.resolution, y0, y0 + grid.height * grid.resolution]
    fig, ax = plt.subplots(figsize=(7, 7), dpi=120)
    ax.imshow(img, origin="upper", extent=ext, interpolation="nearest")
    if reference is not None:
        ax.plot(reference[:, 0], reference[:, 1], "-", color="tab:green", lw=0.8, label="reference")
    if keyframes is not None and loop_edges:
        for i, j in loop_edges:
            ax.plot(
                keyframes[[i, j], 0],
                keyframes[[i, j], 1],
                "-",
                color="tab:orange",
                lw=0.4,
                alpha=0.5,
            )
    ax.plot(poses[:, 0], poses[:, 1], "-", color="tab:blue", lw=0.8, label="SLAM trajectory")
    ax.plot(poses[0, 0], poses[0, 1], "o", color="tab:red", ms=4, label="start")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(loc="best", fontsize=7)
    return save_figure(fig, path)


def save_figure(fig: Any, path: str | Path) -> Path:
    """Lay out ``fig`` (a matplotlib figure), write it to ``path`` (folders made as
    needed; the format from the suffix), close it, and return the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
