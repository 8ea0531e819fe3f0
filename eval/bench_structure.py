"""``maslam bench structure``: structured map + L against direct frontier extraction.

Both methods run on the same grid, pose and parameters, alternately, and their median
wall times are compared (``ratio = direct / structured``). MeanShift backend
(``--backend``, default ``sklearn`` = ``sklearn.cluster.MeanShift``, as the issue
specifies): the SAME backend for both methods in one comparison; the 520 map is also
timed with the other backend (``*_<other>`` keys) so that a reader sees both.
Timings are single-threaded by default (``--threads 1``, see :func:`run_bench`).

Maps (0.1 m):

* **520 (acceptance)**: the shipped REAL SLAM map ``eval/data/env1_explored.yaml`` +
  ``.pgm`` (map_server trinary, SLAM frame = the robot's start pose), exported at the
  natural stop of a frontier exploration of the built-in world ``env1`` with SLAM in
  the loop: ``maslam explore --world env1 --mode fast --seed 0``, then
  ``OccupancyGrid.load(OUT / "map.yaml").save("eval/data/env1_explored.yaml")``. The
  robot's final SLAM pose there was about ``[7.54, 11.23, 0.50]`` (``ENV1_FINAL_POSE``).
  Keys ``*_520``.
* **kth**: the real KTH campus plan ``floorplans/kth/50052750/occ_map.npy`` (shared
  data), in a PARTIAL exploration state that has a frontier: the first lidar-sweep
  snapshot (below) at or above 50 % of the reachable free area (viewpoints every 2 m).
  ``explored_kth`` is that snapshot's measured fraction, ``kth_state`` says how it was
  made. Keys ``*_kth``.

Time against explored fraction (the plot ONLY, and the ``*_over_fractions`` keys): a
ground-truth grid is fully known and has no frontier, so the curve uses synthetic
**lidar-sweep snapshots** of Env-1's ground truth (``maslam.sim.worlds.load_world``;
a built-in synthetic 520 m^2 office when the simulator's worlds cannot be loaded -- the
log and ``map_curve`` say which). Viewpoints on a 1 m lattice of the reachable free
space, in breadth-first (geodesic) order from the start, each add one 360-beam, 8 m
scan with 2 cm Gaussian range noise to hit/pass counts (a cell is occupied when at
least half the beams that reached it ended in it). Snapshots are taken when the
observed share of the reachable free area first reaches 10 %, 20 %, ..., 90 %, and after
the last viewpoint. Such a sweep leaves (almost) no frontier at its end, which is why
it is NOT the acceptance map.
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

from maslam.slam.plots import save_figure

log = logging.getLogger(__name__)

KTH_PLAN = "floorplans/kth/50052750/occ_map.npy"
#: Package data of this module (shipped: pyproject's ``data/*.pgm``, ``data/*.yaml``).
DATA_DIR = Path(__file__).resolve().parent / "data"
#: The real SLAM map of Env-1 at the exploration's natural stop (map_server YAML).
ENV1_EXPLORED = "env1_explored.yaml"
#: The robot's final SLAM pose on that map, [x, y, yaw] (m, m, rad), SLAM frame.
ENV1_FINAL_POSE = (7.54, 11.23, 0.50)
#: Fraction of the KTH plan's reachable free area of the partial state timed there.
KTH_FRACTION = 0.5
BACKENDS = ("sklearn", "numpy")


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


def load_520() -> tuple[Any, NDArray[np.float64]]:
    """The shipped real SLAM map of explored Env-1 and the robot's final pose (SLAM frame).

    Raises :class:`maslam.slam.errors.MapFileError` when the package data is missing.
    """
    from maslam.slam.grid import OccupancyGrid

    grid = OccupancyGrid.load(DATA_DIR / ENV1_EXPLORED)
    return grid, np.array(ENV1_FINAL_POSE, dtype=np.float64)


def load_curve_world() -> tuple[Any, NDArray[np.float64], str]:
    """Env-1 ground truth and start for the lidar-sweep curve (synthetic office fallback)."""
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
    stop_at_last_fraction: bool = False,
) -> tuple[list[tuple[float, Any, NDArray[np.float64]]], float]:
    """Lidar-explore ``gt`` from ``start``; ``[(fraction, grid, pose)]`` and the free area (m^2).

    The list holds the first snapshot at or above each fraction (fraction as measured,
    pose = the viewpoint just scanned) and, last, the map after every viewpoint -- unless
    ``stop_at_last_fraction``, which stops once every fraction has its snapshot.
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
            if stop_at_last_fraction and not todo:
                return out, n_expl * res * res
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
    """Median ms of structured map + L and of the direct baseline, with their set sizes.

    ``*_candidates`` = L' (boundary ROIs / frontier cells), ``*_feasible`` = L_b (what
    reaches MeanShift), ``*_L`` = L.
    """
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
        "structured_feasible": len(sm.feasible),
        "structured_L": len(sm.boundary_points),
        "direct_candidates": len(db.candidates),
        "direct_feasible": len(db.feasible),
        "direct_L": len(db.points),
    }


def _params(backend: str) -> Any:
    from maslam.structure import StructureParams

    if backend not in BACKENDS:
        from maslam.structure.errors import StructureError

        raise StructureError(f"--backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    return StructureParams(meanshift_backend=backend)


def _log_row(label: str, backend: str, r: dict[str, float]) -> None:
    log.info(
        "%s [%s]: structured %7.2f ms (|L'|=%d, |L_b|=%d, |L|=%d)  direct %8.2f ms "
        "(|L'|=%d, |L_b|=%d, |L|=%d)  ratio %.1fx",
        label,
        backend,
        r["structured_ms"],
        r["structured_candidates"],
        r["structured_feasible"],
        r["structured_L"],
        r["direct_ms"],
        r["direct_candidates"],
        r["direct_feasible"],
        r["direct_L"],
        r["ratio"],
    )


def plot_timing(
    rows: list[dict[str, float]],
    title: str,
    path: Path,
    *,
    backend: str = "sklearn",
    other_rows: list[dict[str, float]] | None = None,
    other_backend: str | None = None,
    acceptance: dict[str, dict[str, float]] | None = None,
) -> Path:
    """Time (ms, log scale) against explored fraction (%) of both methods; PNG at ``path``.

    ``rows``: the lidar-sweep snapshots with the chosen ``backend`` (solid); ``other_rows``:
    the same snapshots with ``other_backend`` (dashed). ``acceptance``: ``{backend: row}``
    on the shipped SLAM map, drawn as stars at 100 %.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9.0, 4.2), dpi=120)
    styles = [(backend, rows, "-", 1.0)]
    if other_rows:
        styles.append((other_backend or "other", other_rows, "--", 0.55))
    for name, rr, ls, alpha in styles:
        x = [100 * r["fraction"] for r in rr]
        ax.plot(
            x, [r["direct_ms"] for r in rr], marker="o", ls=ls, color="tab:red", alpha=alpha,
            label=f"direct extraction ({name})",
        )  # fmt: skip
        ax.plot(
            x, [r["structured_ms"] for r in rr], marker="s", ls=ls, color="tab:green",
            alpha=alpha, label=f"structured map + L ({name})",
        )  # fmt: skip
    xa = 104.0  # the SLAM map is drawn just right of the sweep's last snapshot
    for k, (name, r) in enumerate((acceptance or {}).items()):
        a = 1.0 if name == backend else 0.55
        lab = "real SLAM map at the exploration's stop (acceptance)" if k == 0 else None
        ax.plot(xa, r["direct_ms"], "*", ms=13, color="tab:red", mec="k", alpha=a, label=lab)
        ax.plot(xa, r["structured_ms"], "*", ms=13, color="tab:green", mec="k", alpha=a)
    ax.set_yscale("log")
    ax.set_xlabel("explored area (% of the reachable free area), lidar-sweep snapshots")
    ax.set_ylabel("processing time per decision (ms, median)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return save_figure(fig, path)


def _curve(
    snaps: list[tuple[float, Any, NDArray[np.float64]]], params: Any, repeats: int, name: str
) -> list[dict[str, float]]:
    rows = []
    for frac, grid, pose in snaps:
        r = compare(grid, pose, params, repeats)
        r["fraction"] = frac
        rows.append(r)
        _log_row(f"curve {name} sweep {100 * frac:5.1f}%", params.meanshift_backend, r)
    return rows


def run_bench(
    repeats: int,
    plot: Path | None,
    kth_path: Path | None,
    backend: str = "sklearn",
    other_repeats: int = 5,
    threads: int = 1,
) -> dict[str, Any]:
    """Every measurement of ``maslam bench structure``; returns the JSON result.

    ``repeats`` timed runs per grid and method with ``backend``; ``other_repeats`` with
    the other backend on the 520 map and the curve (0: skip the other backend).
    ``threads``: BLAS/OpenMP threads during the run (threadpoolctl; 0 = the libraries'
    default). One thread is the default: sklearn's neighbour queries are OpenMP
    parallel, and on cores shared with other processes their spin-waits made the same
    call 4x slower from one run to the next (measured: 43 ms vs 175 ms).
    """
    import sklearn.cluster  # noqa: F401  (threadpoolctl limits only libraries already loaded)
    from threadpoolctl import threadpool_limits

    import maslam.structure  # noqa: F401  (numpy/scipy BLAS)

    if threads > 0:
        with threadpool_limits(limits=threads):
            result = _run_bench(repeats, plot, kth_path, backend, other_repeats)
    else:
        result = _run_bench(repeats, plot, kth_path, backend, other_repeats)
    result["threads"] = threads
    return result


def _run_bench(
    repeats: int, plot: Path | None, kth_path: Path | None, backend: str, other_repeats: int
) -> dict[str, Any]:
    params = _params(backend)
    other = next(b for b in BACKENDS if b != backend)
    oparams = _params(other)

    # --- acceptance map: the real SLAM map
    g520, pose520 = load_520()
    area520 = float(np.count_nonzero(g520.free_mask())) * g520.resolution**2
    log.info(
        "520 map: %s (real SLAM map, %dx%d cells, %.0f m^2 free), pose %s",
        DATA_DIR / ENV1_EXPLORED,
        g520.width,
        g520.height,
        area520,
        pose520.tolist(),
    )
    acc = {backend: compare(g520, pose520, params, repeats)}
    if other_repeats > 0:
        acc[other] = compare(g520, pose520, oparams, other_repeats)
    for b, r in acc.items():
        _log_row("520 real SLAM map", b, r)
    main = acc[backend]

    # --- KTH in a partial exploration state
    kth = None
    result: dict[str, Any] = {"backend": backend, "map_520": f"eval/data/{ENV1_EXPLORED}"}
    if kth_path is not None and kth_path.is_file():
        kgt, kstart = load_kth(kth_path)
        ksnaps, karea = explore_snapshots(
            kgt, kstart, [KTH_FRACTION], spacing_m=2.0, stop_at_last_fraction=True
        )
        kfrac, kgrid, kpose = ksnaps[0]
        kth = compare(kgrid, kpose, params, repeats)
        _log_row(f"kth lidar sweep {100 * kfrac:.1f}% of {karea:.0f} m^2", backend, kth)
        result.update(
            area_kth_m2=round(karea, 1),
            explored_kth=round(kfrac, 4),
            kth_state=f"lidar-sweep snapshot at >= {100 * KTH_FRACTION:.0f}% of the reachable "
            "free area (viewpoints every 2 m)",
        )
    else:
        log.warning("KTH plan not found (%s); kth keys are null", kth_path)

    # --- time against explored fraction (lidar-sweep snapshots, plot only)
    gt, start, cname = load_curve_world()
    log.info(
        "curve: lidar-sweep snapshots of %s ground truth, %dx%d cells", cname, gt.width, gt.height
    )
    snaps, carea = explore_snapshots(gt, start, [0.1 * k for k in range(1, 10)])
    rows = _curve(snaps, params, repeats, cname)
    orows = _curve(snaps, oparams, other_repeats, cname) if other_repeats > 0 else None
    if plot is not None:
        p = plot_timing(
            rows,
            f"{cname} ({carea:.0f} m$^2$ reachable, 0.1 m): lidar-sweep snapshots; stars (at "
            f"104 %): the real SLAM map\nMeanShift backend {backend} (solid)"
            + (f", {other} (dashed)" if orows else "")
            + f"; median of {repeats}"
            + (f" / {other_repeats}" if orows else ""),
            plot,
            backend=backend,
            other_rows=orows,
            other_backend=other,
            acceptance=acc,
        )
        log.info("timing plot: %s", p)

    result.update(
        structured_ms_median_520=round(main["structured_ms"], 3),
        direct_ms_median_520=round(main["direct_ms"], 3),
        ratio_520=round(main["ratio"], 2),
        structured_ms_median_kth=round(kth["structured_ms"], 3) if kth else None,
        direct_ms_median_kth=round(kth["direct_ms"], 3) if kth else None,
        ratio_kth=round(kth["ratio"], 2) if kth else None,
    )
    for k in ("candidates", "feasible", "L"):
        result[f"structured_{k}_520"] = main[f"structured_{k}"]
        result[f"direct_{k}_520"] = main[f"direct_{k}"]
    o = acc.get(other)
    result.update(
        {
            f"structured_ms_median_520_{other}": round(o["structured_ms"], 3) if o else None,
            f"direct_ms_median_520_{other}": round(o["direct_ms"], 3) if o else None,
            f"ratio_520_{other}": round(o["ratio"], 2) if o else None,
            "map_curve": cname,
            "area_curve_m2": round(carea, 1),
            "ratio_min_over_fractions": round(min(r["ratio"] for r in rows), 2),
            "structured_ms_max_over_fractions": round(max(r["structured_ms"] for r in rows), 3),
            "repeats": repeats,
            f"repeats_{other}": other_repeats,
        }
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
        backend: Annotated[
            str,
            typer.Option(help="MeanShift backend of both methods: sklearn (the issue's) or numpy"),
        ] = "sklearn",
        other_repeats: Annotated[
            int, typer.Option(min=0, help="timed runs with the other backend (0: skip it)")
        ] = 5,
        threads: Annotated[
            int, typer.Option(min=0, help="BLAS/OpenMP threads while timing (0: default)")
        ] = 1,
    ) -> None:
        """Structured map + L vs direct frontier extraction on Env-1 and a KTH plan (ms)."""
        from maslam.slam.datasets import shared_data_dir

        if kth is None:
            d = shared_data_dir()
            kth = d / KTH_PLAN if d is not None else None
        result = run_bench(repeats, plot, kth, backend, other_repeats, threads)
        typer.echo(json.dumps(result))
