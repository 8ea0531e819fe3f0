"""Seeded procedural office-like floor plans, and the recipe of the built-in worlds.

A building rectangle is split recursively (binary space partition) into rooms and
corridors; walls run along every split line and the outline. Doors (0.8-1.2 m wide)
join adjacent leaves along a random spanning tree (so every room is reachable), plus
extra doors that close loops and doors from corridors into most rooms. Clutter (desks,
cabinets, columns, partitions) is placed so that every gap to other solids is wider
than the robot, which keeps the reachable space connected. All wall faces lie on the
0.1 m grid, so the ground-truth grid and the pybullet bodies have the same geometry.

The size is searched: the building is rescaled until the *computed* explorable area
is within a few percent of ``target_area_m2``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.sim.errors import SimError
from maslam.sim.worlds import (
    DEFAULT_RESOLUTION_M,
    DEFAULT_ROBOT_RADIUS_M,
    DEFAULT_WALL_THICKNESS_M,
    World,
    WorldError,
    make_world,
    rasterise_vector_world,
)

log = logging.getLogger(__name__)

Q = 0.1  # geometry quantum (m): every wall face lies on this grid


def _q(v: float) -> float:
    return round(round(v / Q) * Q, 4)


@dataclass(frozen=True)
class Flavour:
    """Layout parameters of one kind of building (lengths in m)."""

    aspect: float = 1.3  # building width / height
    min_room: float = 3.0  # smallest room side
    max_leaf_area: float = 45.0  # leaves larger than this are split further
    stop_prob: float = 0.15  # chance to keep a splittable leaf whole (a hall)
    corridor_depths: tuple[int, ...] = (0,)  # split depths that cut a corridor
    corridor_prob: float = 1.0
    corridor_width: tuple[float, float] = (1.6, 2.2)
    loop_door_prob: float = 0.25  # extra door between adjacent rooms
    corridor_door_prob: float = 0.9  # door from a corridor into an adjacent room
    clutter_per_m2: float = 0.03  # obstacles per m^2 of room area
    min_gap: float = 1.0  # smallest gap between solids (m)
    partitions_per_m2: float = 0.0  # free-standing partition walls per m^2
    column_prob: float = 0.3  # share of clutter that are round columns
    free_fraction: float = 0.85  # first guess of explorable / building area


FLAVOURS: dict[str, Flavour] = {
    # env1: training world, complex room layout with obstacles
    "rooms": Flavour(
        aspect=1.35, min_room=3.0, max_leaf_area=42.0, stop_prob=0.2, clutter_per_m2=0.035
    ),
    # env2: long narrow corridors (>= 1.2 m), rooms along them
    "corridors": Flavour(
        aspect=3.2,
        min_room=2.4,
        max_leaf_area=18.0,
        stop_prob=0.05,
        corridor_depths=(0, 1, 2, 3, 4),
        corridor_prob=1.0,
        corridor_width=(1.2, 1.5),
        loop_door_prob=0.05,
        corridor_door_prob=0.35,
        clutter_per_m2=0.008,
        free_fraction=0.75,
    ),
    # env3: dense obstacles and intricate passages in large halls
    "dense": Flavour(
        aspect=1.2,
        min_room=5.0,
        max_leaf_area=150.0,
        stop_prob=0.3,
        corridor_depths=(),
        loop_door_prob=0.5,
        clutter_per_m2=0.13,
        min_gap=0.75,
        partitions_per_m2=0.012,
        column_prob=0.35,
        free_fraction=0.75,
    ),
    # env4: clustered small rooms
    "clustered": Flavour(
        aspect=1.25,
        min_room=2.5,
        max_leaf_area=13.0,
        stop_prob=0.03,
        corridor_depths=(0, 1),
        corridor_prob=0.9,
        corridor_width=(1.4, 1.8),
        loop_door_prob=0.3,
        corridor_door_prob=0.6,
        clutter_per_m2=0.015,
        free_fraction=0.8,
    ),
}

# The built-in worlds: (flavour, seed, target explorable area m^2, description).
BUILTIN_RECIPES: dict[str, tuple[str, int, float, str]] = {
    "env1": ("rooms", 1, 505.0, "training world: complex room layout with obstacles"),
    "env2": ("corridors", 2, 470.0, "long narrow corridors (>= 1.2 m) with rooms"),
    "env3": ("dense", 3, 460.0, "dense obstacles and intricate passages"),
    "env4": ("clustered", 4, 450.0, "clustered small rooms"),
}


@dataclass
class _Leaf:
    x0: float
    y0: float
    x1: float
    y1: float
    corridor: bool = False

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0


@dataclass
class _Layout:
    leaves: list[_Leaf] = field(default_factory=list)
    lines: list[tuple[str, float, float, float]] = field(default_factory=list)  # o, c, lo, hi


def _split(rng: np.random.Generator, lay: _Layout, leaf: _Leaf, depth: int, fl: Flavour) -> None:
    vertical = leaf.w > leaf.h if abs(leaf.w - leaf.h) > 1.0 else bool(rng.random() < 0.5)
    length = leaf.w if vertical else leaf.h
    lo = leaf.x0 if vertical else leaf.y0
    want_corr = depth in fl.corridor_depths and rng.random() < fl.corridor_prob
    cw = _q(rng.uniform(*fl.corridor_width)) + DEFAULT_WALL_THICKNESS_M  # centre-line gap
    if want_corr and length >= 2 * fl.min_room + cw + 0.4:
        a = _q(rng.uniform(lo + fl.min_room, lo + length - fl.min_room - cw))
        b = _q(a + cw)
        for c in (a, b):
            _add_line(lay, leaf, vertical, c)
        if vertical:
            parts = [
                _Leaf(leaf.x0, leaf.y0, a, leaf.y1),
                _Leaf(b, leaf.y0, leaf.x1, leaf.y1),
            ]
            lay.leaves.append(_Leaf(a, leaf.y0, b, leaf.y1, corridor=True))
        else:
            parts = [
                _Leaf(leaf.x0, leaf.y0, leaf.x1, a),
                _Leaf(leaf.x0, b, leaf.x1, leaf.y1),
            ]
            lay.leaves.append(_Leaf(leaf.x0, a, leaf.x1, b, corridor=True))
        for p in parts:
            _recurse(rng, lay, p, depth + 1, fl)
        return
    if length < 2 * fl.min_room:
        lay.leaves.append(leaf)
        return
    c = _q(rng.uniform(lo + fl.min_room, lo + length - fl.min_room))
    _add_line(lay, leaf, vertical, c)
    if vertical:
        parts = [_Leaf(leaf.x0, leaf.y0, c, leaf.y1), _Leaf(c, leaf.y0, leaf.x1, leaf.y1)]
    else:
        parts = [_Leaf(leaf.x0, leaf.y0, leaf.x1, c), _Leaf(leaf.x0, c, leaf.x1, leaf.y1)]
    for p in parts:
        _recurse(rng, lay, p, depth + 1, fl)


def _recurse(rng: np.random.Generator, lay: _Layout, leaf: _Leaf, depth: int, fl: Flavour) -> None:
    area = leaf.w * leaf.h
    if max(leaf.w, leaf.h) < 2 * fl.min_room:
        lay.leaves.append(leaf)
        return
    if depth not in fl.corridor_depths:
        if area <= fl.max_leaf_area:
            lay.leaves.append(leaf)
            return
        if area <= 3 * fl.max_leaf_area and rng.random() < fl.stop_prob:
            lay.leaves.append(leaf)  # a hall
            return
    _split(rng, lay, leaf, depth, fl)


def _add_line(lay: _Layout, leaf: _Leaf, vertical: bool, c: float) -> None:
    if vertical:
        lay.lines.append(("v", c, leaf.y0, leaf.y1))
    else:
        lay.lines.append(("h", c, leaf.x0, leaf.x1))


def _shared_edges(
    leaves: list[_Leaf], min_len: float
) -> list[tuple[int, int, str, float, float, float]]:
    out = []
    eps = 1e-6
    for a in range(len(leaves)):
        la = leaves[a]
        for b in range(a + 1, len(leaves)):
            lb = leaves[b]
            for o, ca, cb, lo, hi in (
                ("v", la.x1, lb.x0, max(la.y0, lb.y0), min(la.y1, lb.y1)),
                ("v", la.x0, lb.x1, max(la.y0, lb.y0), min(la.y1, lb.y1)),
                ("h", la.y1, lb.y0, max(la.x0, lb.x0), min(la.x1, lb.x1)),
                ("h", la.y0, lb.y1, max(la.x0, lb.x0), min(la.x1, lb.x1)),
            ):
                if abs(ca - cb) < eps and hi - lo >= min_len:
                    out.append((a, b, o, ca, lo, hi))
    return out


def _cut_lines(
    lines: list[tuple[str, float, float, float]],
    doors: list[tuple[str, float, float, float]],
    t: float,
) -> list[list[float]]:
    segs: list[list[float]] = []
    for o, c, lo, hi in lines:
        gaps = sorted(
            (a, b) for (od, cd, a, b) in doors if od == o and abs(cd - c) < 1e-6 and lo <= a < hi
        )
        pieces = []
        s = lo
        for a, b in gaps:
            e = a - t / 2
            if e > s + 1e-6:
                pieces.append((s, e))
            s = b + t / 2
        if hi > s + 1e-6:
            pieces.append((s, hi))
        for p0, p1 in pieces:
            if o == "v":
                segs.append([c, _q(p0), c, _q(p1)])
            else:
                segs.append([_q(p0), c, _q(p1), c])
    return segs


class _Forbidden:
    """A coarse raster of where no new solid may go (existing solids dilated by the gap)."""

    def __init__(self, x0: float, y0: float, x1: float, y1: float, res: float = 0.1) -> None:
        self.x0, self.y0, self.res = x0, y0, res
        self.a = np.zeros((math.ceil((y1 - y0) / res) + 1, math.ceil((x1 - x0) / res) + 1), bool)

    def _idx(self, bx0: float, by0: float, bx1: float, by1: float) -> tuple[slice, slice]:
        i0 = max(math.floor((bx0 - self.x0) / self.res), 0)
        i1 = min(math.ceil((bx1 - self.x0) / self.res), self.a.shape[1])
        j0 = max(math.floor((by0 - self.y0) / self.res), 0)
        j1 = min(math.ceil((by1 - self.y0) / self.res), self.a.shape[0])
        return slice(j0, j1), slice(i0, i1)

    def free(self, bx0: float, by0: float, bx1: float, by1: float) -> bool:
        return not bool(self.a[self._idx(bx0, by0, bx1, by1)].any())

    def mark(self, bx0: float, by0: float, bx1: float, by1: float, gap: float) -> None:
        self.a[self._idx(bx0 - gap, by0 - gap, bx1 + gap, by1 + gap)] = True


def _layout(
    rng: np.random.Generator,
    width: float,
    height: float,
    fl: Flavour,
    door_range: tuple[float, float],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    t = DEFAULT_WALL_THICKNESS_M
    W, H = _q(width), _q(height)
    lay = _Layout()
    lay.lines += [("h", 0.0, 0.0, W), ("h", H, 0.0, W), ("v", 0.0, 0.0, H), ("v", W, 0.0, H)]
    _recurse(rng, lay, _Leaf(0.0, 0.0, W, H), 0, fl)
    margin = t / 2 + 0.2
    edges = _shared_edges(lay.leaves, door_range[1] + 2 * margin)
    order = rng.permutation(len(edges))
    parent = list(range(len(lay.leaves)))

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    doors: list[tuple[str, float, float, float]] = []
    for e in order:
        a, b, o, c, lo, hi = edges[int(e)]
        ra, rb = find(a), find(b)
        corr = lay.leaves[a].corridor or lay.leaves[b].corridor
        if ra != rb:
            parent[ra] = rb
            take = True
        else:
            take = rng.random() < (fl.corridor_door_prob if corr else fl.loop_door_prob)
        if not take:
            continue
        # the rounding can make the door as wide as the shared wall allows, or a little
        # wider, and the centre's range empty by a rounding error
        d = min(_q(rng.uniform(*door_range)), hi - lo - 2 * margin)
        c_lo, c_hi = lo + margin + d / 2, hi - margin - d / 2
        centre = _q(rng.uniform(c_lo, max(c_lo, c_hi)))
        doors.append((o, c, _q(centre - d / 2), _q(centre - d / 2 + d)))
        if corr and hi - lo > 12.0 and rng.random() < 0.5:
            # long corridor walls get a second door into a big room
            centre2 = _q(rng.uniform(lo + margin + d / 2, hi - margin - d / 2))
            if abs(centre2 - centre) > d + 2 * margin:
                doors.append((o, c, _q(centre2 - d / 2), _q(centre2 - d / 2 + d)))
    roots = {find(k) for k in range(len(lay.leaves))}
    if len(roots) != 1:
        raise SimError("floor-plan generator produced disconnected rooms")
    segs = _cut_lines(lay.lines, doors, t)

    # start: the middle of the largest corridor (or of the largest room)
    corridors = [lf for lf in lay.leaves if lf.corridor]
    pool = corridors or lay.leaves
    sl = max(pool, key=lambda lf: lf.w * lf.h)
    start = np.array(
        [
            _q((sl.x0 + sl.x1) / 2) + 0.05,
            _q((sl.y0 + sl.y1) / 2) + 0.05,
            0.0 if sl.w >= sl.h else math.pi / 2,
        ]
    )

    forb = _Forbidden(-1.0, -1.0, W + 1.0, H + 1.0)
    for s in segs:
        forb.mark(
            min(s[0], s[2]) - t / 2,
            min(s[1], s[3]) - t / 2,
            max(s[0], s[2]) + t / 2,
            max(s[1], s[3]) + t / 2,
            fl.min_gap,
        )
    for o, c, a, b in doors:  # keep door approaches open
        if o == "v":
            forb.mark(c - 0.6, a, c + 0.6, b, 0.0)
        else:
            forb.mark(a, c - 0.6, b, c + 0.6, 0.0)
    forb.mark(start[0] - 1.0, start[1] - 1.0, start[0] + 1.0, start[1] + 1.0, 0.0)

    boxes: list[list[float]] = []
    circles: list[list[float]] = []
    rooms = [lf for lf in lay.leaves if not lf.corridor]
    for lf in rooms:
        area = lf.w * lf.h
        n_part = rng.poisson(fl.partitions_per_m2 * area)
        for _ in range(n_part * 6):
            if n_part <= 0:
                break
            ln = _q(rng.uniform(1.5, min(5.0, max(lf.w, lf.h) - 2 * fl.min_gap)))
            if ln <= 0.5:
                break
            if rng.random() < 0.5:
                sx, sy = ln, t
            else:
                sx, sy = t, ln
            if _try_place_box(rng, forb, lf, sx, sy, boxes, fl.min_gap):
                n_part -= 1
        n = rng.poisson(fl.clutter_per_m2 * area)
        placed, tries = 0, 0
        while placed < n and tries < 30 * max(n, 1):
            tries += 1
            if rng.random() < fl.column_prob:
                r = _q(rng.uniform(0.15, 0.35))
                cx = _q(rng.uniform(lf.x0 + r, lf.x1 - r))
                cy = _q(rng.uniform(lf.y0 + r, lf.y1 - r))
                if forb.free(cx - r, cy - r, cx + r, cy + r):
                    circles.append([cx, cy, r])
                    forb.mark(cx - r, cy - r, cx + r, cy + r, fl.min_gap)
                    placed += 1
            else:
                sx, sy = _q(rng.uniform(0.4, 1.8)), _q(rng.uniform(0.4, 1.0))
                if rng.random() < 0.5:
                    sx, sy = sy, sx
                if _try_place_box(rng, forb, lf, sx, sy, boxes, fl.min_gap):
                    placed += 1
    return (
        np.asarray(segs, dtype=np.float64).reshape(-1, 4),
        np.asarray(boxes, dtype=np.float64).reshape(-1, 5),
        np.asarray(circles, dtype=np.float64).reshape(-1, 3),
        start,
    )


def _try_place_box(
    rng: np.random.Generator,
    forb: _Forbidden,
    lf: _Leaf,
    sx: float,
    sy: float,
    boxes: list[list[float]],
    gap: float,
) -> bool:
    if sx >= lf.w or sy >= lf.h:
        return False
    bx0 = _q(rng.uniform(lf.x0, lf.x1 - sx))
    by0 = _q(rng.uniform(lf.y0, lf.y1 - sy))
    bx1, by1 = _q(bx0 + sx), _q(by0 + sy)
    if not forb.free(bx0, by0, bx1, by1):
        return False
    boxes.append([round((bx0 + bx1) / 2, 4), round((by0 + by1) / 2, 4), sx, sy, 0.0])
    forb.mark(bx0, by0, bx1, by1, gap)
    return True


def generate_office(
    seed: int,
    target_area_m2: float = 480.0,
    *,
    flavour: str = "rooms",
    name: str | None = None,
    resolution: float = DEFAULT_RESOLUTION_M,
    robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M,
    door_width_m: tuple[float, float] = (0.8, 1.2),
    tolerance: float = 0.04,
    max_iter: int = 10,
) -> World:
    """An office-like floor plan whose computed explorable area is close to the target.

    ``flavour`` is one of :data:`FLAVOURS` (``rooms``, ``corridors``, ``dense``,
    ``clustered``). The same arguments always give the same world. The building is
    rescaled up to ``max_iter`` times until the explorable area is within
    ``tolerance`` (relative) of ``target_area_m2``; the closest layout is returned.
    """
    if flavour not in FLAVOURS:
        raise SimError(f"unknown floor-plan flavour {flavour!r}; use one of {', '.join(FLAVOURS)}")
    if not target_area_m2 >= 20.0:
        raise SimError(f"target area must be >= 20 m^2, got {target_area_m2}")
    lo_d, hi_d = door_width_m
    if not 0.6 <= lo_d <= hi_d:
        raise SimError(f"door widths must satisfy 0.6 <= min <= max, got {door_width_m}")
    fl = FLAVOURS[flavour]
    scale = math.sqrt(target_area_m2 / fl.free_fraction)
    best: tuple[float, World] | None = None
    for it in range(max_iter):
        rng = np.random.default_rng([seed, it])
        width, height = scale * math.sqrt(fl.aspect), scale / math.sqrt(fl.aspect)
        segs, boxes, circles, start = _layout(rng, width, height, fl, (lo_d, hi_d))
        grid = rasterise_vector_world(segs, DEFAULT_WALL_THICKNESS_M, boxes, circles, resolution)
        wname = name or f"office-{flavour}-{seed}"
        try:
            world = make_world(
                wname,
                grid,
                start=start,
                robot_radius_m=robot_radius_m,
                segments=segs,
                wall_thickness_m=DEFAULT_WALL_THICKNESS_M,
                boxes=boxes,
                circles=circles,
                source=f"generator:{flavour}:{seed}",
            )
        except WorldError as e:  # pragma: no cover - start squeezed by clutter
            log.debug("generator attempt %d rejected: %s", it, e)
            continue
        area = world.explorable_area_m2
        err = abs(area - target_area_m2) / target_area_m2
        world.meta["generator"] = {
            "function": "maslam.sim.generator.generate_office",
            "seed": seed,
            "flavour": flavour,
            "target_area_m2": target_area_m2,
            "iteration": it,
        }
        if best is None or err < best[0]:
            best = (err, world)
        if err <= tolerance:
            break
        scale *= math.sqrt(target_area_m2 / max(area, 1.0))
    if best is None:
        raise SimError(f"generator found no valid layout for seed {seed}")
    return best[1]


def generate_builtin(name: str) -> World:
    """The built-in world ``name`` from its recipe in :data:`BUILTIN_RECIPES`."""
    flavour, seed, target, desc = BUILTIN_RECIPES[name]
    w = generate_office(seed, target, flavour=flavour, name=name)
    w.meta["description"] = desc
    return w


def write_builtin_worlds(folder: str | Path | None = None) -> dict[str, Any]:
    """Regenerate ``sim/worlds/env*.yaml``; returns ``{name: explorable area m^2}``."""
    from maslam.sim.worlds import WORLDS_DIR, save_world

    out = Path(folder) if folder is not None else WORLDS_DIR
    areas: dict[str, Any] = {}
    for name in BUILTIN_RECIPES:
        w = generate_builtin(name)
        save_world(w, out / f"{name}.yaml")
        areas[name] = round(w.explorable_area_m2, 1)
    return areas
