"""How a run drove its path: its legs by how they ended, and how much it turned.

Two explorers with the same path length to 93 % can get there very differently: one in
many short legs with a turn in place before each, the other in a few long legs, some
broken off when a wall shows up on the way. :func:`drive_stats` reads a finished run's
``paths.csv`` (one row per followed path, :mod:`maslam.eval.explore`) and its
``trajectory_ground_truth.tum`` and splits the path driven up to a given length (the
run's length to 93 %) into:

* the metres driven on legs that ended each way (``arrived``, ``target_explored``: the
  target retired on the way, ``blocked_replan``: a wall on the path ahead, ``other``:
  the rest, e.g. the leg a run ended in), and how many legs; what was driven outside
  every leg (turning to face the next target, backing off a wall) is ``between_m``;
* the robot's total heading change (rad, the sum of absolute yaw steps of the true
  trajectory) and the part of it turned in place (while moving slower than
  ``IN_PLACE_M_S``). A 180-degree lidar sees new space by turning, which costs time but
  no path length.

:func:`drive_table` pools runs per world and method; ``maslam bench explore`` writes it
to ``results.md`` and ``summary.json`` (``drive``). Reads files only: old run folders
work too.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maslam.eval.errors import EvalError

#: the path outcomes kept apart; every other outcome is pooled as ``other``
OUTCOMES = ("arrived", "target_explored", "blocked_replan")
#: below this translation speed (m/s) a heading change counts as turning in place
IN_PLACE_M_S = 0.05


def _legs(paths_csv: Path, upto_m: float) -> dict[str, dict[str, float]]:
    out = {k: {"n": 0, "driven_m": 0.0} for k in (*OUTCOMES, "other")}
    with paths_csv.open(newline="") as f:
        for row in csv.DictReader(f):
            start, end = float(row["start_length_m"]), float(row["end_length_m"])
            if start >= upto_m:
                break
            key = row["outcome"] if row["outcome"] in OUTCOMES else "other"
            out[key]["n"] += 1
            out[key]["driven_m"] += max(0.0, min(end, upto_m) - start)
    return out


def turning(poses_xyyaw: np.ndarray, times_s: np.ndarray, upto_m: float) -> tuple[float, float]:
    """(total, in place) heading change in rad of a planar trajectory ``(N, 3)`` (m,
    rad) sampled at ``times_s`` (s), up to the point where its path length reaches
    ``upto_m`` (m). A step turns in place when its translation speed is below
    :data:`IN_PLACE_M_S`."""
    p = np.asarray(poses_xyyaw, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(times_s, dtype=np.float64).reshape(-1)
    if len(p) != len(t):
        raise EvalError(f"turning: {len(p)} poses but {len(t)} times")
    if len(p) < 2:
        return 0.0, 0.0
    ds = np.hypot(*np.diff(p[:, :2], axis=0).T)
    # the steps up to and including the one whose end reaches upto_m
    k = int(np.searchsorted(np.cumsum(ds), upto_m, side="left")) + 2
    dyaw = np.abs(np.angle(np.exp(1j * np.diff(p[:k, 2]))))
    dt = np.maximum(np.diff(t[:k]), 1e-9)
    slow = ds[: k - 1] / dt < IN_PLACE_M_S
    return float(dyaw.sum()), float(dyaw[slow].sum())


def drive_stats(run_dir: str | Path, upto_m: float | None) -> dict[str, Any] | None:
    """One run's legs by outcome and its turning, up to path length ``upto_m`` (m; None:
    the whole run). None when ``paths.csv`` or the ground-truth trajectory is missing
    or unreadable (a run written before they existed)."""
    from maslam.slam.errors import MaslamError
    from maslam.slam.readers import read_tum

    d = Path(run_dir)
    limit = math.inf if upto_m is None else float(upto_m)
    try:
        legs = _legs(d / "paths.csv", limit)
        traj = read_tum(d / "trajectory_ground_truth.tum")
    except (OSError, ValueError, KeyError, MaslamError):
        return None
    total, in_place = turning(traj.poses, traj.times_ns * 1e-9, limit)
    length = float(np.hypot(*np.diff(traj.poses[:, :2], axis=0).T).sum())
    on_legs = sum(v["driven_m"] for v in legs.values())
    return {
        "legs": legs,
        # driven outside every leg (turning to face a target, backing off a wall)
        "between_m": max(0.0, min(length, limit) - on_legs),
        "turn_rad": total,
        "turn_in_place_rad": in_place,
    }


def drive_table(
    runs: Sequence[Mapping[str, Any]],
    methods: Sequence[str] | None = None,
    worlds: Sequence[str] | None = None,
) -> dict[str, dict[str, dict[str, Any]]]:
    """Per world and method, means per run over the runs with a ``drive`` record
    (:func:`drive_stats`): ``n`` runs, per outcome the legs (``legs_<o>``) and metres
    driven on them (``driven_m_<o>``), ``between_m``, ``turn_rad`` and ``turn_in_place_rad``. Empty
    when no run has one."""
    have = [r for r in runs if r.get("drive")]
    if not have:
        return {}
    method_order = list(methods) if methods else list(dict.fromkeys(r["method"] for r in have))
    world_order = list(worlds) if worlds else list(dict.fromkeys(r["world"] for r in have))
    table: dict[str, dict[str, dict[str, Any]]] = {}
    for w in world_order:
        for m in method_order:
            group = [r["drive"] for r in have if r["world"] == w and r["method"] == m]
            if not group:
                continue
            cell: dict[str, Any] = {"n": len(group)}
            for o in (*OUTCOMES, "other"):
                cell[f"legs_{o}"] = float(np.mean([g["legs"][o]["n"] for g in group]))
                cell[f"driven_m_{o}"] = float(np.mean([g["legs"][o]["driven_m"] for g in group]))
            cell["between_m"] = float(np.mean([g.get("between_m", 0.0) for g in group]))
            cell["turn_rad"] = float(np.mean([g["turn_rad"] for g in group]))
            cell["turn_in_place_rad"] = float(np.mean([g["turn_in_place_rad"] for g in group]))
            table.setdefault(w, {})[m] = cell
    return table


def drive_markdown(table: Mapping[str, Mapping[str, Mapping[str, Any]]]) -> str:
    """:func:`drive_table` as a markdown section ("" when empty)."""
    if not table:
        return ""
    lines = [
        "\nHow the path to 93 % was driven (the whole run where it never got there), "
        "means per run: metres on legs that arrived / had their target retired on the way "
        "/ ended in a blocked re-plan / ended otherwise (legs in brackets), between legs, and the "
        "robot's heading change, in all and in place:\n",
        "| world | method | runs | arrived | target retired | blocked re-plan | other "
        "| between | turned (rad) | in place (rad) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for w, per in table.items():
        for m, c in per.items():
            legs = " | ".join(
                f"{c[f'driven_m_{o}']:.1f} m ({c[f'legs_{o}']:.1f})" for o in (*OUTCOMES, "other")
            )
            lines.append(
                f"| {w} | {m} | {c['n']} | {legs} | {c['between_m']:.1f} m | {c['turn_rad']:.0f} "
                f"| {c['turn_in_place_rad']:.0f} |"
            )
    return "\n".join(lines) + "\n"
