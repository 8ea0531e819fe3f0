"""The occupancy grid value type and its map_server PGM/YAML and PNG files.

Cell values follow ``nav_msgs/OccupancyGrid``: ``-1`` unknown, ``0..100`` occupancy
probability in percent. ``data[j, i]`` is the cell in row ``j`` (along the map's y
axis) and column ``i`` (along x); row 0 is the row at the origin, so the array is
*not* image-oriented (files are flipped on write and read, as ``map_server`` does).
``origin`` is the pose ``[x, y, yaw]`` (m, rad) of the outer corner of cell
``(i=0, j=0)`` in the world frame; ``resolution`` is the cell edge in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from maslam.slam.errors import InputError, MapFileError

UNKNOWN = -1
FREE = 0
OCCUPIED = 100

MapMode = Literal["trinary", "scale", "raw"]


@dataclass(eq=False)
class OccupancyGrid:
    """A 2D occupancy grid: int8 cells, resolution (m/cell) and origin pose.

    ``occupied_threshold`` / ``free_threshold`` (percent) classify cells for the
    masks: occupied if ``v >= occupied_threshold``, free if ``0 <= v < free_threshold``,
    unknown if ``v == -1``; values in between are "uncertain" (neither free nor
    occupied, and not unknown). The default free threshold of 50 calls a cell free as
    soon as its evidence leans free (log-odds < 0), as exploration needs: one lidar
    pass through a cell is enough.
    """

    data: NDArray[np.int8]
    resolution: float
    origin: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    occupied_threshold: int = 65
    free_threshold: int = 50

    def __post_init__(self) -> None:
        arr = np.asarray(self.data)
        if arr.ndim != 2 or arr.size == 0:
            raise InputError(f"an OccupancyGrid needs a non-empty 2D array, got {arr.shape}")
        if arr.dtype != np.int8:
            if not np.issubdtype(arr.dtype, np.integer):
                raise InputError(f"OccupancyGrid cells must be integers, got {arr.dtype}")
            if arr.min() < -1 or arr.max() > 100:
                raise InputError(
                    f"OccupancyGrid cells must lie in -1..100, got {arr.min()}..{arr.max()}"
                )
            arr = arr.astype(np.int8)
        elif arr.min() < -1 or arr.max() > 100:
            raise InputError(
                f"OccupancyGrid cells must lie in -1..100, got {arr.min()}..{arr.max()}"
            )
        self.data = arr
        if not (math.isfinite(self.resolution) and self.resolution > 0):
            raise InputError(f"OccupancyGrid resolution must be > 0 m, got {self.resolution}")
        self.resolution = float(self.resolution)
        o = np.asarray(self.origin, dtype=np.float64).reshape(-1)
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise InputError(f"OccupancyGrid origin must be a finite [x, y, yaw], got {o}")
        self.origin = o

    # ------------------------------------------------------------------ geometry
    @property
    def height(self) -> int:
        """Number of rows (cells along y)."""
        return int(self.data.shape[0])

    @property
    def width(self) -> int:
        """Number of columns (cells along x)."""
        return int(self.data.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        return (self.height, self.width)

    @property
    def cell_area_m2(self) -> float:
        return self.resolution * self.resolution

    def world_to_cell(self, xy: ArrayLike) -> NDArray[np.int64]:
        """World points ``(M, 2)`` (m) to cell indices ``(M, 2)`` as ``[i (col), j (row)]``.

        Indices are not clipped; use :meth:`in_bounds` to test them.
        """
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        dx, dy = p[:, 0] - self.origin[0], p[:, 1] - self.origin[1]
        u = (c * dx + s * dy) / self.resolution
        v = (-s * dx + c * dy) / self.resolution
        return np.column_stack([np.floor(u), np.floor(v)]).astype(np.int64)

    def cell_to_world(self, ij: ArrayLike) -> NDArray[np.float64]:
        """Cell indices ``(M, 2)`` ``[i, j]`` to the world coordinates of the cell centres."""
        q = np.asarray(ij, dtype=np.float64).reshape(-1, 2) + 0.5
        u, v = q[:, 0] * self.resolution, q[:, 1] * self.resolution
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        return np.column_stack([self.origin[0] + c * u - s * v, self.origin[1] + s * u + c * v])

    def in_bounds(self, ij: ArrayLike) -> NDArray[np.bool_]:
        q = np.asarray(ij).reshape(-1, 2)
        return (q[:, 0] >= 0) & (q[:, 0] < self.width) & (q[:, 1] >= 0) & (q[:, 1] < self.height)

    # --------------------------------------------------------------------- masks
    def occupied_mask(self) -> NDArray[np.bool_]:
        return self.data >= self.occupied_threshold

    def free_mask(self) -> NDArray[np.bool_]:
        return (self.data >= 0) & (self.data < self.free_threshold)

    def unknown_mask(self) -> NDArray[np.bool_]:
        return self.data < 0

    def known_area_m2(self) -> float:
        return float(np.count_nonzero(self.data >= 0)) * self.cell_area_m2

    def copy(self) -> OccupancyGrid:
        return OccupancyGrid(
            self.data.copy(),
            self.resolution,
            self.origin.copy(),
            self.occupied_threshold,
            self.free_threshold,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, OccupancyGrid):
            return NotImplemented
        return (
            self.data.shape == other.data.shape
            and bool(np.array_equal(self.data, other.data))
            and self.resolution == other.resolution
            and bool(np.allclose(self.origin, other.origin, atol=1e-9))
        )

    # ------------------------------------------------------------------ rendering
    def to_rgb(self) -> NDArray[np.uint8]:
        """An image-oriented (north up) RGB rendering: free white, occupied black,
        unknown grey, intermediate probabilities as shades."""
        d = self.data.astype(np.int16)
        g = np.where(d < 0, 205, np.round(255 - d * 2.55)).astype(np.uint8)
        return np.repeat(np.flipud(g)[:, :, None], 3, axis=2)

    def save_png(self, path: str | Path) -> Path:
        from PIL import Image

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(self.to_rgb()).save(path)
        return path

    # ------------------------------------------------------------ map_server I/O
    def save(
        self,
        yaml_path: str | Path,
        *,
        mode: MapMode = "trinary",
        occupied_thresh: float = 0.65,
        free_thresh: float = 0.196,
    ) -> Path:
        """Write ``<name>.pgm`` + ``<name>.yaml`` as ROS ``map_saver`` does.

        ``trinary``: the grid's occupied cells 0, its free cells 254, everything else
        205 (classified with this grid's thresholds; the YAML carries map_server's
        ``occupied_thresh`` / ``free_thresh`` so that map_server reads the three
        classes back). ``raw``: the cell value itself, unknown as 255 (a
        lossless round trip). ``scale``: ``255 - 2.55 * v``, unknown 205.
        """
        yaml_path = Path(yaml_path)
        if yaml_path.suffix not in (".yaml", ".yml"):
            yaml_path = yaml_path.with_suffix(".yaml")
        yaml_path.parent.mkdir(parents=True, exist_ok=True)
        pgm_path = yaml_path.with_suffix(".pgm")
        d = self.data.astype(np.int16)
        if mode == "trinary":
            px = np.full(d.shape, 205, dtype=np.uint8)
            px[self.occupied_mask()] = 0
            px[self.free_mask()] = 254
        elif mode == "raw":
            px = np.where(d < 0, 255, d).astype(np.uint8)
        elif mode == "scale":
            px = np.where(d < 0, 205, np.round(255 - d * 2.55)).astype(np.uint8)
        else:
            raise MapFileError(f"{yaml_path}: unknown map mode {mode!r}")
        _write_pgm(pgm_path, np.flipud(px))
        meta = {
            "image": pgm_path.name,
            "mode": mode,
            "resolution": self.resolution,
            "origin": [float(v) for v in self.origin],
            "negate": 0,
            "occupied_thresh": occupied_thresh,
            "free_thresh": free_thresh,
        }
        yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False))
        return yaml_path

    @classmethod
    def load(cls, yaml_path: str | Path) -> OccupancyGrid:
        """Read a map_server YAML and the image it names (map_server semantics)."""
        yaml_path = Path(yaml_path)
        if not yaml_path.is_file():
            raise MapFileError(f"{yaml_path}: map file not found")
        try:
            meta = yaml.safe_load(yaml_path.read_text())
        except yaml.YAMLError as e:
            raise MapFileError(f"{yaml_path}: invalid YAML ({_yaml_where(e)})") from e
        if not isinstance(meta, dict):
            raise MapFileError(f"{yaml_path}: expected a mapping of map_server fields")
        for key in ("image", "resolution", "origin"):
            if key not in meta:
                raise MapFileError(f"{yaml_path}: missing field '{key}'")
        image = yaml_path.parent / str(meta["image"])
        if not image.is_file():
            raise MapFileError(
                f"{yaml_path}: field 'image' points to {image}, which does not exist"
            )
        res = _field_float(yaml_path, meta, "resolution")
        origin = meta["origin"]
        if not (isinstance(origin, list) and len(origin) == 3):
            raise MapFileError(f"{yaml_path}: field 'origin' must be [x, y, yaw]")
        try:
            origin_arr = np.array([float(v) for v in origin])
        except (TypeError, ValueError) as e:
            raise MapFileError(f"{yaml_path}: field 'origin' must hold numbers") from e
        mode = str(meta.get("mode", "trinary"))
        if mode not in ("trinary", "scale", "raw"):
            raise MapFileError(f"{yaml_path}: field 'mode' must be trinary, scale or raw")
        negate = bool(int(meta.get("negate", 0)))
        occ = _field_float(yaml_path, meta, "occupied_thresh", 0.65)
        free = _field_float(yaml_path, meta, "free_thresh", 0.196)
        if not 0.0 <= free < occ <= 1.0:
            raise MapFileError(
                f"{yaml_path}: fields 'free_thresh' < 'occupied_thresh' must lie in [0, 1]"
            )
        px = read_image_gray(image)
        data = pixels_to_cells(px, mode=mode, negate=negate, occupied_thresh=occ, free_thresh=free)
        try:
            return cls(data, res, origin_arr)
        except InputError as e:
            raise MapFileError(f"{yaml_path}: {e}") from e

    @classmethod
    def from_image(
        cls,
        image_path: str | Path,
        resolution: float,
        origin: ArrayLike = (0.0, 0.0, 0.0),
        *,
        negate: bool = False,
        occupied_thresh: float = 0.65,
        free_thresh: float = 0.196,
    ) -> OccupancyGrid:
        """Read a plain PGM/PNG image (dark = occupied) with a given resolution (m/px)."""
        if not (math.isfinite(resolution) and resolution > 0):
            raise MapFileError(f"{image_path}: resolution must be > 0 m/px, got {resolution}")
        px = read_image_gray(Path(image_path))
        data = pixels_to_cells(
            px,
            mode="trinary",
            negate=negate,
            occupied_thresh=occupied_thresh,
            free_thresh=free_thresh,
        )
        return cls(data, resolution, np.asarray(origin, dtype=np.float64))


def pixels_to_cells(
    px: NDArray[np.uint8],
    *,
    mode: MapMode,
    negate: bool,
    occupied_thresh: float,
    free_thresh: float,
) -> NDArray[np.int8]:
    """Image-oriented grey pixels to grid cells (row 0 at the origin), as map_server."""
    px = np.flipud(px)
    if mode == "raw":
        return np.where(px > 100, -1, px).astype(np.int8)
    v = px.astype(np.float64)
    p = v / 255.0 if negate else (255.0 - v) / 255.0
    out = np.full(px.shape, -1, dtype=np.int8)
    out[p > occupied_thresh] = 100
    out[p < free_thresh] = 0
    if mode == "scale":
        mid = (p >= free_thresh) & (p <= occupied_thresh)
        out[mid] = np.round(99.0 * (p[mid] - free_thresh) / (occupied_thresh - free_thresh))
    return out


def read_image_gray(path: Path) -> NDArray[np.uint8]:
    """An image file as 8-bit grey levels (colour averaged, as map_server does)."""
    from PIL import Image, UnidentifiedImageError

    if not path.is_file():
        raise MapFileError(f"{path}: image file not found")
    try:
        with Image.open(path) as im:
            mode = im.mode
            if mode in ("L", "P"):
                arr = np.asarray(im.convert("L"))
            elif mode in ("LA",):
                arr = np.asarray(im)[:, :, 0]
            elif mode in ("RGB", "RGBA"):
                arr = np.asarray(im)[:, :, :3].mean(axis=2).round().astype(np.uint8)
            elif mode in ("I;16", "I;16B", "I;16L", "I"):
                a = np.asarray(im).astype(np.float64)
                arr = np.round(a * 255.0 / max(a.max(), 1.0)).astype(np.uint8)
            elif mode == "1":
                arr = np.asarray(im.convert("L"))
            else:
                raise MapFileError(
                    f"{path}: unsupported image mode {mode!r} (use 8/16-bit grey, RGB or RGBA)"
                )
    except UnidentifiedImageError as e:
        raise MapFileError(f"{path}: not a readable image") from e
    except OSError as e:
        raise MapFileError(f"{path}: cannot read image ({e})") from e
    return np.ascontiguousarray(arr, dtype=np.uint8)


def _write_pgm(path: Path, px: NDArray[np.uint8]) -> None:
    h, w = px.shape
    with open(path, "wb") as f:
        f.write(f"P5\n# CREATOR: ma-slam\n{w} {h}\n255\n".encode("ascii"))
        f.write(np.ascontiguousarray(px, dtype=np.uint8).tobytes())


def _field_float(path: Path, meta: dict[str, Any], key: str, default: float | None = None) -> float:
    raw = meta.get(key, default)
    try:
        value = float(raw)  # type: ignore[arg-type]
    except (TypeError, ValueError) as e:
        raise MapFileError(f"{path}: field '{key}' must be a number, got {raw!r}") from e
    if not math.isfinite(value) or (key == "resolution" and value <= 0):
        raise MapFileError(f"{path}: field '{key}' must be a positive finite number")
    return value


def _yaml_where(e: yaml.YAMLError) -> str:
    mark = getattr(e, "problem_mark", None)
    problem = getattr(e, "problem", None) or str(e).splitlines()[0]
    if mark is not None:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return str(problem)
