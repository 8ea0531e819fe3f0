"""Figures of the structured map: boundary points before/after processing.

Like the paper's boundary-point example: (a) direct extraction -- every full-resolution
frontier cell (red) and its MeanShift representatives (green); (b) the structured map --
M_d at ROI resolution, boundary ROIs L' (red), those screened out or excluded (grey
crosses) and the representatives L (green). matplotlib is imported inside the functions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from maslam.slam.grid import OccupancyGrid
from maslam.slam.plots import save_figure
from maslam.structure.boundary import direct_boundary_sets
from maslam.structure.config import StructureParams
from maslam.structure.structured_map import StructuredMap


def partial_plan(
    occ_npy: Path, explored_m: float = 15.0
) -> tuple[OccupancyGrid, NDArray[np.float64]]:
    """A KTH-style plan (0 wall, 254 free, 0.1 m/px) known only within ``explored_m`` of
    the most open free cell of its largest free region; returns the grid and that pose."""
    from scipy import ndimage

    img = np.load(occ_npy)
    wall = np.flipud(img) == 0
    labels, _ = ndimage.label(~wall)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    comp = labels == int(np.argmax(sizes))
    clr = ndimage.distance_transform_edt(comp)
    j, i = np.unravel_index(int(np.argmax(clr)), clr.shape)
    jj, ii = np.indices(img.shape)
    known = np.hypot(ii - i, jj - j) * 0.1 <= explored_m
    data = np.full(img.shape, -1, np.int8)
    data[known & ~wall] = 0
    data[known & wall] = 100
    return OccupancyGrid(data, 0.1), np.array([(i + 0.5) * 0.1, (j + 0.5) * 0.1, 0.0])


def demo_grid() -> tuple[OccupancyGrid, NDArray[np.float64]]:
    """A built-in 20 m x 12 m half-explored room pair (when no real plan is available)."""
    d = np.full((120, 200), -1, np.int8)
    d[:, :130] = 0
    d[[0, -1], :130] = 100
    d[:, 0] = 100
    d[:70, 70:72] = 100
    d[40:60, 30:50] = 100
    return OccupancyGrid(d, 0.1), np.array([2.0, 2.0, 0.0])


def render_boundary_figure(
    grid: OccupancyGrid,
    pose: NDArray[np.float64],
    path: Path,
    params: StructureParams | None = None,
    *,
    crop_margin_m: float = 2.0,
) -> Path:
    """Write the two-panel before/after figure of ``grid`` to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = params if params is not None else StructureParams()
    sm = StructuredMap.from_grid(grid, pose, p)
    direct = direct_boundary_sets(grid, p)
    known = np.argwhere(grid.data >= 0)
    lo = grid.cell_to_world(known.min(axis=0)[::-1][None])[0] - crop_margin_m
    hi = grid.cell_to_world(known.max(axis=0)[::-1][None])[0] + crop_margin_m
    x0, y0 = grid.origin[:2]
    ext = [x0, x0 + grid.width * grid.resolution, y0, y0 + grid.height * grid.resolution]
    lat = sm.lattice
    rows, cols = lat.shape
    roi_ext = [
        lat.origin[0],
        lat.origin[0] + cols * lat.roi_m,
        lat.origin[1],
        lat.origin[1] + rows * lat.roi_m,
    ]
    grey = np.where(grid.data < 0, 0.8, np.where(grid.data >= grid.occupied_threshold, 0.0, 1.0))
    md_img = np.choose(sm.roi_md.astype(int) + 1, [0.8, 1.0, 0.0])

    fig, axes = plt.subplots(1, 2, figsize=(11, 5.2), dpi=130)
    ax = axes[0]
    ax.imshow(grey, cmap="gray", vmin=0, vmax=1, origin="lower", extent=ext)
    c = direct.candidates
    ax.scatter(c[:, 0], c[:, 1], s=1.5, c="red", label=f"frontier cells ({len(c)})")
    ax.scatter(
        direct.points[:, 0], direct.points[:, 1], s=60, c="lime", edgecolors="k",
        label=f"representatives ({len(direct.points)})",
    )  # fmt: skip
    ax.set_title("(a) before: direct extraction at 0.1 m", fontsize=10)
    ax = axes[1]
    ax.imshow(md_img, cmap="gray", vmin=0, vmax=1, origin="lower", extent=roi_ext)
    c = sm.candidates
    keep = (sm.boundary.neighbour_counts >= p.min_neighbours) & ~sm.boundary.excluded
    ax.scatter(c[keep, 0], c[keep, 1], s=6, c="red", label=f"boundary ROIs L' ({len(c)})")
    ax.scatter(
        c[~keep, 0], c[~keep, 1], s=14, c="0.4", marker="x",
        label=f"screened out ({int((~keep).sum())})",
    )  # fmt: skip
    pts = sm.boundary_points
    ax.scatter(pts[:, 0], pts[:, 1], s=60, c="lime", edgecolors="k", label=f"L ({len(pts)})")
    ax.set_title(f"(b) after: structured map, n = {p.roi_size} ROIs", fontsize=10)
    for ax in axes:
        ax.plot(pose[0], pose[1], marker="^", c="tab:blue", ms=9, ls="", label="robot")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.legend(loc="lower left", fontsize=7, framealpha=0.85)
    axes[0].set_ylabel("y (m)")
    return save_figure(fig, path)
