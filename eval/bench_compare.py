"""``maslam bench compare A B``: two ``maslam bench explore`` folders, run by run.

A change to the explorer, the planner or SLAM shows in the benchmark as runs that moved.
Means over 15 seeds hide which ones did, and on env2 two batches of the same code can
differ by several metres only if something changed. This command pairs the runs of two
output folders by (method folder, world, seed) -- ``A/<method>/<world>-<seed>/metrics.json``
against ``B``'s -- and says, per method and world:

* how many runs are in both, and how many of them are **the same run** (time, path length
  and completeness at the stop, and time and path length to 93 %, equal within ``tol``);
* the failures (runs that never reached 93 %) on each side;
* the mean path length and robot time to 93 % on each side, and the paired difference
  B - A (mean ± standard error, sample std / sqrt(n)) over the seeds where both reached
  93 %;

then lists the runs that moved most (``--plot``: a figure of B against A, run by run).
The folders may hold different seeds, worlds or methods; only what is in both is
compared, and what is in one only is counted. Either side may be a ``summary.json``
instead of a folder (the reference batch in ``docs/reference/`` is one). Units: metres
(path length), seconds of robot time.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from maslam.eval.bench_explore import dumps, reached_93
from maslam.eval.errors import EvalError
from maslam.slam.plots import save_figure

log = logging.getLogger(__name__)

#: the metrics that must agree (within ``tol``) for two runs to count as the same run
SAME_KEYS = ("stop_time_s", "stop_length_m", "stop_completeness", "time_to_93_s", "length_to_93_m")
#: default tolerance for "the same run" (metres, seconds, and completeness fraction alike)
DEFAULT_TOL = 1e-6

RunKey = tuple[str, str, int]  # (method folder, world, seed)


def _summary_runs(path: Path) -> dict[RunKey, dict[str, Any]]:
    """The runs listed in a ``summary.json`` (or a reference file of the same shape: an
    object whose ``runs`` is a list of per-run records with ``world``, ``seed`` and
    ``dir``, ``dir`` ending in ``<method folder>/<world>-<seed>``)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise EvalError(f"{path}: not a readable JSON file ({e})") from None
    rows = data.get("runs") if isinstance(data, dict) else None
    if not isinstance(rows, list):
        raise EvalError(f"{path}: no 'runs' list (expected a bench explore summary.json)")
    runs: dict[RunKey, dict[str, Any]] = {}
    for r in rows:
        if not isinstance(r, dict) or "world" not in r or "seed" not in r or "dir" not in r:
            raise EvalError(f"{path}: a run without world, seed or dir: {r!r:.80}")
        method = Path(str(r["dir"])).parent.name or str(r.get("method", ""))
        runs[(method, str(r["world"]), int(r["seed"]))] = r
    return runs


def load_bench_runs(source: Path) -> dict[RunKey, dict[str, Any]]:
    """The finished runs of a ``maslam bench explore`` output folder, or of a
    ``summary.json`` / reference file of the same shape (``docs/reference/``).

    Keys are (method folder name, world, seed): the world as the benchmark labels it (the
    run folder ``<world>-<seed>``, as ``summary.json`` lists it) and the seed as the run's
    ``metrics.json`` records it; interrupted (partial) runs and unreadable files are
    skipped with a warning. A folder without any ``metrics.json`` is read through its
    ``summary.json``. Raises :class:`EvalError` when ``source`` is neither, or holds no
    run at all.
    """
    folder = Path(source)
    if folder.is_file():
        runs = _summary_runs(folder)
        if not runs:
            raise EvalError(f"{folder}: no runs listed")
        return runs
    if not folder.is_dir():
        raise EvalError(
            f"{folder}: neither a directory nor a file (expected a `maslam bench explore` "
            "--out or its summary.json)"
        )
    runs: dict[RunKey, dict[str, Any]] = {}
    for path in sorted(folder.glob("*/*/metrics.json")):
        try:
            metrics = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            log.warning("%s: unreadable (%s); skipped", path, e)
            continue
        if not isinstance(metrics, dict) or metrics.get("partial", False):
            continue
        if "world" not in metrics or "seed" not in metrics:
            log.warning("%s: no world or seed; skipped", path)
            continue
        seed = int(metrics["seed"])
        # the world as the benchmark labels it, as a summary.json lists it: the run
        # folder's name without "-<seed>" (a world file's stem; the world's own name,
        # e.g. "houseexpo-<id>" for a HouseExpo plan, can differ from it)
        label, sep, tail = path.parent.name.rpartition("-")
        world = label if sep and tail == str(seed) else str(metrics["world"])
        runs[(path.parent.parent.name, world, seed)] = metrics
    if not runs and (folder / "summary.json").is_file():
        return load_bench_runs(folder / "summary.json")
    if not runs:
        raise EvalError(f"{folder}: no finished runs (no <method>/<world>-<seed>/metrics.json)")
    return runs


def same_run(a: Mapping[str, Any], b: Mapping[str, Any], tol: float = DEFAULT_TOL) -> bool:
    """True when the two runs' stop and 93 % metrics agree within ``tol`` (a metric missing
    or None on both sides agrees; on one side only, it does not)."""
    for k in SAME_KEYS:
        va, vb = a.get(k), b.get(k)
        if va is None or vb is None:
            if va is not vb:
                return False
            continue
        if abs(float(va) - float(vb)) > tol:
            return False
    return True


def _mean_se(values: Sequence[float]) -> tuple[float | None, float | None]:
    a = np.asarray(values, dtype=np.float64)
    if a.size == 0:
        return None, None
    se = float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else None
    return float(a.mean()), se


def compare_runs(
    a: Mapping[RunKey, Mapping[str, Any]],
    b: Mapping[RunKey, Mapping[str, Any]],
    *,
    tol: float = DEFAULT_TOL,
) -> dict[str, Any]:
    """Pair two sets of runs (as :func:`load_bench_runs` returns them). Pure.

    Returns ``cells`` (method -> world -> the counts, means and paired differences named in
    the module docstring, ``*_se`` None below two pairs), ``moved`` (every paired run that
    is not the same, largest path-length change first; a run that reached 93 % on one
    side only sorts first) and the totals ``pairs``, ``same``, ``only_a``, ``only_b``.
    """
    if tol < 0:
        raise EvalError(f"tol must be >= 0, got {tol}")
    common = sorted(set(a) & set(b))
    cells: dict[str, dict[str, dict[str, Any]]] = {}
    moved: list[dict[str, Any]] = []
    for method, world in sorted({(k[0], k[1]) for k in common}):
        keys = [k for k in common if k[0] == method and k[1] == world]
        both = [k for k in keys if reached_93(a[k]) and reached_93(b[k])]
        la = [float(a[k]["length_to_93_m"]) for k in both]
        lb = [float(b[k]["length_to_93_m"]) for k in both]
        ta = [float(a[k]["time_to_93_s"]) for k in both]
        tb = [float(b[k]["time_to_93_s"]) for k in both]
        dl_mean, dl_se = _mean_se([y - x for x, y in zip(la, lb, strict=True)])
        dt_mean, dt_se = _mean_se([y - x for x, y in zip(ta, tb, strict=True)])
        n_same = 0
        for k in keys:
            if same_run(a[k], b[k], tol):
                n_same += 1
                continue
            ra, rb = reached_93(a[k]), reached_93(b[k])
            moved.append(
                {
                    "method": method,
                    "world": world,
                    "seed": k[2],
                    "length_a_m": a[k].get("length_to_93_m"),
                    "length_b_m": b[k].get("length_to_93_m"),
                    "time_a_s": a[k].get("time_to_93_s"),
                    "time_b_s": b[k].get("time_to_93_s"),
                    "d_length_m": (
                        float(b[k]["length_to_93_m"]) - float(a[k]["length_to_93_m"])
                        if ra and rb
                        else None
                    ),
                }
            )
        cells.setdefault(method, {})[world] = {
            "pairs": len(keys),
            "same": n_same,
            "failures_a": sum(not reached_93(a[k]) for k in keys),
            "failures_b": sum(not reached_93(b[k]) for k in keys),
            "reached_both": len(both),
            "length_a_m": float(np.mean(la)) if la else None,
            "length_b_m": float(np.mean(lb)) if lb else None,
            "time_a_s": float(np.mean(ta)) if ta else None,
            "time_b_s": float(np.mean(tb)) if tb else None,
            "d_length_m": dl_mean,
            "d_length_se_m": dl_se,
            "d_time_s": dt_mean,
            "d_time_se_s": dt_se,
        }
    moved.sort(key=lambda r: -math.inf if r["d_length_m"] is None else -abs(r["d_length_m"]))
    return {
        "pairs": len(common),
        "same": sum(c["same"] for ws in cells.values() for c in ws.values()),
        "only_a": len(set(a) - set(b)),
        "only_b": len(set(b) - set(a)),
        "cells": cells,
        "moved": moved,
    }


def _f(v: float | None, digits: int) -> str:
    return "—" if v is None else f"{v:.{digits}f}"


def _pm(mean: float | None, se: float | None, digits: int) -> str:
    if mean is None:
        return "—"
    return f"{mean:+.{digits}f}" if se is None else f"{mean:+.{digits}f} ± {se:.{digits}f}"


def compare_markdown(result: Mapping[str, Any], *, show: int = 10) -> str:
    """The markdown tables of :func:`compare_runs`: one row per method and world, then at
    most ``show`` of the runs that moved."""
    lines = [
        "| method | world | pairs | same | failures A / B | length to 93 %: A / B (m) "
        "| B - A length (m) | B - A time (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for method, worlds in result["cells"].items():
        for world, c in worlds.items():
            lines.append(
                f"| {method} | {world} | {c['pairs']} | {c['same']} | "
                f"{c['failures_a']} / {c['failures_b']} | "
                f"{_f(c['length_a_m'], 1)} / {_f(c['length_b_m'], 1)} | "
                f"{_pm(c['d_length_m'], c['d_length_se_m'], 1)} | "
                f"{_pm(c['d_time_s'], c['d_time_se_s'], 0)} |"
            )
    text = "\n".join(lines) + "\n"
    text += (
        f"\n{result['pairs']} runs in both, {result['same']} the same; "
        f"{result['only_a']} in A only, {result['only_b']} in B only.\n"
    )
    moved = result["moved"][: max(show, 0)]
    if moved:
        text += (
            f"\nRuns that moved (largest first, {len(moved)} of {len(result['moved'])}):\n\n"
            "| method | world | seed | length A / B (m) | time A / B (s) |\n|---|---|---|---|---|\n"
        )
        for r in moved:
            text += (
                f"| {r['method']} | {r['world']} | {r['seed']} | "
                f"{_f(r['length_a_m'], 2)} / {_f(r['length_b_m'], 2)} | "
                f"{_f(r['time_a_s'], 1)} / {_f(r['time_b_s'], 1)} |\n"
            )
    return text


def plot_compare(
    a: Mapping[RunKey, Mapping[str, Any]],
    b: Mapping[RunKey, Mapping[str, Any]],
    path: Path,
    *,
    labels: tuple[str, str] = ("A", "B"),
    tol: float = DEFAULT_TOL,
) -> Path:
    """Path length and robot time to 93 % of every run in both sets, A on x and B on y
    (one colour per method folder, one marker per world; hollow: the same run), with the
    line of equality; PNG at ``path``. Runs that reached 93 % on one side only are left
    out (:func:`compare_runs` counts them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in sorted(set(a) & set(b)) if reached_93(a[k]) and reached_93(b[k])]
    if not keys:
        raise EvalError("no run reached 93 % in both sets: nothing to plot")
    methods = list(dict.fromkeys(k[0] for k in keys))
    worlds = list(dict.fromkeys(k[1] for k in keys))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    markers = "os^Dv<>pPX*h"
    fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.6), dpi=120)
    for ax, key, unit in (
        (axes[0], "length_to_93_m", "path length to 93 % (m)"),
        (axes[1], "time_to_93_s", "robot time to 93 % (s)"),
    ):
        lo, hi = math.inf, -math.inf
        for i, m in enumerate(methods):
            for j, w in enumerate(worlds):
                ks = [k for k in keys if k[0] == m and k[1] == w]
                if not ks:
                    continue
                x = np.array([float(a[k][key]) for k in ks])
                y = np.array([float(b[k][key]) for k in ks])
                same = np.array([same_run(a[k], b[k], tol) for k in ks])
                lo, hi = min(lo, x.min(), y.min()), max(hi, x.max(), y.max())
                c, mk = colours[i % len(colours)], markers[j % len(markers)]
                ax.scatter(x[~same], y[~same], s=18, color=c, marker=mk, label=f"{m} {w}")
                ax.scatter(x[same], y[same], s=18, facecolors="none", edgecolors=c, marker=mk)
        pad = 0.05 * (hi - lo) if hi > lo else 1.0
        ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "k-", lw=0.8)
        ax.set_xlabel(f"{labels[0]}: {unit}")
        ax.set_ylabel(f"{labels[1]}: {unit}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    n_same = sum(same_run(a[k], b[k], tol) for k in keys)
    fig.suptitle(f"{len(keys)} runs in both, {n_same} the same (hollow)", fontsize=9)
    return save_figure(fig, path)


# ---------------------------------------------------------------------- CLI
def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``maslam bench compare`` to the app."""

    @bench_app.command("compare")
    def bench_compare(
        a: Annotated[
            Path,
            typer.Argument(help="the reference: a `bench explore` folder or summary.json"),
        ],
        b: Annotated[Path, typer.Argument(help="the folder (or summary.json) to compare")],
        tol: Annotated[
            float, typer.Option(help="largest difference (m, s) that still counts as the same")
        ] = DEFAULT_TOL,
        show: Annotated[int, typer.Option(help="how many moved runs to list")] = 10,
        plot: Annotated[
            Path | None, typer.Option(help="also draw B against A, run by run, to this PNG")
        ] = None,
    ) -> None:
        """Two `maslam bench explore` folders run by run: same runs, moved runs, paired
        differences of path length and time to 93 % (B - A).

        Prints markdown tables, then one JSON object (without the per-run list) as the
        last line.
        """
        runs_a, runs_b = load_bench_runs(a), load_bench_runs(b)
        result = compare_runs(runs_a, runs_b, tol=tol)
        typer.echo(compare_markdown(result, show=show), nl=False)
        if plot is not None:
            names = (a.name if a.is_dir() else str(a), b.name if b.is_dir() else str(b))
            typer.echo(f"figure: {plot_compare(runs_a, runs_b, plot, labels=names, tol=tol)}")
        summary = {"bench": "compare", "a": str(a), "b": str(b)}
        summary.update({k: v for k, v in result.items() if k != "moved"})
        summary["moved"] = len(result["moved"])
        typer.echo(dumps(summary))
