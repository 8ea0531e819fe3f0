"""Pictures of worlds: ground truth grid, explorable area and start pose (matplotlib)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from maslam.sim.worlds import World


def world_rgb(world: World) -> np.ndarray:
    """Image-oriented RGB: walls black, explorable free light blue, other free white,
    unknown grey."""
    d = world.grid.data
    rgb = np.full((*d.shape, 3), 205, dtype=np.uint8)
    rgb[d == 0] = (255, 255, 255)
    rgb[world.explorable_mask] = (200, 225, 255)
    rgb[world.grid.occupied_mask()] = (0, 0, 0)
    return np.flipud(rgb)


def render_worlds(worlds: Sequence[World], path: str | Path, *, cols: int = 2) -> Path:
    """Save a grid of world pictures (title: name and explorable area) to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = math.ceil(len(worlds) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 4.6 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, w in zip(axes.ravel(), worlds, strict=False):
        g = w.grid
        x0, y0 = g.origin[0], g.origin[1]
        extent = (x0, x0 + g.width * g.resolution, y0, y0 + g.height * g.resolution)
        ax.imshow(world_rgb(w), extent=extent, interpolation="nearest")
        sx, sy, th = w.start
        ax.plot([sx], [sy], "o", color="tab:red", ms=6)
        ax.arrow(sx, sy, 1.2 * math.cos(th), 1.2 * math.sin(th), color="tab:red", width=0.12)
        ax.set_title(f"{w.name}: explorable {w.explorable_area_m2:.0f} m$^2$")
        ax.set_axis_on()
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
