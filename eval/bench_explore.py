"""``maslam bench explore``: exploration methods side by side on worlds x seeds.

Every (world, seed, method) combination is one ``maslam explore`` run
(:func:`maslam.eval.run_explore.run_explore_command`), written to
``OUT/<method>/<world>-<seed>/`` with the usual outputs (``metrics.json``, maps,
trajectories, ``config.yaml``) plus ``bench.json`` (the mode and robot-time limit it
ran with, so that a resumed benchmark does not mix runs of different settings).

Runs are queued interleaved -- for each world, for each seed, for each method -- so that
machine noise (other tenants, thermal throttling) hits every method alike, and executed
in ``--workers`` fresh processes (multiprocessing, 'spawn' context, one process per run).
A worker sets ``MASLAM__SIM__RAY_THREADS=1`` unless the user set it (the pybullet lidar
otherwise casts its rays on all cores, and side-by-side simulations fight over them),
and limits torch to one thread. With ``resume`` a run whose ``metrics.json`` already
exists (and is not a partial, interrupted run) is read instead of run again.

Afterwards :func:`aggregate` summarises per world and method: runs, failures (runs that
never reached 93 % of the explorable area), mean and population standard deviation of
the time (s, robot time) and path length (m) to 93 % over the runs that reached it,
collisions summed over all runs, and for every method but the first (the baseline) the
ratio of its mean to the baseline's mean on the same world. :func:`paired_ratios` adds
the ratio seed by seed (each run against the baseline's run of the same world and seed)
with its mean and standard error, which says how much a batch's verdict rests on its
seeds. ``OUT/summary.json`` holds everything (arguments, per-run values, the aggregate,
the paired ratios, where along the run and how the path was driven:
:mod:`maslam.eval.drive_stats`), ``OUT/results.md`` the tables and ``OUT/ratios.png``
the paired ratios (with more than one method).
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import signal
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer

from maslam.eval.drive_stats import drive_markdown, drive_stats, drive_table
from maslam.eval.errors import EvalError
from maslam.slam.errors import MaslamError
from maslam.slam.plots import save_figure

if TYPE_CHECKING:
    from maslam.eval.config import MaslamConfig

log = logging.getLogger(__name__)

DEFAULT_WORLDS = ("env2", "env3", "env4")
DEFAULT_SEEDS = "0-4"
DEFAULT_METHODS = ("frontier", "ma-slam")
DEFAULT_OUT = Path("runs/bench-explore")
MODES = ("physics", "fast")
#: the variable a worker sets to 1 unless the user set it (pybullet lidar threads)
RAY_THREADS_ENV = "MASLAM__SIM__RAY_THREADS"
#: the per-run keys kept in ``summary.json`` (the full record stays in metrics.json)
RUN_KEYS = (
    "world",
    "method",
    "seed",
    "mode",
    "time_to_75_s",
    "length_to_75_m",
    "time_to_93_s",
    "length_to_93_m",
    "stop_completeness",
    "stop_completeness_aligned",
    "map_turn_deg",
    "stop_time_s",
    "stop_length_m",
    "stop_reason",
    "failure",
    "collisions",
    "decisions",
    "ate_rmse_m",
    "anchored_error_max_m",
    "wall_s",
)

#: completeness levels at which each run's record keeps the time and path length
#: (``summary.json``'s ``reach``, the figure ``reach.png``)
REACH_LEVELS = (*(round(0.05 * k, 2) for k in range(1, 19)), 0.93)
#: the levels of the table in ``results.md``
TABLE_LEVELS = (0.25, 0.5, 0.75, 0.85, 0.9, 0.93)


@dataclass(frozen=True)
class RunSpec:
    """One exploration of the benchmark.

    ``world`` is what :func:`maslam.sim.worlds.load_world` gets (a built-in name or a
    file), ``label`` its name in the output folders and the tables.
    """

    world: str
    label: str
    method: str
    seed: int
    out: Path


# ---------------------------------------------------------------------- parsing
def parse_seeds(text: str) -> list[int]:
    """Seeds from ``"0-4"`` (inclusive range), ``"1,3"`` or a mix (``"0-2,7"``).

    Seeds are non-negative integers, each at most once; anything else raises
    :class:`EvalError`.
    """
    seeds: list[int] = []
    items = [s.strip() for s in str(text).split(",")]
    if not text.strip() or any(not s for s in items):
        raise EvalError(f"bad --seeds {text!r}: expected e.g. '0-4' or '0,1,2'")
    for item in items:
        lo, sep, hi = item.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise EvalError(
                f"bad --seeds {text!r}: {item!r} is not a seed or a range 'A-B' "
                "(non-negative integers)"
            ) from None
        if a < 0 or b < 0:
            raise EvalError(f"bad --seeds {text!r}: seeds must be >= 0")
        if b < a:
            raise EvalError(f"bad --seeds {text!r}: range {item!r} runs backwards")
        for s in range(a, b + 1):
            if s in seeds:
                raise EvalError(f"bad --seeds {text!r}: seed {s} is given twice")
            seeds.append(s)
    return seeds


def parse_names(text: str, what: str) -> list[str]:
    """A comma-separated list (``"env2,env3"``) of non-empty, distinct names."""
    names = [s.strip() for s in str(text).split(",")]
    if not text.strip() or any(not n for n in names):
        raise EvalError(f"bad --{what} {text!r}: expected a comma-separated list")
    for n in names:
        if names.count(n) > 1:
            raise EvalError(f"bad --{what} {text!r}: {n!r} is given twice")
    return names


#: the file types a folder given to ``--worlds`` contributes (what ``load_world`` reads
#: without a ``resolution``)
FOLDER_WORLD_SUFFIXES = (".json", ".yaml", ".yml")


def expand_worlds(worlds: Sequence[str]) -> list[str]:
    """Each folder in ``worlds`` replaced by the world files directly in it (``.json``:
    HouseExpo plans or world files; ``.yaml``: generated offices, map_server maps), in
    name order; names and files unchanged. A folder with none raises
    :class:`EvalError`. ``--worlds ../shared/data/floorplans/houseexpo`` is the 40 real
    HouseExpo plans."""
    out: list[str] = []
    for w in worlds:
        p = Path(w)
        if not p.is_dir():
            out.append(w)
            continue
        files = sorted(
            str(f) for f in p.iterdir() if f.is_file() and f.suffix.lower() in FOLDER_WORLD_SUFFIXES
        )
        if not files:
            raise EvalError(
                f"world folder {w!r} holds no world files ({', '.join(FOLDER_WORLD_SUFFIXES)})"
            )
        out.extend(files)
    return out


def world_labels(worlds: Sequence[str]) -> list[str]:
    """The label of each world (built-in name, or a file's stem); unknown ones raise
    :class:`EvalError` listing the built-in worlds."""
    from maslam.sim.worlds import BUILTIN_WORLDS

    labels: list[str] = []
    for w in worlds:
        if w in BUILTIN_WORLDS:
            labels.append(w)
        elif Path(w).is_file():
            labels.append(Path(w).stem)
        else:
            raise EvalError(
                f"unknown world {w!r}; valid worlds: {', '.join(BUILTIN_WORLDS)} "
                "(or a world / floor-plan file)"
            )
    for lab in labels:
        if labels.count(lab) > 1:
            raise EvalError(f"two worlds would share the output name {lab!r}")
    return labels


def split_method(method: str) -> tuple[str, str | None]:
    """``"ma-slam@runs/x/model.zip"`` -> ``("ma-slam", "runs/x/model.zip")``: an
    explorer with its own weights file (``decision.weights`` for its runs only), so that
    two sets of weights can run side by side; a plain name -> ``(name, None)``."""
    name, sep, weights = method.partition("@")
    return name, (weights if sep else None)


def method_dirname(method: str) -> str:
    """The folder of a method's runs: its name, with anything but letters, digits and
    ``._-@`` of a weights path replaced by ``_`` (``ma-slam@runs_x_model.zip``)."""
    return re.sub(r"[^A-Za-z0-9._@-]+", "_", method)


def check_methods(methods: Sequence[str]) -> None:
    """Raise :class:`EvalError` (listing the valid ones) on an unknown method, or a
    ``NAME@WEIGHTS`` whose explorer takes no weights or whose file does not exist."""
    from maslam.decision.explorer import explorer_accepts, explorer_names

    valid = explorer_names()
    dirs: dict[str, str] = {}
    for m in methods:
        name, weights = split_method(m)
        if name not in valid:
            raise EvalError(f"unknown method {name!r}; valid methods: {', '.join(valid)}")
        if weights is not None:
            if not explorer_accepts(name, "weights"):
                raise EvalError(f"method {m!r}: the {name} explorer takes no weights file")
            if not Path(weights).is_file():
                raise EvalError(f"method {m!r}: no weights file {weights}")
        d = method_dirname(m)
        if d in dirs:
            raise EvalError(f"methods {dirs[d]!r} and {m!r} would share the folder {d!r}")
        dirs[d] = m


def plan_runs(
    worlds: Sequence[str],
    labels: Sequence[str],
    seeds: Sequence[int],
    methods: Sequence[str],
    out: Path,
) -> list[RunSpec]:
    """All runs, interleaved: for each world, for each seed, for each method."""
    return [
        RunSpec(w, lab, m, s, out / method_dirname(m) / f"{lab}-{s}")
        for w, lab in zip(worlds, labels, strict=True)
        for s in seeds
        for m in methods
    ]


# ---------------------------------------------------------------------- aggregation
def _stats(values: Sequence[float]) -> tuple[float | None, float | None]:
    """(mean, population std) of ``values``, (None, None) when empty."""
    if not values:
        return None, None
    a = np.asarray(values, dtype=np.float64)
    return float(a.mean()), float(a.std())


def _ratio(num: float | None, den: float | None) -> float | None:
    if num is None or den is None or den == 0:
        return None
    return num / den


def _finite(runs: Sequence[Mapping[str, Any]], key: str) -> list[float]:
    """The finite values of ``key`` over ``runs`` (absent, None and NaN left out)."""
    vals = (r.get(key) for r in runs)
    return [float(v) for v in vals if v is not None and math.isfinite(float(v))]


def _row(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The aggregate of one (world, method) cell; see :func:`aggregate`."""
    reached = [r for r in runs if r.get("time_to_93_s") is not None]
    t_mean, t_std = _stats([float(r["time_to_93_s"]) for r in reached])
    lengths = [float(r["length_to_93_m"]) for r in reached if r.get("length_to_93_m") is not None]
    l_mean, l_std = _stats(lengths)
    ate = _finite(runs, "ate_rmse_m")
    anchored = _finite(runs, "anchored_error_max_m")
    wall = [float(r["wall_s"]) for r in runs if r.get("wall_s") is not None]
    return {
        "n": len(runs),
        "failures": len(runs) - len(reached),
        "time_to_93_s_mean": t_mean,
        "time_to_93_s_std": t_std,
        "length_to_93_m_mean": l_mean,
        "length_to_93_m_std": l_std,
        "time_ratio": None,
        "length_ratio": None,
        "collisions": int(sum(int(r.get("collisions") or 0) for r in runs)),
        "ate_rmse_m_mean": float(np.mean(ate)) if ate else None,
        "ate_rmse_m_max": float(np.max(ate)) if ate else None,
        "anchored_error_max_m_max": float(np.max(anchored)) if anchored else None,
        "wall_s_mean": float(np.mean(wall)) if wall else None,
    }


def _add_ratios(rows: dict[str, dict[str, Any]], baseline: str) -> None:
    base = rows.get(baseline)
    for method, row in rows.items():
        if method == baseline or base is None:
            continue
        row["time_ratio"] = _ratio(row["time_to_93_s_mean"], base["time_to_93_s_mean"])
        row["length_ratio"] = _ratio(row["length_to_93_m_mean"], base["length_to_93_m_mean"])


def _orders(
    runs: Sequence[Mapping[str, Any]],
    methods: Sequence[str] | None,
    worlds: Sequence[str] | None,
    what: str,
) -> tuple[list[str], list[str]]:
    """The methods and worlds as given, else in the order they first appear in ``runs``."""
    method_order = list(methods) if methods else list(dict.fromkeys(r["method"] for r in runs))
    world_order = list(worlds) if worlds else list(dict.fromkeys(r["world"] for r in runs))
    if not method_order:
        raise EvalError(f"{what}: no runs and no methods")
    return method_order, world_order


def reach_levels(
    coverage_csv: str | Path, levels: Sequence[float] = REACH_LEVELS
) -> list[list[float | None]] | None:
    """``[level, time_s, length_m]`` per completeness level: the robot time (s) and path
    length (m) of the first sample of a run's ``coverage.csv`` (columns ``time_s``,
    ``length_m``, ``coverage``) at or above the level; ``[level, None, None]`` where the
    run never reached it. None when the file is missing or unreadable."""
    from maslam.eval.coverage import CoverageLog

    try:
        a = np.loadtxt(coverage_csv, delimiter=",", skiprows=1, ndmin=2).reshape(-1, 3)
    except (OSError, ValueError):
        return None
    # the same first crossing as metrics.json's time_to_93_s / length_to_93_m
    log_ = CoverageLog(a[:, 0].tolist(), a[:, 1].tolist(), a[:, 2].tolist())
    return [[float(q), *log_.first_reaching(q)] for q in levels]


def reach_table(
    runs: Sequence[Mapping[str, Any]],
    *,
    methods: Sequence[str] | None = None,
    worlds: Sequence[str] | None = None,
    levels: Sequence[float] = TABLE_LEVELS,
) -> dict[str, dict[str, dict[str, dict[str, Any]]]]:
    """Per world, method and completeness level (key ``f"{level:.2f}"``): ``n`` (runs
    that reached the level), ``time_s_mean`` and ``length_m_mean`` over them (None when
    none did). Reads each run's ``reach`` (:func:`reach_levels`); runs without it count
    as not reaching any level. Where along the run a method gains or loses against the
    baseline: the benchmark's 93 % numbers are the last column. Pure."""
    method_order, world_order = _orders(runs, methods, worlds, "reach_table")
    table: dict[str, dict[str, dict[str, dict[str, Any]]]] = {}
    for w in world_order:
        table[w] = {}
        for m in method_order:
            cells: dict[str, dict[str, Any]] = {}
            group = [r for r in runs if r["world"] == w and r["method"] == m]
            for q in levels:
                hits = []
                for r in group:
                    row = next((x for x in r.get("reach") or () if abs(x[0] - q) < 1e-9), None)
                    if row is not None and row[1] is not None:
                        hits.append(row[1:])
                a = np.asarray(hits, dtype=np.float64).reshape(-1, 2)
                cells[f"{q:.2f}"] = {
                    "n": len(a),
                    "time_s_mean": float(a[:, 0].mean()) if len(a) else None,
                    "length_m_mean": float(a[:, 1].mean()) if len(a) else None,
                }
            table[w][m] = cells
    return table


def reach_markdown(table: Mapping[str, Mapping[str, Mapping[str, Mapping[str, Any]]]]) -> str:
    """:func:`reach_table` as markdown: one row per world and method, one column per
    level, each cell ``length m / time s`` (the mean over the runs that got there)."""
    levels = list(next(iter(next(iter(table.values())).values())).keys()) if table else []
    head = "| world | method | " + " | ".join(f"{100 * float(q):.0f} %" for q in levels) + " |\n"
    lines = [head, "|---|---|" + "---|" * len(levels) + "\n"]
    for w, rows in table.items():
        for m, cells in rows.items():
            vals = []
            for q in levels:
                c = cells[q]
                if c["length_m_mean"] is None:
                    vals.append("—")
                else:
                    vals.append(f"{c['length_m_mean']:.0f} m / {c['time_s_mean']:.0f} s")
            lines.append(f"| {w} | {m} | " + " | ".join(vals) + " |\n")
    return "".join(lines)


#: ``ratios.png`` writes its world names upright (cut to 10 characters) beyond this many
RATIO_TICKS_FLAT = 8
#: ``reach.png`` pools worlds by floor-plan flavour beyond this many worlds
REACH_MAX_COLUMNS = 8


def reach_columns(
    runs: Sequence[Mapping[str, Any]],
    worlds: Sequence[str],
    groups: Mapping[str, str] | None,
    max_columns: int = REACH_MAX_COLUMNS,
) -> tuple[list[dict[str, Any]], list[str]]:
    """The runs and column names :func:`plot_reach` draws: one column per world while
    there are at most ``max_columns`` worlds (or no ``groups``), else one per floor-plan
    flavour (``groups``: world label -> flavour, :func:`world_groups`; a world without
    one pools into ``other``), the runs relabelled to it and the columns named
    ``flavour (k worlds)``. Pure."""
    if not groups or len(worlds) <= max_columns:
        return [dict(r) for r in runs], list(worlds)
    group_of = {w: groups.get(w, "other") for w in worlds}
    order = list(dict.fromkeys(group_of[w] for w in worlds))
    counts = {g: sum(1 for w in worlds if group_of[w] == g) for g in order}
    name = {g: f"{g} ({counts[g]} world{'s' if counts[g] > 1 else ''})" for g in order}
    pooled = [{**r, "world": name[group_of[r["world"]]]} for r in runs if r["world"] in group_of]
    return pooled, [name[g] for g in order]


def plot_reach(
    runs: Sequence[Mapping[str, Any]],
    path: Path,
    *,
    methods: Sequence[str] | None = None,
    worlds: Sequence[str] | None = None,
    groups: Mapping[str, str] | None = None,
    title: str = "",
) -> Path:
    """Mean path length (top row) and robot time (bottom row) to each completeness level,
    one column per world (per floor-plan flavour beyond :data:`REACH_MAX_COLUMNS` worlds
    with ``groups``, :func:`reach_columns`), one line per method; a level's mean is over
    the runs that reached it (drawn while at least half of them did). PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    method_order, world_order = _orders(runs, methods, worlds, "plot_reach")
    runs, world_order = reach_columns(runs, world_order, groups)
    ncol = len(world_order)
    fig, axes = plt.subplots(
        2, ncol, figsize=(max(3.6 * ncol + 0.6, 7.0), 6.0), dpi=120, squeeze=False, sharex=True
    )
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, w in enumerate(world_order):
        for j, m in enumerate(method_order):
            group = [r.get("reach") for r in runs if r["world"] == w and r["method"] == m]
            group = [g for g in group if g]
            if not group:
                continue
            lv = np.array([x[0] for x in group[0]])
            vals = np.array(
                [[[np.nan if x[1] is None else x[1], np.nan if x[2] is None else x[2]]
                  for x in g] for g in group],
                dtype=np.float64,
            )  # fmt: skip
            enough = np.isfinite(vals[:, :, 0]).sum(axis=0) >= max(1, len(group) / 2)
            with warnings.catch_warnings():  # a level no run reached: nan, not drawn
                warnings.simplefilter("ignore", RuntimeWarning)
                mean = np.nanmean(vals, axis=0)
            for row, k, unit in ((0, 1, "path length to it (m)"), (1, 0, "robot time to it (s)")):
                ax = axes[row, i]
                ax.plot(
                    100 * lv[enough], mean[enough, k], "o-", ms=3, color=colours[j % len(colours)],
                    label=f"{m} ({len(group)})" if row == 0 else None,
                )  # fmt: skip
                ax.set_ylabel(unit if i == 0 else "")
                ax.grid(True, alpha=0.3)
        axes[0, i].set_title(w, fontsize=9)
        axes[1, i].set_xlabel("completeness (%)")
        if axes[0, i].get_legend_handles_labels()[0]:
            axes[0, i].legend(fontsize=7)
    fig.suptitle(title or "mean time and path length to each completeness", fontsize=9)
    return save_figure(fig, path)


def aggregate(
    runs: Sequence[Mapping[str, Any]],
    *,
    methods: Sequence[str] | None = None,
    worlds: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Summarise ``metrics.json`` records (keys ``world``, ``method``, ``time_to_93_s``,
    ``length_to_93_m``, ``collisions``; ``ate_rmse_m`` and ``wall_s`` when present).

    Per world and method: ``n`` runs, ``failures`` (``time_to_93_s`` None: never reached
    93 %), ``time_to_93_s_mean`` / ``_std`` (s) and ``length_to_93_m_mean`` / ``_std``
    (m) over the runs that reached 93 % (population std, None when no run did),
    ``collisions`` summed over all runs, ``ate_rmse_m_mean`` / ``_max`` (m, finite values),
    ``anchored_error_max_m_max`` (m: the largest unaligned pose error of any run, where
    recorded) and ``wall_s_mean`` (s), and ``time_ratio`` / ``length_ratio``: the method's mean
    over the baseline's mean on the same world (None for the baseline itself, and where
    either mean is None). The baseline is the first of ``methods`` (default: the order in
    which methods first appear in ``runs``; ``worlds`` likewise orders the worlds).
    ``overall`` pools all worlds' runs per method the same way (only with several
    worlds). Pure: reads nothing but its arguments.
    """
    method_order, world_order = _orders(runs, methods, worlds, "aggregate")
    baseline = method_order[0]
    table: dict[str, dict[str, dict[str, Any]]] = {}
    for w in world_order:
        rows = {
            m: _row([r for r in runs if r["world"] == w and r["method"] == m]) for m in method_order
        }
        _add_ratios(rows, baseline)
        table[w] = rows
    overall: dict[str, dict[str, Any]] = {}
    if len(world_order) > 1:
        overall = {
            m: _row([r for r in runs if r["method"] == m and r["world"] in world_order])
            for m in method_order
        }
        _add_ratios(overall, baseline)
    return {
        "baseline": baseline,
        "methods": method_order,
        "worlds": world_order,
        "runs": len(runs),
        "failures": int(sum(row["failures"] for rows in table.values() for row in rows.values())),
        "table": table,
        "overall": overall,
    }


def reached_93(run: Mapping[str, Any]) -> bool:
    """Whether a run's record (``metrics.json`` or a summary row) has a time and a path
    length to 93 %."""
    return run.get("time_to_93_s") is not None and run.get("length_to_93_m") is not None


def paired_ratios(
    runs: Sequence[Mapping[str, Any]],
    *,
    methods: Sequence[str] | None = None,
    worlds: Sequence[str] | None = None,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Per world and method but the baseline (the first of ``methods``): the ratio of each
    run's time and path length to 93 % to the baseline's run of the same world and seed.

    Only seeds where both runs reached 93 % count. Each cell: ``seeds``, ``time_ratio`` and
    ``length_ratio`` (lists, one value per seed), their means (``*_mean``) and standard
    errors of the mean (``*_se``, sample std / sqrt(n); None below two seeds). The
    aggregate's ratio of means says how the totals compare; these say how much the
    comparison moves from seed to seed. Pure: reads nothing but its arguments.
    """
    method_order, world_order = _orders(runs, methods, worlds, "paired_ratios")
    baseline = method_order[0]
    out: dict[str, dict[str, dict[str, Any]]] = {}
    for w in world_order:
        base = {r["seed"]: r for r in runs if r["world"] == w and r["method"] == baseline}
        cells: dict[str, dict[str, Any]] = {}
        for meth in method_order[1:]:
            seeds, tr, lr = [], [], []
            for r in runs:
                b = base.get(r["seed"])
                if r["world"] != w or r["method"] != meth or b is None:
                    continue
                if not (reached_93(r) and reached_93(b)):
                    continue
                if float(b["time_to_93_s"]) <= 0 or float(b["length_to_93_m"]) <= 0:
                    continue
                seeds.append(int(r["seed"]))
                tr.append(float(r["time_to_93_s"]) / float(b["time_to_93_s"]))
                lr.append(float(r["length_to_93_m"]) / float(b["length_to_93_m"]))
            cell: dict[str, Any] = {"seeds": seeds, "time_ratio": tr, "length_ratio": lr}
            for key, vals in (("time_ratio", tr), ("length_ratio", lr)):
                a = np.asarray(vals, dtype=np.float64)
                cell[f"{key}_mean"] = float(a.mean()) if a.size else None
                cell[f"{key}_se"] = float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else None
            cells[meth] = cell
        out[w] = cells
    return out


def world_groups(worlds: Sequence[str], labels: Sequence[str]) -> dict[str, str]:
    """Label -> floor-plan flavour of each world that has one (built-in worlds and
    generated office files: :func:`maslam.sim.worlds.world_flavour`); other worlds are
    left out."""
    from maslam.sim.worlds import world_flavour

    out: dict[str, str] = {}
    for w, lab in zip(worlds, labels, strict=True):
        flavour = world_flavour(w)
        if flavour is not None:
            out[lab] = flavour
    return out


def group_aggregate(
    runs: Sequence[Mapping[str, Any]],
    groups: Mapping[str, str],
    *,
    methods: Sequence[str] | None = None,
    worlds: Sequence[str] | None = None,
) -> dict[str, dict[str, Any]]:
    """Per group (a floor-plan flavour, :func:`world_groups`): the runs of its worlds
    pooled as :func:`aggregate` pools all worlds (``rows``: per method, the ratios to the
    baseline's pooled means), and ``paired``: per method but the baseline, the per-seed
    ratios of :func:`paired_ratios` pooled over the group's worlds (``pairs``, their
    means and standard errors). ``worlds`` lists each group's worlds. Groups come in the
    order of their first world; worlds without a group are left out. Pure."""
    method_order, world_order = _orders(runs, methods, worlds, "group_aggregate")
    baseline = method_order[0]
    paired = paired_ratios(runs, methods=method_order, worlds=world_order)
    out: dict[str, dict[str, Any]] = {}
    for g in dict.fromkeys(groups[w] for w in world_order if w in groups):
        members = [w for w in world_order if groups.get(w) == g]
        rows = {
            m: _row([r for r in runs if r["method"] == m and r["world"] in members])
            for m in method_order
        }
        _add_ratios(rows, baseline)
        cells: dict[str, dict[str, Any]] = {}
        for meth in method_order[1:]:
            # both ratio lists hold one value per pair of the same seeds
            pairs = sum(len(paired[w][meth]["seeds"]) for w in members)
            cell: dict[str, Any] = {"pairs": pairs}
            for key in ("time_ratio", "length_ratio"):
                a = np.asarray([v for w in members for v in paired[w][meth][key]], dtype=np.float64)
                cell[f"{key}_mean"] = float(a.mean()) if a.size else None
                cell[f"{key}_se"] = float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else None
            cells[meth] = cell
        out[g] = {"worlds": members, "rows": rows, "paired": cells}
    return out


def group_table(groups: Mapping[str, Mapping[str, Any]], baseline: str) -> str:
    """The markdown table of :func:`group_aggregate` ("" when no group has two worlds:
    then the per-world table already says it)."""
    if not any(len(g["worlds"]) > 1 for g in groups.values()):
        return ""
    lines = [
        "\nPer floor-plan flavour (the generator's, worlds pooled): means over the runs "
        f"that reached 93 %, ratios of means to {baseline}'s, and per-seed ratios (mean ± "
        "s.e. over the pairs where both reached 93 %):\n",
        "| flavour | worlds | method | n | failures | time to 93 % (s) | length to 93 % (m) "
        "| time ratio | length ratio | pairs | per-seed time ratio | per-seed length ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g, cell in groups.items():
        for method, row in cell["rows"].items():
            base = method == baseline
            p = cell["paired"].get(method, {})
            lines.append(
                f"| {g} | {len(cell['worlds'])} | {method} | {row['n']} | {row['failures']} "
                f"| {_fmt_mean(row['time_to_93_s_mean'], row['time_to_93_s_std'], 0)} "
                f"| {_fmt_mean(row['length_to_93_m_mean'], row['length_to_93_m_std'], 1)} "
                f"| {_fmt_ratio(row, 'time_ratio', base)} "
                f"| {_fmt_ratio(row, 'length_ratio', base)} "
                f"| {'' if base else p.get('pairs', 0)} "
                f"| {'' if base else _fmt_se(p, 'time_ratio')} "
                f"| {'' if base else _fmt_se(p, 'length_ratio')} |"
            )
    return "\n".join(lines) + "\n"


def plot_ratios(
    paired: Mapping[str, Mapping[str, Mapping[str, Any]]],
    path: Path,
    *,
    baseline: str,
    title: str = "",
    margins: tuple[float, float] | None = (0.85, 0.90),
) -> Path:
    """Per-seed time and length ratios to ``baseline`` (dots) and their mean ± s.e.
    (squares with error bars), one group per world, one colour per method; PNG at
    ``path``. ``paired``: :func:`paired_ratios`'s result.

    ``margins``: (time, length) lines to draw, default the paper's headline (0.85x time,
    0.90x length); None draws only the parity line at 1.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    worlds = list(paired)
    methods = list(dict.fromkeys(m for cells in paired.values() for m in cells))
    many = len(worlds) > RATIO_TICKS_FLAT
    # many worlds (a folder of floor plans): wider, names cut short and turned upright
    ticks = [w if len(w) <= 10 else w[:8] + ".." for w in worlds] if many else worlds
    if many:  # time above length, as wide as the worlds need
        fig, axes = plt.subplots(2, 1, figsize=(max(10.0, 0.3 * len(worlds) + 2.0), 8.0), dpi=120)
    else:
        fig, axes = plt.subplots(1, 2, figsize=(10.0, 4.0), dpi=120)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    width = 0.8 / max(1, len(methods))
    for ax, key, label, margin in (
        (axes[0], "time_ratio", "time to 93 %", None if margins is None else margins[0]),
        (axes[1], "length_ratio", "path length to 93 %", None if margins is None else margins[1]),
    ):
        for j, meth in enumerate(methods):
            c = colours[j % len(colours)]
            for i, w in enumerate(worlds):
                cell = paired[w].get(meth)
                if not cell or not cell[key]:
                    continue
                x = i - 0.4 + width * (j + 0.5)
                vals = np.asarray(cell[key], dtype=np.float64)
                jitter = np.linspace(-0.25, 0.25, vals.size) * width if vals.size > 1 else [0.0]
                ax.plot(x + np.asarray(jitter), vals, "o", ms=3, color=c, alpha=0.45)
                se = cell[f"{key}_se"] or 0.0
                ax.errorbar(
                    x, cell[f"{key}_mean"], yerr=se, fmt="s", ms=6, color=c, capsize=4,
                    label=meth if i == 0 else None,
                )  # fmt: skip
        ax.axhline(1.0, color="k", lw=0.8)
        if margin is not None:
            ax.axhline(margin, color="tab:red", lw=0.8, ls="--", label=f"margin {margin:.2f}x")
        ax.set_xticks(range(len(worlds)), ticks, rotation=90 if many else 0)
        if many:
            ax.tick_params(axis="x", labelsize=7)
        ax.set_ylabel(f"{label}, ratio to {baseline} (same seed)")
        ax.grid(True, axis="y", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title or f"per-seed ratios to {baseline}: dots; mean ± s.e.: squares", fontsize=9)
    return save_figure(fig, path)


def _fmt_mean(mean: float | None, std: float | None, digits: int) -> str:
    if mean is None:
        return "—"
    return f"{mean:.{digits}f} ± {0.0 if std is None else std:.{digits}f}"


def _fmt_ratio(row: Mapping[str, Any], key: str, is_baseline: bool) -> str:
    if is_baseline:
        return "baseline"
    v = row[key]
    return "—" if v is None else f"{v:.2f}"


def results_table(agg: Mapping[str, Any]) -> str:
    """The markdown table of an :func:`aggregate` result (``all`` rows: pooled worlds)."""
    lines = [
        "| world | method | n | failures | time to 93 % (s) mean ± std "
        "| length to 93 % (m) mean ± std | time ratio | length ratio | collisions |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    blocks = list(agg["table"].items())
    if agg.get("overall"):
        blocks.append(("all", agg["overall"]))
    for world, rows in blocks:
        for method, row in rows.items():
            base = method == agg["baseline"]
            lines.append(
                f"| {world} | {method} | {row['n']} | {row['failures']} "
                f"| {_fmt_mean(row['time_to_93_s_mean'], row['time_to_93_s_std'], 0)} "
                f"| {_fmt_mean(row['length_to_93_m_mean'], row['length_to_93_m_std'], 1)} "
                f"| {_fmt_ratio(row, 'time_ratio', base)} "
                f"| {_fmt_ratio(row, 'length_ratio', base)} | {row['collisions']} |"
            )
    return "\n".join(lines) + "\n"


def compact_aggregate(agg: Mapping[str, Any], *, mode: str) -> dict[str, Any]:
    """The one-line JSON of the command: per world per method n, failures, mean/std of
    time (s) and length (m) to 93 %, the ratios against the baseline and collisions."""
    keys = (
        "n",
        "failures",
        "time_to_93_s_mean",
        "time_to_93_s_std",
        "length_to_93_m_mean",
        "length_to_93_m_std",
        "time_ratio",
        "length_ratio",
        "collisions",
    )

    def cut(rows: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
        return {m: {k: _round(row[k]) for k in keys} for m, row in rows.items()}

    return {
        "bench": "explore",
        "mode": mode,
        "baseline": agg["baseline"],
        "runs": agg["runs"],
        "failures": agg["failures"],
        "worlds": {w: cut(rows) for w, rows in agg["table"].items()},
        "overall": cut(agg["overall"]) if agg.get("overall") else {},
    }


def _round(v: Any) -> Any:
    return round(v, 4) if isinstance(v, float) else v


def _json_safe(obj: Any) -> Any:
    """``obj`` with non-finite floats as None (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """Strict JSON (NaN and infinities become null)."""
    return json.dumps(_json_safe(obj), allow_nan=False, **kwargs)


# ---------------------------------------------------------------------- running
def _read_done(
    spec: RunSpec, mode: str, max_time_s: float, stop_at: float | None = None
) -> dict[str, Any] | None:
    """The finished run's metrics, or None when it has to run (no metrics.json, or a
    partial one). A finished run with other settings raises :class:`EvalError`; one
    that ran past ``stop_at`` (or to its end) serves a benchmark that stops there, not
    the other way round."""
    path = spec.out / "metrics.json"
    if not path.is_file():
        return None
    try:
        metrics = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        log.warning("%s: unreadable (%s); running it again", path, e)
        return None
    if not isinstance(metrics, dict) or metrics.get("partial", False):
        return None
    found = {k: metrics.get(k) for k in ("method", "seed", "mode")}
    want = {"method": split_method(spec.method)[0], "seed": spec.seed, "mode": mode}
    marker = spec.out / "bench.json"
    if marker.is_file():
        try:
            found_marker = json.loads(marker.read_text())
        except (OSError, ValueError):
            found_marker = {}
        found["max_time_s"] = found_marker.get("max_time_s")
        want["max_time_s"] = max_time_s
        ran_to = found_marker.get("stop_at_completeness")
        if ran_to is not None and (stop_at is None or ran_to < stop_at):
            found["stop_at_completeness"], want["stop_at_completeness"] = ran_to, stop_at
    if found != want:
        diff = ", ".join(
            f"{k} {found[k]!r} (wanted {want[k]!r})" for k in want if found[k] != want[k]
        )
        raise EvalError(
            f"{path}: an earlier run with other settings: {diff}; use another --out or --no-resume"
        )
    return metrics


def _worker_logging(spec: RunSpec, level: int) -> None:
    """A spawned worker logs to stderr like the CLI, tagged with its run, warnings only
    unless the parent logs debug messages (the parent reports each finished run)."""
    logging.basicConfig(
        level=level,
        format=f"%(levelname)s [{spec.method} {spec.label}-{spec.seed}] %(name)s: %(message)s",
        stream=sys.stderr,
        force=True,
    )


#: set in a worker by :func:`_init_worker`: the parent's "stop the queue" event
_STOP: Any = None


def _run_one(
    cfg: MaslamConfig, spec: RunSpec, mode: str, max_time_s: float, log_level: int
) -> dict[str, Any] | None:
    """Worker entry point: one exploration; returns its metrics dict, or None without
    running when the parent has stopped the queue (Ctrl-C, a failed run)."""
    if _STOP is not None and _STOP.is_set():
        return None
    os.environ.setdefault(RAY_THREADS_ENV, "1")
    # Ctrl-C: the exploration loop stops gracefully (partial outputs); before it starts
    # (imports) it raises here and comes back to the parent as the future's exception
    signal.signal(signal.SIGINT, signal.default_int_handler)
    _worker_logging(spec, logging.DEBUG if log_level <= logging.DEBUG else logging.WARNING)
    from maslam.eval.run_explore import run_explore_command

    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    method, weights = split_method(spec.method)
    if weights is not None:
        cfg = cfg.model_copy(
            update={"decision": cfg.decision.model_copy(update={"weights": weights})}
        )
    try:
        return run_explore_command(
            cfg,
            world=spec.world,
            method=method,
            seed=spec.seed,
            out=spec.out,
            mode=mode,
            max_time_s=max_time_s,
            live_progress=False,
        )
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _init_worker(stop: Any) -> None:
    """An idle worker ignores Ctrl-C (the run it is given handles it); ``stop`` is the
    parent's event that tells queued runs not to start."""
    global _STOP
    _STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.setdefault(RAY_THREADS_ENV, "1")


def _record(spec: RunSpec, metrics: Mapping[str, Any], resumed: bool) -> dict[str, Any]:
    rec = {k: metrics.get(k) for k in RUN_KEYS}
    rec.update(world=spec.label, method=spec.method, seed=spec.seed)
    rec["resumed"] = resumed
    rec["dir"] = str(spec.out)
    rec["reach"] = reach_levels(spec.out / "coverage.csv")
    rec["drive"] = drive_stats(spec.out, metrics.get("length_to_93_m"))
    if metrics.get("leftover") is not None:  # eval.leftover_at
        rec["leftover"] = metrics["leftover"]
    return rec


def _progress_line(k: int, n: int, rec: Mapping[str, Any]) -> str:
    t93, l93 = rec.get("time_to_93_s"), rec.get("length_to_93_m")
    if t93 is None:
        cov = rec.get("stop_completeness") or 0.0
        reach = f"93 % never (stopped at {100 * cov:.1f} %, {rec.get('stop_time_s') or 0:.0f} s)"
    else:
        reach = f"93 % at {t93:.0f} s, {0.0 if l93 is None else l93:.1f} m"
    wall = rec.get("wall_s")
    return (
        f"[{k}/{n}] {rec['method']} {rec['world']} seed {rec['seed']}: {reach}; "
        f"wall {'?' if wall is None else f'{wall:.1f}'} s{' (resumed)' if rec['resumed'] else ''}"
    )


def run_bench_explore(
    *,
    worlds: Sequence[str] = DEFAULT_WORLDS,
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    methods: Sequence[str] = DEFAULT_METHODS,
    mode: str = "physics",
    workers: int = 1,
    out: str | Path = DEFAULT_OUT,
    max_time_s: float | None = None,
    resume: bool = True,
    config: str | Path | None = None,
    stop_at: float | None = None,
) -> dict[str, Any]:
    """Run (or resume) the benchmark; write ``OUT/summary.json`` and ``OUT/results.md``
    and return the summary (``aggregate`` is :func:`aggregate`'s result).

    ``max_time_s``: robot-time limit of each run (s; default ``eval.max_time_s`` of the
    config). ``stop_at``: end each run at this completeness (``eval.stop_at_completeness``;
    at least the config's upper coverage threshold, 0.93, whose time and length the
    benchmark measures); a benchmark to 93 % then takes a fraction of the wall time of
    one that runs to the limit (the issue-8 batch of 135 physics runs: 16 min, not 56).
    ``config``: the YAML file (then the ``MASLAM__*`` environment) every run starts
    from, as ``maslam explore --config``.
    """
    from maslam.eval.config import load_config
    from maslam.eval.rundir import prepare_run_dir
    from maslam.slam.writers import write_summary

    if mode not in MODES:
        raise EvalError(f"unknown mode {mode!r}; valid modes: {', '.join(MODES)}")
    if not isinstance(workers, int) or workers < 1:
        raise EvalError(f"--workers must be at least 1, got {workers}")
    if max_time_s is not None and not max_time_s > 0:
        raise EvalError(f"--max-time must be > 0 s, got {max_time_s}")
    if not worlds or not seeds or not methods:
        raise EvalError("need at least one world, one seed and one method")
    worlds, seeds, methods = list(worlds), [int(s) for s in seeds], list(methods)
    worlds = expand_worlds(worlds)
    labels = world_labels(worlds)
    check_methods(methods)
    env = dict(os.environ)
    env.setdefault(RAY_THREADS_ENV, "1")
    cfg = load_config(config, env=env)
    if stop_at is not None:
        cfg = cfg.model_copy(
            update={"eval": cfg.eval.model_copy(update={"stop_at_completeness": stop_at})}
        )
    stop_at = cfg.eval.stop_at_completeness
    top = max(cfg.eval.coverage_thresholds)
    if stop_at is not None and not top <= stop_at <= 1.0:
        raise EvalError(
            f"--stop-at must lie in [{top}, 1] (the benchmark measures time and length to "
            f"{100 * top:.0f} %), got {stop_at}"
        )
    limit_s = float(max_time_s or cfg.eval.max_time_s)
    out = Path(out)
    old_cfg = out / "config.yaml"
    if resume and old_cfg.is_file() and old_cfg.read_text() != cfg.to_yaml():
        log.warning(
            "%s: the config differs from this benchmark's; resumed runs keep theirs", old_cfg
        )
    specs = plan_runs(worlds, labels, seeds, methods, out)
    n = len(specs)
    records: list[dict[str, Any] | None] = [None] * n
    done = 0
    t0 = time.perf_counter()
    log.info(
        "bench explore: %d runs (%d worlds x %d seeds x %d methods), %s mode, out %s",
        n,
        len(worlds),
        len(seeds),
        len(methods),
        mode,
        out,
    )
    if resume:  # read everything first: a run with other settings stops us here
        for i, spec in enumerate(specs):
            metrics = _read_done(spec, mode, limit_s, stop_at)
            if metrics is not None:
                records[i] = _record(spec, metrics, resumed=True)
                done += 1
                log.info("%s", _progress_line(done, n, records[i]))
    out = prepare_run_dir(out, cfg)
    todo = [i for i in range(n) if records[i] is None]
    if todo:
        log.info(
            "bench explore: %d of %d runs to run, %d side by side",
            len(todo),
            n,
            min(workers, len(todo)),
        )
        done = _execute(specs, todo, records, cfg, mode, limit_s, workers, done, stop_at)
    runs = [r for r in records if r is not None]
    agg = aggregate(runs, methods=methods, worlds=labels)
    paired = paired_ratios(runs, methods=methods, worlds=labels)
    reach = reach_table(runs, methods=methods, worlds=labels)
    flavours = world_groups(worlds, labels)
    groups = group_aggregate(runs, flavours, methods=methods, worlds=labels)
    summary = {
        "bench": "explore",
        "args": {
            "worlds": worlds,
            "seeds": seeds,
            "methods": methods,
            "mode": mode,
            "workers": workers,
            "out": str(out),
            "max_time_s": limit_s,
            "stop_at_completeness": stop_at,
            "resume": resume,
            "config": None if config is None else str(config),
            "ray_threads": cfg.sim.ray_threads,
        },
        "wall_s": time.perf_counter() - t0,
        "runs": runs,
        "aggregate": agg,
        "paired": paired,
        "groups": groups,
        "reach": reach,
        "leftover": leftover_table(runs, methods, labels),
        "drive": drive_table(runs, methods, labels),
    }
    write_summary(out / "summary.json", _json_safe(summary))
    (out / "results.md").write_text(results_markdown(summary))
    plot_reach(
        runs,
        out / "reach.png",
        methods=methods,
        worlds=labels,
        groups=flavours,
        title=f"{mode} mode: mean path length and robot time to each completeness "
        "(runs in brackets)",
    )
    if len(methods) > 1:
        plot_ratios(
            paired,
            out / "ratios.png",
            baseline=methods[0],
            title=f"{mode} mode, {len(seeds)} seed(s) per world: per-seed ratios to "
            f"{methods[0]} (dots), mean ± s.e. (squares)",
        )
    return summary


def _execute(
    specs: Sequence[RunSpec],
    todo: Sequence[int],
    records: list[dict[str, Any] | None],
    cfg: MaslamConfig,
    mode: str,
    limit_s: float,
    workers: int,
    done: int,
    stop_at: float | None = None,
) -> int:
    """Run ``specs[i]`` for ``i`` in ``todo`` in worker processes, filling ``records``.

    A failed run stops the queue (the runs under way finish, so a resumed benchmark
    keeps them) and raises :class:`EvalError`; Ctrl-C (or an interrupted run) likewise
    ends in KeyboardInterrupt. Returns the count of finished runs.
    """
    import multiprocessing
    from concurrent.futures.process import BrokenProcessPool

    n = len(specs)
    level = logging.getLogger().getEffectiveLevel()
    error: BaseException | None = None
    interrupted = False
    ctx = multiprocessing.get_context("spawn")
    stop = ctx.Event()
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(todo)),
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(stop,),
        max_tasks_per_child=1,
    )
    futures: dict[Future[dict[str, Any] | None], int] = {}
    try:
        for i in todo:
            futures[pool.submit(_run_one, cfg, specs[i], mode, limit_s, level)] = i
        for fut in as_completed(futures):
            i = futures[fut]
            spec = specs[i]
            if fut.cancelled():
                continue
            try:
                metrics = fut.result()
            except KeyboardInterrupt:
                interrupted = True
            except BrokenProcessPool as e:
                error = error or EvalError(
                    f"a worker process died (killed? out of memory?) while {spec.method} on "
                    f"{spec.label} seed {spec.seed} was queued or running: {e}"
                )
            except Exception as e:
                log.error("%s on %s seed %d failed: %s", spec.method, spec.label, spec.seed, e)
                if error is None and isinstance(e, MaslamError):  # a known error: one line
                    error = EvalError(f"{spec.method} on {spec.label} seed {spec.seed}: {e}")
                    error.__cause__ = e
                elif error is None:  # a bug: its traceback (the worker's) comes along
                    error = e
            else:
                if metrics is None:  # queued when the queue stopped: not run
                    continue
                if not metrics.get("partial"):
                    (spec.out / "bench.json").write_text(
                        dumps(
                            {
                                "mode": mode,
                                "max_time_s": limit_s,
                                "stop_at_completeness": stop_at,
                                "world": spec.world,
                            }
                        )
                        + "\n"
                    )
                    done += 1
                    records[i] = _record(spec, metrics, resumed=False)
                    log.info("%s", _progress_line(done, n, records[i]))
                    continue
                interrupted = True  # a run stopped by Ctrl-C: partial outputs
            stop.set()  # stop the queue; the runs under way finish
            for f in futures:
                f.cancel()
    except KeyboardInterrupt:
        interrupted = True
        stop.set()
        for f in futures:
            f.cancel()
        log.warning("interrupted: waiting for the runs under way to write partial outputs")
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    if interrupted:  # wins over errors: a worker hit by Ctrl-C as it started dies
        log.warning("bench explore interrupted after %d of %d runs (resume to go on)", done, n)
        raise KeyboardInterrupt
    if error is not None:
        raise error
    return done


def results_markdown(summary: Mapping[str, Any]) -> str:
    """``results.md``: what ran, then :func:`results_table`."""
    a = summary["args"]
    agg = summary["aggregate"]
    seeds = a["seeds"]
    return (
        "# maslam bench explore\n\n"
        f"Mode {a['mode']}, worlds {', '.join(a['worlds'])}, seeds {', '.join(map(str, seeds))}, "
        f"methods {', '.join(a['methods'])}, robot-time limit {a['max_time_s']:.0f} s, "
        + (
            f"each run ended at {100 * a['stop_at_completeness']:.1f} % completeness, "
            if a.get("stop_at_completeness")
            else ""
        )
        + f"{a['workers']} worker(s), sim.ray_threads {a['ray_threads']}.\n\n"
        + results_table(agg)
        + f"\nMeans and population stds over the runs that reached 93 %; failures: runs that "
        f"did not; ratios: the method's mean over {agg['baseline']}'s on the same world"
        + (" (all: the worlds' runs pooled)" if agg.get("overall") else "")
        + "; collisions: all runs.\n"
        + paired_table(summary.get("paired") or {}, agg["baseline"])
        + group_table(summary.get("groups") or {}, agg["baseline"])
        + (
            "\nPath length and robot time to each completeness, mean over the runs that "
            "reached it (`reach.png` draws the same at 5 % steps):\n\n"
            + reach_markdown(summary["reach"])
            if summary.get("reach")
            else ""
        )
        + leftover_markdown(summary.get("leftover") or {})
        + drive_markdown(summary.get("drive") or {})
        + failures_markdown(summary.get("runs") or [])
    )


def failures_markdown(runs: Sequence[Mapping[str, Any]]) -> str:
    """A table of the runs that never reached 93 %: completeness at the stop, scored in
    the start frame (the benchmark's) and where the SLAM trajectory fits the truth
    best (``stop_completeness_aligned``), the turn of that fit, and why the run
    stopped. Empty when every run got there."""
    short = [r for r in runs if r.get("failure")]
    if not short:
        return ""

    def pct(v: Any) -> str:
        return "n/a" if v is None else f"{100 * float(v):.1f} %"

    def deg(v: Any) -> str:
        return "n/a" if v is None else f"{float(v):+.1f}"

    lines = [
        "",
        "Runs short of 93 %: completeness at the stop in the start frame (the "
        "benchmark's) and where the SLAM trajectory fits the truth best (aligned); a run "
        "that is short only in the start frame drew the world and turned it as a whole:",
        "",
        "| world | method | seed | completeness | aligned | map turned (deg) | stop |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in short:
        lines.append(
            f"| {r.get('world')} | {r.get('method')} | {r.get('seed')} "
            f"| {pct(r.get('stop_completeness'))} | {pct(r.get('stop_completeness_aligned'))} "
            f"| {deg(r.get('map_turn_deg'))} | {r.get('stop_reason') or ''} |"
        )
    return "\n".join(lines) + "\n"


def leftover_table(
    runs: Sequence[Mapping[str, Any]],
    methods: Sequence[str] | None = None,
    worlds: Sequence[str] | None = None,
) -> dict[str, dict[str, dict[str, dict[str, Any]]]]:
    """Per world, method and level of ``eval.leftover_at`` (:mod:`maslam.eval.leftover`),
    over the runs that reached the level: ``n``, the path driven to it
    (``length_m_mean``), the clairvoyant rest as planned (``rest_route_m_mean``) and the
    path the run then drove to the stop fraction (``driven_rest_m_mean``, over the runs
    that got there), and ``driven_over_planned``, the ratio of those two means over the
    runs that have both. Empty when no run was probed."""
    probed = [r for r in runs if r.get("leftover")]
    if not probed:
        return {}
    method_order, world_order = _orders(probed, methods, worlds, "leftover_table")
    out: dict[str, dict[str, dict[str, dict[str, Any]]]] = {}
    for w in world_order:
        for m in method_order:
            rows = [
                x for r in probed if r["world"] == w and r["method"] == m for x in r["leftover"]
            ]
            for q in sorted({x["level"] for x in rows}):
                at = [x for x in rows if x["level"] == q]
                both = [x for x in at if x.get("driven_rest_m") is not None]
                planned = sum(x["rest_route_m"] for x in both)
                cell = {
                    "n": len(at),
                    "length_m_mean": float(np.mean([x["length_m"] for x in at])),
                    "rest_route_m_mean": float(np.mean([x["rest_route_m"] for x in at])),
                    "driven_rest_m_mean": (
                        float(np.mean([x["driven_rest_m"] for x in both])) if both else None
                    ),
                    "driven_over_planned": (
                        sum(x["driven_rest_m"] for x in both) / planned if planned > 0 else None
                    ),
                }
                out.setdefault(w, {}).setdefault(m, {})[f"{q:g}"] = cell
    return out


def leftover_markdown(table: Mapping[str, Mapping[str, Mapping[str, Mapping[str, Any]]]]) -> str:
    """:func:`leftover_table` as markdown ("" when empty)."""
    if not table:
        return ""

    def f(x: float | None, fmt: str) -> str:
        return "-" if x is None else format(x, fmt)

    rows = [
        f"| {w} | {m} | {100 * float(q):.0f} % | {c['n']} | {c['length_m_mean']:.1f} m | "
        f"{c['rest_route_m_mean']:.1f} m | {f(c['driven_rest_m_mean'], '.1f')} m | "
        f"{f(c['driven_over_planned'], '.2f')} |"
        for w, ms in table.items()
        for m, lv in ms.items()
        for q, c in lv.items()
    ]
    return (
        "\nWhat each run left behind (`eval.leftover_at`): at each completeness level, the "
        "path driven so far, the clairvoyant rest (the oracle's route on the true map from "
        "the robot's state to the stop fraction) and the path the run then drove there, "
        "means over the runs that reached the level:\n\n"
        "| world | method | level | n | driven to it | clairvoyant rest, planned | "
        "rest, driven | driven / planned |\n|---|---|---|---|---|---|---|---|\n"
        + "\n".join(rows)
        + "\n"
    )


def paired_table(paired: Mapping[str, Mapping[str, Mapping[str, Any]]], baseline: str) -> str:
    """The markdown table of :func:`paired_ratios` ("" when there is nothing to pair)."""
    rows = [
        f"| {w} | {m} | {len(c['seeds'])} | {_fmt_se(c, 'time_ratio')} | "
        f"{_fmt_se(c, 'length_ratio')} |"
        for w, cells in paired.items()
        for m, c in cells.items()
    ]
    if not rows:
        return ""
    return (
        f"\nPer-seed ratios to {baseline} (each run over {baseline}'s run of the same world "
        "and seed, seeds where both reached 93 %), mean ± standard error:\n\n"
        "| world | method | seeds | time ratio | length ratio |\n|---|---|---|---|---|\n"
        + "\n".join(rows)
        + "\n"
    )


def _fmt_se(cell: Mapping[str, Any], key: str) -> str:
    mean, se = cell.get(f"{key}_mean"), cell.get(f"{key}_se")
    if mean is None:
        return "—"
    return f"{mean:.2f}" if se is None else f"{mean:.2f} ± {se:.2f}"


# ---------------------------------------------------------------------- CLI
def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``maslam bench explore`` to the app."""

    @bench_app.command("explore")
    def bench_explore(
        worlds: Annotated[
            str,
            typer.Option(
                help="comma-separated built-in world names, world files, or folders "
                "(each folder: the .json / .yaml world files in it)"
            ),
        ] = ",".join(DEFAULT_WORLDS),
        seeds: Annotated[str, typer.Option(help="seeds: a range '0-4' or a list '0,1,2'")] = (
            DEFAULT_SEEDS
        ),
        methods: Annotated[
            str,
            typer.Option(
                help="comma-separated explorers; the first is the baseline; "
                "NAME@WEIGHTS runs an explorer with its own weights file (ma-slam@runs/x/model.zip)"
            ),
        ] = ",".join(DEFAULT_METHODS),
        mode: Annotated[str, typer.Option(help="physics or fast")] = "physics",
        workers: Annotated[int, typer.Option(help="runs side by side (processes)")] = 1,
        out: Annotated[Path, typer.Option(help="output folder")] = DEFAULT_OUT,
        max_time: Annotated[
            float | None, typer.Option(help="robot-time limit of each run (s)")
        ] = None,
        stop_at: Annotated[
            float | None,
            typer.Option(
                help="end each run at this completeness (>= 0.93, e.g. 0.93: a fraction "
                "of the wall time); default: run to the natural stop or the time limit"
            ),
        ] = None,
        resume: Annotated[
            bool,
            typer.Option(
                "--resume/--no-resume",
                help="read the runs whose metrics.json exists instead of running them again",
            ),
        ] = True,
        config: Annotated[Path | None, typer.Option("--config", "-c", help="YAML config")] = None,
    ) -> None:
        """Exploration methods x worlds x seeds: time and length to 93 %, ratios to the first.

        Each run goes to OUT/<method>/<world>-<seed>/; OUT/summary.json and OUT/results.md
        get the aggregate. Prints the markdown table, then one JSON object as the last line.
        """
        summary = run_bench_explore(
            worlds=parse_names(worlds, "worlds"),
            seeds=parse_seeds(seeds),
            methods=parse_names(methods, "methods"),
            mode=mode,
            workers=workers,
            out=out,
            max_time_s=max_time,
            resume=resume,
            config=config,
            stop_at=stop_at,
        )
        typer.echo(results_table(summary["aggregate"]), nl=False)
        typer.echo(dumps(compact_aggregate(summary["aggregate"], mode=mode)))
