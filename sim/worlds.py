"""Worlds: the built-in floor plans, our world file format and loaders for real floor plans.

A :class:`World` is a ground-truth :class:`~maslam.slam.grid.OccupancyGrid` (walls and
obstacles 100, free space 0, outside the building -1), a start pose, the robot footprint
radius and the *explorable area*: the free cells the robot's footprint can cover when it
drives from the start pose (see :func:`explorable_mask`).

Sources accepted by :func:`load_world`:

* a built-in name (``env1`` .. ``env4``, shipped as YAML files in ``sim/worlds/``);
* our world file (``.yaml``/``.yml``/``.json``; format in ``docs/sim.md``);
* a HouseExpo JSON (``verts`` polygon of free space, metres);
* a ROS map_server YAML (``image``, ``resolution``, ``origin``, ...);
* a PGM/PNG image (dark = occupied, 205 grey = unknown) with ``resolution`` in m/px;
* an occupancy ``.npy`` array with ``resolution`` (KTH convention: 0 = wall, 254 = free).

Every problem with the input raises :class:`~maslam.sim.errors.WorldError` with one
line that starts with the file (or world name) and says what is wrong.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from maslam.sim.errors import WorldError
from maslam.slam.errors import InputError
from maslam.slam.grid import OccupancyGrid

log = logging.getLogger(__name__)

BUILTIN_WORLDS: tuple[str, ...] = ("env1", "env2", "env3", "env4")
WORLDS_DIR = Path(__file__).resolve().parent / "worlds"
WORLD_FORMAT = "maslam-world/1"

DEFAULT_RESOLUTION_M = 0.1
DEFAULT_ROBOT_RADIUS_M = 0.25
DEFAULT_WALL_THICKNESS_M = 0.2
GRID_MARGIN_M = 1.0
WALL_HEIGHT_M = 1.0

OCC = 100
FREE = 0
UNKNOWN = -1


@dataclass(eq=False)
class World:
    """A simulation world: ground truth grid, start pose and explorable area.

    ``start`` is ``[x, y, yaw]`` (m, rad) in the grid's world frame. ``explorable_mask``
    has ``grid.data``'s shape. ``segments`` ``(M, 4)`` are wall centre lines
    ``[x0, y0, x1, y1]`` (m) of thickness ``wall_thickness_m`` with square caps (each end
    extended by half the thickness); ``boxes`` ``(K, 5)`` ``[cx, cy, sx, sy, yaw]`` and
    ``circles`` ``(C, 3)`` ``[cx, cy, r]`` are the obstacles. Worlds read from raster maps
    have no vector geometry; :meth:`solid_boxes` then covers the occupied cells with boxes.
    """

    name: str
    grid: OccupancyGrid
    start: NDArray[np.float64]
    explorable_mask: NDArray[np.bool_]
    explorable_area_m2: float
    robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M
    segments: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 4)))
    wall_thickness_m: float = DEFAULT_WALL_THICKNESS_M
    boxes: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 5)))
    circles: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    source: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    _clearance: NDArray[np.float64] | None = field(default=None, repr=False)
    _solid: NDArray[np.float64] | None = field(default=None, repr=False)

    @property
    def has_vector_geometry(self) -> bool:
        return len(self.segments) > 0 or len(self.boxes) > 0 or len(self.circles) > 0

    @property
    def clearance_m(self) -> NDArray[np.float64]:
        """Per cell: distance (m) from the cell centre to the nearest non-free cell edge."""
        if self._clearance is None:
            self._clearance = clearance_map(self.grid)
        return self._clearance

    def solid_boxes(self) -> NDArray[np.float64]:
        """All solid geometry as boxes ``(K, 5)`` ``[cx, cy, sx, sy, yaw]`` (m, rad).

        Vector worlds: one box per wall segment plus the box obstacles (circles are
        separate). Raster worlds: occupied cells merged into axis-aligned rectangles.
        """
        if self._solid is None:
            if self.has_vector_geometry:
                self._solid = np.concatenate(
                    [segments_to_boxes(self.segments, self.wall_thickness_m), self.boxes]
                )
            else:
                self._solid = grid_to_boxes(self.grid)
        return self._solid

    def is_free_pose(self, xy: ArrayLike) -> bool:
        """True when a robot centred at ``xy`` (m) does not touch any non-free cell."""
        ij = self.grid.world_to_cell(np.asarray(xy, dtype=np.float64)[:2])[0]
        if not self.grid.in_bounds(ij[None])[0]:
            return False
        return bool(self.clearance_m[ij[1], ij[0]] >= self.robot_radius_m)


# ----------------------------------------------------------------------------- analysis
def clearance_map(grid: OccupancyGrid) -> NDArray[np.float64]:
    """Distance (m) of every cell centre to the nearest edge of a non-free cell (0 off free)."""
    free = grid.free_mask()
    padded = np.pad(free, 1, constant_values=False)
    d = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
    return np.where(free, (d - 0.5) * grid.resolution, 0.0)


def explorable_mask(
    grid: OccupancyGrid,
    start: ArrayLike,
    robot_radius_m: float,
    *,
    where: str = "world",
    clearance: NDArray[np.float64] | None = None,
) -> NDArray[np.bool_]:
    """Free cells that the robot's footprint covers on its way from ``start``.

    The robot centre may stand on free cells whose clearance is at least the footprint
    radius (the configuration space); the reachable part of that space is the
    8-connected component of the start cell, and the explorable cells are the free
    cells within one radius of a reachable centre. Raises WorldError naming ``where``
    when the start is outside the map, inside a wall, in unknown space or too tight.
    """
    start = np.asarray(start, dtype=np.float64).reshape(-1)
    ij = grid.world_to_cell(start[:2])[0]
    sx, sy = float(start[0]), float(start[1])
    if not grid.in_bounds(ij[None])[0]:
        raise WorldError(f"{where}: start ({sx:.2f}, {sy:.2f}) lies outside the map")
    i, j = int(ij[0]), int(ij[1])
    v = int(grid.data[j, i])
    if v >= grid.occupied_threshold:
        raise WorldError(f"{where}: start ({sx:.2f}, {sy:.2f}) lies inside a wall or obstacle")
    if v < 0:
        raise WorldError(
            f"{where}: start ({sx:.2f}, {sy:.2f}) lies in unknown space (outside the building)"
        )
    clr = clearance_map(grid) if clearance is None else clearance
    cspace = clr >= robot_radius_m
    if not cspace[j, i]:
        raise WorldError(
            f"{where}: no free space around the start ({sx:.2f}, {sy:.2f}): clearance "
            f"{clr[j, i]:.2f} m < robot radius {robot_radius_m:.2f} m"
        )
    labels, _ = ndimage.label(cspace, structure=np.ones((3, 3), dtype=bool))
    reach = labels == labels[j, i]
    d = ndimage.distance_transform_edt(~reach) * grid.resolution
    return grid.free_mask() & (d <= robot_radius_m + 0.5 * grid.resolution)


def auto_start(
    grid: OccupancyGrid, robot_radius_m: float, *, where: str = "world"
) -> NDArray[np.float64]:
    """A deterministic start pose: the most open cell of the largest reachable region."""
    clr = clearance_map(grid)
    cspace = clr >= robot_radius_m
    labels, n = ndimage.label(cspace, structure=np.ones((3, 3), dtype=bool))
    if n == 0:
        raise WorldError(
            f"{where}: no free space wide enough for a robot of radius {robot_radius_m:.2f} m"
        )
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    big = labels == int(np.argmax(sizes))
    k = int(np.argmax(np.where(big, clr, -1.0)))
    j, i = divmod(k, grid.width)
    xy = grid.cell_to_world([[i, j]])[0]
    return np.array([xy[0], xy[1], 0.0])


def make_world(
    name: str,
    grid: OccupancyGrid,
    *,
    start: ArrayLike | None = None,
    robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M,
    where: str | None = None,
    **extra: Any,
) -> World:
    """Wrap a ground-truth grid into a :class:`World` (choosing a start when none given)."""
    where = where or name
    if not (math.isfinite(robot_radius_m) and robot_radius_m > 0):
        raise WorldError(f"{where}: robot radius must be > 0 m, got {robot_radius_m}")
    if start is None:
        start_arr = auto_start(grid, robot_radius_m, where=where)
    else:
        start_arr = np.asarray(start, dtype=np.float64).reshape(-1)
        if start_arr.shape == (2,):
            start_arr = np.array([start_arr[0], start_arr[1], 0.0])
        if start_arr.shape != (3,) or not np.all(np.isfinite(start_arr)):
            raise WorldError(f"{where}: start must be [x, y] or [x, y, yaw], got {start}")
    clr = clearance_map(grid)
    mask = explorable_mask(grid, start_arr, robot_radius_m, where=where, clearance=clr)
    w = World(
        name=name,
        grid=grid,
        start=start_arr,
        explorable_mask=mask,
        explorable_area_m2=float(np.count_nonzero(mask)) * grid.cell_area_m2,
        robot_radius_m=float(robot_radius_m),
        **extra,
    )
    w._clearance = clr
    return w


# ---------------------------------------------------------------------- rasterisation
def segments_to_boxes(segments: NDArray[np.float64], thickness: float) -> NDArray[np.float64]:
    """Wall segments ``(M, 4)`` to boxes ``(M, 5)`` with square caps (length + thickness)."""
    s = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    if len(s) == 0:
        return np.zeros((0, 5))
    d = s[:, 2:] - s[:, :2]
    length = np.hypot(d[:, 0], d[:, 1])
    mid = 0.5 * (s[:, :2] + s[:, 2:])
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.column_stack([mid, length + thickness, np.full(len(s), thickness), yaw]).astype(
        np.float64
    )


def _cell_centres(
    origin: NDArray[np.float64], res: float, shape: tuple[int, int]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    h, w = shape
    xs = origin[0] + (np.arange(w) + 0.5) * res
    ys = origin[1] + (np.arange(h) + 0.5) * res
    return xs, ys


def _paint_box(
    occ: NDArray[np.bool_],
    xs: NDArray[np.float64],
    ys: NDArray[np.float64],
    box: NDArray[np.float64],
) -> None:
    cx, cy, sx, sy, yaw = (float(v) for v in box)
    c, s = math.cos(yaw), math.sin(yaw)
    hx = 0.5 * (abs(c) * sx + abs(s) * sy)
    hy = 0.5 * (abs(s) * sx + abs(c) * sy)
    i0, i1 = np.searchsorted(xs, [cx - hx, cx + hx])
    j0, j1 = np.searchsorted(ys, [cy - hy, cy + hy])
    if i0 >= i1 or j0 >= j1:
        return
    dx = xs[i0:i1][None, :] - cx
    dy = ys[j0:j1][:, None] - cy
    lx = c * dx + s * dy
    ly = -s * dx + c * dy
    eps = 1e-9
    occ[j0:j1, i0:i1] |= (np.abs(lx) < 0.5 * sx - eps) & (np.abs(ly) < 0.5 * sy - eps)


def _paint_circle(
    occ: NDArray[np.bool_],
    xs: NDArray[np.float64],
    ys: NDArray[np.float64],
    circ: NDArray[np.float64],
) -> None:
    cx, cy, r = (float(v) for v in circ)
    i0, i1 = np.searchsorted(xs, [cx - r, cx + r])
    j0, j1 = np.searchsorted(ys, [cy - r, cy + r])
    dx = xs[i0:i1][None, :] - cx
    dy = ys[j0:j1][:, None] - cy
    occ[j0:j1, i0:i1] |= dx * dx + dy * dy < r * r


def _outside_mask(nonsolid: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Non-solid cells 4-connected to the grid border (outside the building)."""
    labels, _ = ndimage.label(nonsolid)
    border = np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))
    border = border[border > 0]
    return np.isin(labels, border)


def rasterise_vector_world(
    segments: NDArray[np.float64],
    thickness: float,
    boxes: NDArray[np.float64],
    circles: NDArray[np.float64],
    resolution: float,
    free_space: list[NDArray[np.float64]] | None = None,
) -> OccupancyGrid:
    """Ground truth grid of a vector world: solid 100, inside 0, outside -1.

    A cell is solid when its centre lies strictly inside a wall box or obstacle. The
    inside is the union of ``free_space`` polygons when given, else every non-solid
    cell that is not connected to the border of the grid (which has a 1 m margin).
    """
    all_boxes = np.concatenate([segments_to_boxes(segments, thickness), boxes])
    pts = [np.zeros((0, 2))]
    for b in all_boxes:
        c, s = math.cos(b[4]), math.sin(b[4])
        hx = 0.5 * (abs(c) * b[2] + abs(s) * b[3])
        hy = 0.5 * (abs(s) * b[2] + abs(c) * b[3])
        pts.append(np.array([[b[0] - hx, b[1] - hy], [b[0] + hx, b[1] + hy]]))
    for c in circles:
        pts.append(np.array([[c[0] - c[2], c[1] - c[2]], [c[0] + c[2], c[1] + c[2]]]))
    for poly in free_space or []:
        pts.append(np.asarray(poly, dtype=np.float64).reshape(-1, 2))
    allp = np.concatenate(pts)
    if len(allp) == 0:
        raise WorldError("world has no walls, obstacles or free space")
    lo = np.floor((allp.min(axis=0) - GRID_MARGIN_M) / resolution) * resolution
    hi = allp.max(axis=0) + GRID_MARGIN_M
    w = math.ceil((hi[0] - lo[0]) / resolution - 1e-9)
    h = math.ceil((hi[1] - lo[1]) / resolution - 1e-9)
    if w * h > 40_000_000:
        raise WorldError(f"world too large for resolution {resolution} m ({w} x {h} cells)")
    origin = np.array([lo[0], lo[1], 0.0])
    xs, ys = _cell_centres(origin, resolution, (h, w))
    solid = np.zeros((h, w), dtype=bool)
    for b in all_boxes:
        _paint_box(solid, xs, ys, b)
    for c in circles:
        _paint_circle(solid, xs, ys, c)
    if free_space:
        from matplotlib.path import Path as MplPath

        gx, gy = np.meshgrid(xs, ys)
        centres = np.column_stack([gx.ravel(), gy.ravel()])
        inside = np.zeros(h * w, dtype=bool)
        for poly in free_space:
            inside |= MplPath(np.asarray(poly, dtype=np.float64)).contains_points(centres)
        inside = inside.reshape(h, w)
    else:
        inside = ~solid & ~_outside_mask(~solid)
    data = np.full((h, w), UNKNOWN, dtype=np.int8)
    data[inside] = FREE
    data[solid] = OCC
    return OccupancyGrid(data, resolution, origin)


def grid_to_boxes(grid: OccupancyGrid) -> NDArray[np.float64]:
    """Cover the occupied cells with axis-aligned boxes ``(K, 5)`` (runs merged over rows)."""
    occ = grid.occupied_mask()
    res = grid.resolution
    rects: list[tuple[int, int, int, int]] = []  # i0, i1, j0, j1 (exclusive ends)
    open_runs: dict[tuple[int, int], int] = {}
    for j in range(occ.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if j < occ.shape[0]:
            row = np.concatenate([[False], occ[j], [False]]).astype(np.int8)
            dif = np.diff(row)
            starts = np.flatnonzero(dif == 1)
            ends = np.flatnonzero(dif == -1)
            runs = set(zip(starts.tolist(), ends.tolist(), strict=True))
        for run in list(open_runs):
            if run not in runs:
                rects.append((run[0], run[1], open_runs.pop(run), j))
        for run in runs:
            open_runs.setdefault(run, j)
    if not rects:
        return np.zeros((0, 5))
    r = np.asarray(rects, dtype=np.float64)
    c, s = math.cos(grid.origin[2]), math.sin(grid.origin[2])
    u = 0.5 * (r[:, 0] + r[:, 1]) * res
    v = 0.5 * (r[:, 2] + r[:, 3]) * res
    cx = grid.origin[0] + c * u - s * v
    cy = grid.origin[1] + s * u + c * v
    return np.column_stack(
        [
            cx,
            cy,
            (r[:, 1] - r[:, 0]) * res,
            (r[:, 3] - r[:, 2]) * res,
            np.full(len(r), grid.origin[2]),
        ]
    )


# --------------------------------------------------------------------------- loaders
def _check_resolution(where: str, resolution: float | None, *, required: bool) -> float:
    if resolution is None:
        if required:
            raise WorldError(f"{where}: this kind of map needs a resolution (m per cell)")
        return DEFAULT_RESOLUTION_M
    try:
        res = float(resolution)
    except (TypeError, ValueError) as e:
        raise WorldError(f"{where}: resolution must be a number, got {resolution!r}") from e
    if not (math.isfinite(res) and res > 0):
        raise WorldError(f"{where}: resolution must be > 0 m, got {resolution}")
    return res


def _array(where: str, key: str, value: Any, cols: int) -> NDArray[np.float64]:
    try:
        a = np.asarray(value if value is not None else [], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise WorldError(f"{where}: field '{key}' must hold numbers") from e
    if a.size == 0:
        return np.zeros((0, cols))
    if a.ndim != 2 or a.shape[1] != cols:
        raise WorldError(f"{where}: field '{key}' must be a list of {cols}-number rows")
    if not np.all(np.isfinite(a)):
        raise WorldError(f"{where}: field '{key}' holds non-finite numbers")
    return a


def _parse_obstacles(where: str, items: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    boxes: list[list[float]] = []
    circles: list[list[float]] = []
    if items is None:
        items = []
    if not isinstance(items, list):
        raise WorldError(f"{where}: field 'obstacles' must be a list")
    for k, ob in enumerate(items):
        if not isinstance(ob, dict):
            raise WorldError(f"{where}: obstacles[{k}] must be a mapping")
        try:
            kind = ob.get("type", "box")
            cx, cy = (float(v) for v in ob["center"])
            if kind == "box":
                sx, sy = (float(v) for v in ob["size"])
                if sx <= 0 or sy <= 0:
                    raise ValueError("size must be > 0")
                boxes.append([cx, cy, sx, sy, float(ob.get("yaw", 0.0))])
            elif kind == "circle":
                r = float(ob["radius"])
                if r <= 0:
                    raise ValueError("radius must be > 0")
                circles.append([cx, cy, r])
            else:
                raise WorldError(
                    f"{where}: obstacles[{k}] has unknown type {kind!r} (use box or circle)"
                )
        except KeyError as e:
            raise WorldError(f"{where}: obstacles[{k}] is missing key {e}") from e
        except (TypeError, ValueError) as e:
            raise WorldError(f"{where}: obstacles[{k}] is invalid ({e})") from e
    return _array(where, "obstacles", boxes, 5), _array(where, "obstacles", circles, 3)


def world_from_dict(
    doc: dict[str, Any],
    *,
    where: str,
    resolution: float | None = None,
    robot_radius_m: float | None = None,
    start: ArrayLike | None = None,
) -> World:
    """Build a :class:`World` from the parsed contents of one of our world files."""
    if "walls" not in doc and "obstacles" not in doc:
        raise WorldError(f"{where}: a world file needs 'walls' and/or 'obstacles'")
    res = _check_resolution(
        where, resolution if resolution is not None else doc.get("resolution"), required=False
    )
    thick = doc.get("wall_thickness_m", DEFAULT_WALL_THICKNESS_M)
    if not isinstance(thick, int | float) or not thick > 0:
        raise WorldError(f"{where}: field 'wall_thickness_m' must be > 0 m, got {thick!r}")
    radius = robot_radius_m if robot_radius_m is not None else doc.get("robot_radius_m")
    radius = DEFAULT_ROBOT_RADIUS_M if radius is None else radius
    segments = _array(where, "walls", doc.get("walls"), 4)
    boxes, circles = _parse_obstacles(where, doc.get("obstacles"))
    free_space = None
    if doc.get("free_space"):
        free_space = [_array(where, "free_space", p, 2) for p in doc["free_space"] if p is not None]
    st = start if start is not None else doc.get("start")
    if st is None:
        raise WorldError(f"{where}: missing field 'start' ([x, y, yaw])")
    try:
        grid = rasterise_vector_world(segments, float(thick), boxes, circles, res, free_space)
    except WorldError as e:
        raise WorldError(f"{where}: {e}") from e
    name = str(doc.get("name", Path(where).stem))
    meta = {k: v for k, v in doc.items() if k in ("description", "generator", "format")}
    return make_world(
        name,
        grid,
        start=st,
        robot_radius_m=float(radius),
        where=where,
        segments=segments,
        wall_thickness_m=float(thick),
        boxes=boxes,
        circles=circles,
        source=where,
        meta=meta,
    )


def world_to_dict(world: World) -> dict[str, Any]:
    """The world file contents (our format) of a vector world."""

    def r(v: float) -> float:
        return round(float(v), 4)

    obstacles: list[dict[str, Any]] = []
    for b in world.boxes:
        ob: dict[str, Any] = {"type": "box", "center": [r(b[0]), r(b[1])]}
        ob["size"] = [r(b[2]), r(b[3])]
        if b[4] != 0.0:
            ob["yaw"] = r(b[4])
        obstacles.append(ob)
    for c in world.circles:
        obstacles.append({"type": "circle", "center": [r(c[0]), r(c[1])], "radius": r(c[2])})
    doc: dict[str, Any] = {"format": WORLD_FORMAT, "name": world.name}
    if "description" in world.meta:
        doc["description"] = world.meta["description"]
    if "generator" in world.meta:
        doc["generator"] = world.meta["generator"]
    doc.update(
        {
            "resolution": world.grid.resolution,
            "robot_radius_m": world.robot_radius_m,
            "wall_thickness_m": world.wall_thickness_m,
            "start": [r(v) for v in world.start],
            "walls": [[r(v) for v in s] for s in world.segments],
            "obstacles": obstacles,
        }
    )
    return doc


def save_world(world: World, path: str | Path) -> Path:
    """Write a vector world as our YAML (``.yaml``) or JSON (``.json``) world file."""
    path = Path(path)
    doc = world_to_dict(world)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".json":
        path.write_text(json.dumps(doc, indent=1))
    else:
        path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100))
    return path


def load_houseexpo(
    path: Path,
    *,
    resolution: float | None = None,
    robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M,
    start: ArrayLike | None = None,
    doc: dict[str, Any] | None = None,
) -> World:
    """A HouseExpo floor plan: ``verts`` is the outline polygon of free space (metres)."""
    where = str(path)
    res = _check_resolution(where, resolution, required=False)
    if doc is None:
        doc = _read_json(path)
    for key in ("bbox", "verts"):
        if key not in doc:
            raise WorldError(f"{where}: HouseExpo file is missing key '{key}'")
    try:
        verts = np.asarray(doc["verts"], dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise WorldError(f"{where}: HouseExpo key 'verts' must be a list of [x, y]") from e
    if verts.ndim != 2 or verts.shape[1] != 2 or len(verts) < 3:
        raise WorldError(f"{where}: HouseExpo key 'verts' must hold at least 3 [x, y] points")
    if not np.all(np.isfinite(verts)):
        raise WorldError(f"{where}: HouseExpo key 'verts' holds non-finite numbers")
    from matplotlib.path import Path as MplPath

    lo = np.floor((verts.min(axis=0) - GRID_MARGIN_M) / res) * res
    hi = verts.max(axis=0) + GRID_MARGIN_M
    w = math.ceil((hi[0] - lo[0]) / res)
    h = math.ceil((hi[1] - lo[1]) / res)
    origin = np.array([lo[0], lo[1], 0.0])
    xs, ys = _cell_centres(origin, res, (h, w))
    gx, gy = np.meshgrid(xs, ys)
    inside = MplPath(verts).contains_points(np.column_stack([gx.ravel(), gy.ravel()]))
    inside = inside.reshape(h, w)
    wall_cells = max(1, round(DEFAULT_WALL_THICKNESS_M / res))
    walls = ndimage.binary_dilation(inside, iterations=wall_cells) & ~inside
    data = np.full((h, w), UNKNOWN, dtype=np.int8)
    data[inside] = FREE
    data[walls] = OCC
    name = f"houseexpo-{doc.get('id', path.stem)}"
    return make_world(
        name,
        OccupancyGrid(data, res, origin),
        start=start,
        robot_radius_m=robot_radius_m,
        where=where,
        source=where,
        meta={"room_num": doc.get("room_num")},
    )


def load_raster(
    path: Path,
    *,
    resolution: float | None = None,
    robot_radius_m: float = DEFAULT_ROBOT_RADIUS_M,
    start: ArrayLike | None = None,
) -> World:
    """A map_server YAML, a PGM/PNG image or an occupancy ``.npy`` array."""
    from maslam.slam.errors import MapFileError

    where = str(path)
    suffix = path.suffix.lower()
    try:
        if suffix in (".yaml", ".yml"):
            if resolution is not None:
                _check_resolution(where, resolution, required=True)
            grid = OccupancyGrid.load(path)
            if resolution is not None and not math.isclose(resolution, grid.resolution):
                log.warning(
                    "%s: resolution %s ignored (the YAML says %s)",
                    path,
                    resolution,
                    grid.resolution,
                )
        elif suffix == ".npy":
            res = _check_resolution(where, resolution, required=True)
            grid = _grid_from_npy(path, res)
        else:
            res = _check_resolution(where, resolution, required=True)
            grid = OccupancyGrid.from_image(path, res)
            if not np.any(grid.unknown_mask()):
                grid = _enclose(grid)
        if suffix != ".npy":
            grid = solidify_unknown(grid, where=where)
    except MapFileError as e:
        msg = str(e)
        raise WorldError(msg if msg.startswith(where) else f"{where}: {msg}") from e
    except InputError as e:
        raise WorldError(f"{where}: {e}") from e
    return make_world(
        path.stem if path.stem not in ("occ_map", "map") else f"{path.parent.name}-{path.stem}",
        grid,
        start=start,
        robot_radius_m=robot_radius_m,
        where=where,
        source=where,
    )


def solidify_unknown(
    grid: OccupancyGrid, *, speck_cells: int = 4, where: str = "map"
) -> OccupancyGrid:
    """Make a map_server map a consistent simulator world.

    In a SLAM-made map, unknown (grey) cells also lie *inside* the building: specks of
    sensor noise and unobserved patches beside free space. The simulator's collision
    check treats every non-free cell as solid while the lidar only hits occupied ones,
    so such cells would be invisible walls. Here unknown blobs of at most
    ``speck_cells`` cells that touch no occupied cell become free (noise), and every
    other unknown cell next to a free cell (8-neighbourhood) becomes occupied: a
    one-cell skin the lidar sees where the robot would collide. Deeper unknown stays.
    """
    unk = grid.unknown_mask()
    if not unk.any():
        return grid
    data = grid.data.copy()
    occ = grid.occupied_mask()
    lab, n = ndimage.label(unk, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(lab.ravel(), minlength=n + 1)
    touches_occ = np.zeros(n + 1, dtype=bool)
    near_occ = ndimage.binary_dilation(occ, structure=np.ones((3, 3), dtype=bool))
    touches_occ[np.unique(lab[near_occ & unk])] = True
    speck = (sizes <= speck_cells) & ~touches_occ
    speck[0] = False
    to_free = speck[lab] & unk
    data[to_free] = FREE
    free = (data >= 0) & (data < grid.free_threshold)
    skin = ndimage.binary_dilation(free, structure=np.ones((3, 3), dtype=bool)) & (data == UNKNOWN)
    data[skin] = OCC
    log.info(
        "%s: %d unknown specks (%d cells) made free, %d unknown cells beside free space "
        "made occupied",
        where,
        int(speck.sum()),
        int(to_free.sum()),
        int(skin.sum()),
    )
    return OccupancyGrid(
        data,
        grid.resolution,
        grid.origin.copy(),
        free_threshold=grid.free_threshold,
        occupied_threshold=grid.occupied_threshold,
    )


def _grid_from_npy(path: Path, res: float) -> OccupancyGrid:
    where = str(path)
    try:
        a = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise WorldError(f"{where}: not a readable .npy array ({e})") from e
    if a.ndim != 2 or a.size == 0:
        raise WorldError(f"{where}: occupancy array must be 2D and non-empty, got {a.shape}")
    if a.dtype == bool:
        wall = a
    elif np.issubdtype(a.dtype, np.number):
        wall = a < 128
    else:
        raise WorldError(f"{where}: unsupported array dtype {a.dtype} (use uint8 0/254 or bool)")
    # Image orientation (row 0 at the top), as the KTH maps are stored.
    wall = np.flipud(wall)
    data = np.where(wall, OCC, FREE).astype(np.int8)
    return _enclose(OccupancyGrid(data, res, np.zeros(3)))


def _enclose(grid: OccupancyGrid) -> OccupancyGrid:
    """Mark free space connected to the map border as unknown (outside the building)."""
    free = grid.free_mask()
    outside = _outside_mask(free)
    if np.count_nonzero(free & ~outside) < 0.05 * np.count_nonzero(free):
        return grid  # the outline is open: keep everything free
    data = grid.data.copy()
    data[outside] = UNKNOWN
    return OccupancyGrid(data, grid.resolution, grid.origin.copy())


def _read_json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise WorldError(
            f"{path}: invalid JSON (line {e.lineno}, column {e.colno}: {e.msg})"
        ) from e
    if not isinstance(doc, dict):
        raise WorldError(f"{path}: expected a JSON object")
    return doc


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        raise WorldError(f"{path}: invalid YAML{at}") from e
    if not isinstance(doc, dict):
        raise WorldError(f"{path}: expected a mapping at the top level")
    return doc


def builtin_path(name: str) -> Path:
    return WORLDS_DIR / f"{name}.yaml"


def world_flavour(name_or_path: str | Path) -> str | None:
    """The floor-plan flavour (``rooms``, ``corridors``, ...) of a built-in world or a
    ``maslam-world`` YAML file written from the office generator (its header's
    ``generator.flavour``), or ``None``: another format, no generator, or a file that is
    not there. It parses the file and rasterises nothing."""
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_WORLDS:
        path = builtin_path(name_or_path)
    else:
        path = Path(name_or_path)
    if path.suffix.lower() not in (".yaml", ".yml") or not path.is_file():
        return None
    gen = _read_yaml(path).get("generator")
    flavour = gen.get("flavour") if isinstance(gen, dict) else None
    return str(flavour) if flavour else None


def load_world(
    name_or_path: str | Path,
    *,
    resolution: float | None = None,
    robot_radius_m: float | None = None,
    start: ArrayLike | None = None,
) -> World:
    """Load a built-in world by name or any supported world / floor-plan file.

    ``resolution`` (m per cell) is required for plain images and ``.npy`` arrays and
    overrides the file's value for vector worlds and HouseExpo plans (default 0.1 m).
    ``start`` overrides the start pose (raster maps otherwise get :func:`auto_start`).
    """
    if resolution is not None:
        _check_resolution(str(name_or_path), resolution, required=True)
    radius = DEFAULT_ROBOT_RADIUS_M if robot_radius_m is None else float(robot_radius_m)
    if isinstance(name_or_path, str) and name_or_path in BUILTIN_WORLDS:
        path = builtin_path(name_or_path)
        if not path.is_file():
            raise WorldError(f"{name_or_path}: built-in world file {path} is missing")
        doc = _read_yaml(path)
        return world_from_dict(
            doc,
            where=str(path),
            resolution=resolution,
            robot_radius_m=robot_radius_m,
            start=start,
        )
    path = Path(name_or_path)
    if not path.exists():
        looks_like_name = path.suffix == "" and "/" not in str(name_or_path)
        if looks_like_name:
            raise WorldError(
                f"{name_or_path}: unknown world; built-in worlds are {', '.join(BUILTIN_WORLDS)}"
                " (or give a world / floor-plan file)"
            )
        raise WorldError(f"{path}: world file not found")
    if path.is_dir():
        raise WorldError(f"{path}: is a folder, not a world file")
    suffix = path.suffix.lower()
    if suffix == ".json":
        doc = _read_json(path)
        if "verts" in doc or "bbox" in doc or "room_num" in doc:
            return load_houseexpo(
                path, resolution=resolution, robot_radius_m=radius, start=start, doc=doc
            )
        return world_from_dict(
            doc,
            where=str(path),
            resolution=resolution,
            robot_radius_m=robot_radius_m,
            start=start,
        )
    if suffix in (".yaml", ".yml"):
        doc = _read_yaml(path)
        if "image" in doc:
            return load_raster(path, resolution=resolution, robot_radius_m=radius, start=start)
        return world_from_dict(
            doc,
            where=str(path),
            resolution=resolution,
            robot_radius_m=robot_radius_m,
            start=start,
        )
    if suffix in (".pgm", ".png", ".bmp", ".tif", ".tiff", ".jpg", ".jpeg", ".npy"):
        return load_raster(path, resolution=resolution, robot_radius_m=radius, start=start)
    raise WorldError(
        f"{path}: unsupported world file type {suffix!r} "
        "(use .yaml/.json world, HouseExpo .json, map_server .yaml, .pgm/.png or .npy)"
    )
