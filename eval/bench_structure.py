"""``maslam bench structure``: structured map + L against direct frontier extraction.

Maps (0.1 m):

* **520**: the simulator's Env-1 ground truth (``maslam.sim.worlds.load_world("env1")``;
  a built-in synthetic 520 m^2 office when the simulator's worlds cannot be loaded --
  the log says which);
* **kth**: the real KTH campus plan ``floorplans/kth/50052750/occ_map.npy`` (shared data).

A ground-truth grid is fully known, so it has almost no frontier: the benchmark instead
*explores* it the way the robot's SLAM map is built. Viewpoints on a lattice of the
reachable free space, in breadth-first (geodesic) order from the start, each add one
360-beam, 8 m lidar scan with 2 cm Gaussian range noise to hit/pass counts (a cell is
occupied when at least half the beams that reached it ended in it). Snapshots are taken
when the observed share of the reachable free area first reaches 10 %, 20 %, ...; the
last snapshot (every viewpoint scanned) is the "fully explored" map of the acceptance
numbers. Both methods run on the same snapshot with the same parameters, alternating, and
the medians are compared; the raw ground-truth grids are timed too (``*_gt`` keys).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from numpy.typing import NDArray

log = logging.getLogger(__name__)

KTH_PLAN = "floorplans/kth/50052750/occ_map.npy"


# ----------------------------------------------------------------------------- maps
def synthetic_office(resolution: float = 0.1) -> tuple[Any, NDArray[np.float64]]:
    """A 26 m x 20 m (520 m^2) office: corridor, ten rooms with doors, furniture blocks."""
    from maslam.slam.grid import OccupancyGrid

    w, h = round(26.0 / resolution), round(20.0 / resolution)
    m = 10  # margin cells (unknown outside the building)
    d = np.full((h + 2 * m, w + 2 * m), -1, dtype=np.int8)
    inner = d[m : m + h, m : m + w]
    inner[:] = 0
    t = 2  # wall thickness in cells

    def wall(x0: float, y0: float, x1: float, y1: float) -> None:
        i0, j0 = round(x0 / resolution), round(y0 / resolution)
        i1, j1 = round(x1 / resolution), round(y1 / resolution)
        inner[max(0, j0) : max(j0 + t, j1), max(0, i0) : max(i0 + t, i1)] = 100

    wall(0, 0, 26, 0)
    wall(0, 19.8, 26, 20)
    wall(0, 0, 0, 20)
    wall(25.8, 0, 26, 20)
    wall(0, 8.0, 26, 8.2)  # corridor between y = 8 and y = 12
    wall(0, 12.0, 26, 12.2)
    for k in range(5):
        x = 5.2 * k
        if k:
            wall(x, 0, x, 8)
            wall(x, 12, x, 20)
        # doors 1 m wide into the corridor
        inner[round(8.0 / resolution) : round(8.2 / resolution) + 1,
              round((x + 2) / resolution) : round((x + 3) / resolution)] = 0  # fmt: skip
        inner[round(12.0 / resolution) : round(12.2 / resolution) + 1,
              round((x + 2) / resolution) : round((x + 3) / resolution)] = 0  # fmt: skip
        # a desk block in each room
        wall(x + 1.0, 2.0, x + 2.5, 3.0)
        wall(x + 2.5, 15.5, x + 4.0, 16.5)
    grid = OccupancyGrid(d, resolution, np.array([-m * resolution, -m * resolution, 0.0]))
    return grid, np.array([2.0, 10.0, 0.0])


def load_520() -> tuple[Any, NDArray[np.float64], str]:
    """Env-1 ground truth and start, or the synthetic office when Env-1 is unavailable."""
    try:
        from maslam.sim.worlds import load_world

        w = load_world("env1")
        return w.grid, np.asarray(w.start, dtype=np.float64), "env1"
    except Exception as e:  # the simulator's worlds are another module's work
        log.warning("env1 unavailable (%s); using the built-in synthetic 520 m^2 office", e)
        grid, start = synthetic_office()
        return grid, start, "synthetic-office"


def load_kth(path: Path) -> tuple[Any, NDArray[np.float64]]:
    """The KTH plan (0 wall, 254 not wall, 0.1 m/px, image rows top-down) as a grid."""
    from scipy import ndimage

    from maslam.slam.grid import OccupancyGrid

    img = np.load(path)
    data = np.where(np.flipud(img) == 0, 100, 0).astype(np.int8)
    grid = OccupancyGrid(data, 0.1, np.zeros(3))
    free = grid.free_mask()
    labels, _ = ndimage.label(free)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    # the largest free component that does not touch the border (the building's inside)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    sizes[border] = 0
    comp = labels == int(np.argmax(sizes))
    clr = ndimage.distance_transform_edt(comp)
    j, i = np.unravel_index(int(np.argmax(clr)), clr.shape)
    xy = grid.cell_to_world([[i, j]])[0]
    return grid, np.array([xy[0], xy[1], 0.0])


# --------------------------------------------------------------------- exploration
def _reachable(grid: Any, start: NDArray[np.float64], radius_m: float = 0.25) -> NDArray:
    from scipy import ndimage

    free = grid.free_mask()
    clr = ndimage.distance_transform_edt(free) * grid.resolution
    cspace = clr >= radius_m
    labels, _ = ndimage.label(cspace, structure=np.ones((3, 3), bool))
    i, j = grid.world_to_cell(start[:2])[0]
    reach = labels == labels[j, i]
    d = ndimage.distance_transform_edt(~reach) * grid.resolution
    return reach, free & (d <= radius_m + grid.resolution)


def _geodesic_order(reach: NDArray, cells: NDArray, start_ij: tuple[int, int]) -> NDArray:
    """Order of ``cells`` (K, 2) [i, j] by 4-connected path length from the start."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    idx = np.full(reach.shape, -1, dtype=np.int64)
    idx[reach] = np.arange(int(reach.sum()))
    a = idx[:, :-1][reach[:, :-1] & reach[:, 1:]]
    b = idx[:, 1:][reach[:, :-1] & reach[:, 1:]]
    c = idx[:-1, :][reach[:-1, :] & reach[1:, :]]
    e = idx[1:, :][reach[:-1, :] & reach[1:, :]]
    n = int(reach.sum())
    g = coo_matrix((np.ones(len(a) + len(c)), (np.r_[a, c], np.r_[b, e])), shape=(n, n))
    dist = dijkstra(g.tocsr(), directed=False, indices=int(idx[start_ij[1], start_ij[0]]))
    dv = dist[idx[cells[:, 1], cells[:, 0]]]
    order = np.argsort(dv, kind="stable")
    return order[np.isfinite(dv[order])]


def explore_snapshots(
    gt: Any,
    start: NDArray[np.float64],
    fractions: list[float],
    *,
    spacing_m: float = 1.0,
    beams: int = 360,
    max_range_m: float = 8.0,
    noise_m: float = 0.02,
    seed: int = 0,
) -> tuple[list[tuple[float, Any, NDArray[np.float64]]], float]:
    """Lidar-explore ``gt`` from ``start``; ``[(fraction, grid, pose)]`` and the free area.

    The list holds the first snapshot at or above each fraction and, last, the map after
    every viewpoint (fraction as measured).
    """
    from maslam.slam.grid import OccupancyGrid

    rng = np.random.default_rng(seed)
    res = gt.resolution
    reach, explorable = _reachable(gt, start)
    step = max(1, round(spacing_m / res))
    jj, ii = np.nonzero(reach)
    on = (ii % step == 0) & (jj % step == 0)
    cells = np.column_stack([ii[on], jj[on]])
    si, sj = gt.world_to_cell(start[:2])[0]
    order = _geodesic_order(reach, cells, (int(si), int(sj)))
    cells = cells[order]
    h, w = gt.shape
    occ = gt.occupied_mask().ravel()
    hits = np.zeros(h * w, dtype=np.int32)
    passes = np.zeros(h * w, dtype=np.int32)
    ang = np.linspace(-math.pi, math.pi, beams, endpoint=False)
    ca, sa = np.cos(ang), np.sin(ang)
    ts = np.arange(0.0, max_range_m / res + 0.5, 0.5)  # half-cell samples along each beam
    n_expl = int(explorable.sum())
    todo = sorted(fractions)
    out: list[tuple[float, Any, NDArray[np.float64]]] = []

    def snapshot() -> tuple[float, Any]:
        o = (hits > 0) & (2 * hits >= passes)
        f = (passes > 0) & ~o
        data = np.full(h * w, -1, dtype=np.int8)
        data[f] = 0
        data[o] = 100
        data = data.reshape(h, w)
        frac = float(np.count_nonzero((data == 0) & explorable)) / n_expl
        return frac, OccupancyGrid(data, res, gt.origin.copy())

    for k, (i, j) in enumerate(cells):
        ux, uy = i + 0.5, j + 0.5
        xs = (ux + ts[:, None] * ca[None, :]).astype(np.int64)
        ys = (uy + ts[:, None] * sa[None, :]).astype(np.int64)
        inside = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
        flat = np.where(inside, ys * w + xs, 0)
        hit = occ[flat] & inside
        any_hit = hit.any(axis=0)
        first = np.where(any_hit, hit.argmax(axis=0), len(ts))
        # noisy end point (cells); passes up to half a cell before it
        end = np.where(any_hit, ts[np.minimum(first, len(ts) - 1)], np.inf)
        end = end + rng.normal(0.0, noise_m / res, size=beams)
        limit = np.minimum(end - 0.5, ts[-1])
        passed = (ts[:, None] <= limit[None, :]) & inside
        np.add.at(passes, flat[passed], 1)
        b = np.flatnonzero(any_hit)
        ex = (ux + end[b] * ca[b]).astype(np.int64)
        ey = (uy + end[b] * sa[b]).astype(np.int64)
        ok = (ex >= 0) & (ex < w) & (ey >= 0) & (ey < h)
        np.add.at(hits, ey[ok] * w + ex[ok], 1)
        if todo or k == len(cells) - 1:
            frac, grid = snapshot()
            pose = np.array([*gt.cell_to_world([[i, j]])[0], 0.0])
            while todo and frac >= todo[0]:
                todo.pop(0)
                out.append((frac, grid, pose))
    frac, grid = snapshot()
    i, j = cells[-1]
    out.append((frac, grid, np.array([*gt.cell_to_world([[i, j]])[0], 0.0])))
    return out, n_expl * res * res


# ------------------------------------------------------------------------- timing
def time_pair(fa: Callable[[], Any], fb: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """Median wall times (ms) of ``fa`` and ``fb``, run alternately ``repeats`` times."""
    ta, tb = [], []
    fa()
    fb()  # warm-up (imports, caches)
    for _ in range(repeats):
        t0 = time.perf_counter()
        fa()
        t1 = time.perf_counter()
        fb()
        t2 = time.perf_counter()
        ta.append(t1 - t0)
        tb.append(t2 - t1)
    return float(np.median(ta) * 1e3), float(np.median(tb) * 1e3)


def compare(grid: Any, pose: NDArray[np.float64], params: Any, repeats: int) -> dict[str, float]:
    from maslam.structure import StructuredMap, direct_boundary_sets

    sm = StructuredMap.from_grid(grid, pose, params)
    db = direct_boundary_sets(grid, params)
    ts, td = time_pair(
        lambda: StructuredMap.from_grid(grid, pose, params),
        lambda: direct_boundary_sets(grid, params),
        repeats,
    )
    return {
        "structured_ms": ts,
        "direct_ms": td,
        "ratio": td / ts,
        "structured_candidates": len(sm.candidates),
        "structured_L": len(sm.boundary_points),
        "direct_candidates": len(db.candidates),
        "direct_L": len(db.points),
    }


def plot_timing(rows: list[dict[str, float]], title: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [100 * r["fraction"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=120)
    ax.plot(x, [r["direct_ms"] for r in rows], "o-", color="tab:red", label="direct extraction")
    ax.plot(
        x, [r["structured_ms"] for r in rows], "s-", color="tab:green", label="structured map + L"
    )
    ax.set_yscale("log")
    ax.set_xlabel("explored area (% of the reachable free area)")
    ax.set_ylabel("processing time per decision (ms, median)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def run_bench(
    repeats: int, plot: Path | None, kth_path: Path | None, sklearn_repeats: int
) -> dict[str, Any]:
    from maslam.structure import StructureParams

    params = StructureParams()
    gt, start, name = load_520()
    log.info("520 map: %s, %dx%d cells", name, gt.width, gt.height)
    fractions = [0.1 * k for k in range(1, 10)]
    snaps, area = explore_snapshots(gt, start, fractions)
    rows = []
    for frac, grid, pose in snaps:
        r = compare(grid, pose, params, repeats)
        r["fraction"] = frac
        rows.append(r)
        log.info(
            "%s explored %5.1f%%: structured %7.2f ms (|L'|=%d, |L|=%d)  direct %8.2f ms "
            "(|L'|=%d, |L|=%d)  ratio %.1fx",
            name,
            100 * frac,
            r["structured_ms"],
            r["structured_candidates"],
            r["structured_L"],
            r["direct_ms"],
            r["direct_candidates"],
            r["direct_L"],
            r["ratio"],
        )
    full = rows[-1]
    gt_row = compare(gt, start, params, repeats)
    result: dict[str, Any] = {
        "map_520": name,
        "area_520_m2": round(area, 1),
        "explored_520": round(full["fraction"], 4),
    }
    skl = params.model_copy(update={"meanshift_backend": "sklearn"})
    if sklearn_repeats > 0:
        s520 = compare(snaps[-1][1], snaps[-1][2], skl, sklearn_repeats)
        log.info(
            "sklearn backend, %s full: structured %.2f ms, direct %.2f ms",
            name,
            s520["structured_ms"],
            s520["direct_ms"],
        )
    kth = None
    if kth_path is not None and kth_path.is_file():
        kgt, kstart = load_kth(kth_path)
        ksnaps, karea = explore_snapshots(kgt, kstart, [0.5], spacing_m=2.0)
        kth = compare(ksnaps[-1][1], ksnaps[-1][2], params, repeats)
        khalf = compare(ksnaps[0][1], ksnaps[0][2], params, repeats)
        log.info(
            "kth explored %.1f%% of %.0f m^2: structured %.2f ms (|L'|=%d), direct %.2f ms "
            "(|L'|=%d), ratio %.1fx; at %.0f%%: %.2f vs %.2f ms",
            100 * ksnaps[-1][0],
            karea,
            kth["structured_ms"],
            kth["structured_candidates"],
            kth["direct_ms"],
            kth["direct_candidates"],
            kth["ratio"],
            100 * ksnaps[0][0],
            khalf["structured_ms"],
            khalf["direct_ms"],
        )
        result.update(area_kth_m2=round(karea, 1), explored_kth=round(ksnaps[-1][0], 4))
    else:
        log.warning("KTH plan not found (%s); kth keys are null", kth_path)
    if plot is not None:
        p = plot_timing(
            rows,
            f"{name} ({area:.0f} m$^2$, 0.1 m), lidar-explored; median of {repeats}",
            plot,
        )
        log.info("timing plot: %s", p)
    result.update(
        structured_ms_median_520=round(full["structured_ms"], 3),
        direct_ms_median_520=round(full["direct_ms"], 3),
        ratio_520=round(full["ratio"], 2),
        structured_ms_median_kth=round(kth["structured_ms"], 3) if kth else None,
        direct_ms_median_kth=round(kth["direct_ms"], 3) if kth else None,
        ratio_kth=round(kth["ratio"], 2) if kth else None,
        structured_ms_median_520_gt=round(gt_row["structured_ms"], 3),
        direct_ms_median_520_gt=round(gt_row["direct_ms"], 3),
        ratio_520_gt=round(gt_row["ratio"], 2),
        ratio_min_over_fractions=round(min(r["ratio"] for r in rows), 2),
        structured_ms_max_over_fractions=round(max(r["structured_ms"] for r in rows), 3),
        repeats=repeats,
    )
    if sklearn_repeats > 0:
        result.update(
            structured_ms_median_520_sklearn=round(s520["structured_ms"], 3),
            direct_ms_median_520_sklearn=round(s520["direct_ms"], 3),
        )
    return result


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``maslam bench structure`` to the app."""

    @bench_app.command("structure")
    def bench_structure(
        repeats: Annotated[int, typer.Option(min=1, help="timed runs per map and method")] = 15,
        plot: Annotated[Path, typer.Option(help="time-vs-explored-fraction plot (PNG)")] = Path(
            "runs/bench/structure_timing.png"
        ),
        kth: Annotated[
            Path | None, typer.Option(help=f"KTH plan (default: <shared data>/{KTH_PLAN})")
        ] = None,
        sklearn_repeats: Annotated[
            int, typer.Option(min=0, help="timed runs with the sklearn MeanShift backend")
        ] = 3,
    ) -> None:
        """Structured map + L vs direct frontier extraction on Env-1 and a KTH plan (ms)."""
        from maslam.slam.datasets import shared_data_dir

        if kth is None:
            d = shared_data_dir()
            kth = d / KTH_PLAN if d is not None else None
        result = run_bench(repeats, plot, kth, sklearn_repeats)
        typer.echo(json.dumps(result))
