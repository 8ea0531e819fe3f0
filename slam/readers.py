"""Log readers: one class per format behind one :class:`LogReader` protocol.

:func:`open_log` picks the reader from the file: ``.json`` (the Intel Research Lab
JSON of ``../shared/data/intel``), CARMEN logs (``.log``, ``.clf``, optionally
``.gz``: ``FLASER``, ``ROBOTLASER1``, ``ODOM`` lines), and ROS bags through rosbags
``AnyReader`` (ROS 1 ``.bag``; ROS 2 folders with ``metadata.yaml``, ``.mcap``,
``.db3``) with ``sensor_msgs/LaserScan`` or ``sensor_msgs/PointCloud2``, optional
``nav_msgs/Odometry`` and ``tf``. Iterating a reader yields :class:`LogFrame` s in
time order. Times are integer nanoseconds; odometry poses are ``[x, y, yaw]`` (m,
rad) in the odometry frame; point clouds are ``(N, 3)`` float64 metres in the sensor
frame. Every reader error is a :class:`LogReadError` naming the file (and line).
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.slam.errors import SlamError
from maslam.slam.scan import LaserScan

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

LASERSCAN = "sensor_msgs/msg/LaserScan"
POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
ODOMETRY = "nav_msgs/msg/Odometry"
TFMESSAGE = "tf2_msgs/msg/TFMessage"


class LogReadError(SlamError):
    """A log file cannot be read: missing, malformed, truncated, or lacks a topic."""


@dataclass
class LogFrame:
    """One sensor sweep: a 2D ``scan`` or a 3D ``cloud``, with the odometry pose at its time."""

    stamp_ns: int
    scan: LaserScan | None = None
    odom: FloatArray | None = None
    cloud: FloatArray | None = None


@runtime_checkable
class LogReader(Protocol):
    """What every reader offers: iteration over frames, a description and input counts."""

    path: Path
    stats: dict[str, int]

    def __iter__(self) -> Iterator[LogFrame]: ...

    def describe(self) -> dict[str, object]: ...


def _ns_from_decimal(text: str) -> int:
    """``"976052890.244111"`` -> integer nanoseconds, exactly (no float rounding)."""
    text = text.strip()
    neg = text.startswith("-")
    if neg:
        text = text[1:]
    whole, _, frac = text.partition(".")
    if not whole.isdigit() and whole != "":
        raise ValueError(text)
    frac = (frac + "000000000")[:9]
    if not frac.isdigit():
        raise ValueError(text)
    v = int(whole or "0") * 1_000_000_000 + int(frac)
    return -v if neg else v


def _yaw_from_quat(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


_YAW_GRID = 2.0**36  # steps per radian of canonical headings (~1.5e-11 rad)


def canonical_yaw(theta: float) -> float:
    """``theta`` (rad) wrapped to ``[-pi, pi]`` and rounded to a 2^-36 rad grid.

    A yaw quaternion round trip is off by a few ulps; rounding onto a grid far coarser
    than that makes it exact, so every reader applies this to odometry headings and a
    log converted to a bag replays bit-identically.
    """
    w = _yaw_from_quat(0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0))
    return round(w * _YAW_GRID) / _YAW_GRID


def _f32(v: float) -> float:
    return float(np.float32(v))


def as_logged(scan: LaserScan, odom: ArrayLike | None) -> tuple[LaserScan, FloatArray | None]:
    """A scan and its odometry pose ``[x, y, yaw]`` (m, rad) as a bag holds them.

    ``sensor_msgs/LaserScan`` stores its angles and range limits as float32, and a yaw
    read back from a quaternion is put on the readers' grid (:func:`canonical_yaw`).
    Feeding SLAM these values live (as ``maslam explore`` does) makes a recording of
    the run (``eval.record``) replay to the live trajectory bit for bit. Ranges are
    float32 already; an infinite ``range_max`` is kept.
    """
    rmax = scan.range_max
    logged = dataclasses.replace(
        scan,
        angle_min=_f32(scan.angle_min),
        angle_increment=_f32(scan.angle_increment),
        range_min=_f32(scan.range_min),
        range_max=_f32(rmax) if math.isfinite(rmax) else rmax,
    )
    if odom is None:
        return logged, None
    o = np.asarray(odom, dtype=np.float64).reshape(3)
    return logged, np.array([o[0], o[1], canonical_yaw(float(o[2]))])


def _half_circle(n: int) -> tuple[float, float]:
    """``(angle_min, angle_increment)`` of ``n`` beams over 180 degrees from -90 degrees.

    Rounded to float32 (as ``sensor_msgs/LaserScan`` stores them), so a log converted
    to a bag replays bit-identically.
    """
    inc = math.pi / n if n % 2 == 0 else math.pi / (n - 1)
    return _f32(-math.pi / 2), _f32(inc)


# ---------------------------------------------------------------------- Intel JSON
class IntelJsonReader:
    """The Intel lab JSON: ``{"map": {"<unix_s>": {"range": [...], "x", "y", "theta"}}}``.

    Beams span ``-90 .. +89`` degrees in 1 degree steps (180 beams; other counts are
    spread over 180 degrees). Ranges above ``range_max_m`` (the SICK's 81.83 m
    no-return value) are invalid.
    """

    def __init__(self, path: str | Path, *, range_max_m: float = 80.0) -> None:
        self.path = Path(path)
        self.range_max = range_max_m
        self.stats: dict[str, int] = {}
        if not self.path.is_file():
            raise LogReadError(f"{self.path}: file not found")
        try:
            doc = json.loads(self.path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise LogReadError(f"{self.path}: not valid JSON ({e})") from e
        if not isinstance(doc, dict) or not isinstance(doc.get("map"), dict):
            raise LogReadError(f"{self.path}: expected an object with a 'map' object")
        entries = []
        for k, e in doc["map"].items():
            try:
                t = _ns_from_decimal(k)
            except ValueError:
                raise LogReadError(f"{self.path}: key {k!r} is not a time in seconds") from None
            if not isinstance(e, dict) or "range" not in e:
                raise LogReadError(f"{self.path}: entry {k} has no 'range' list")
            try:
                r = np.asarray(e["range"], dtype=np.float32)
                odom = np.array([float(e["x"]), float(e["y"]), canonical_yaw(float(e["theta"]))])
            except (KeyError, TypeError, ValueError) as err:
                raise LogReadError(
                    f"{self.path}: entry {k}: bad or missing field ({err})"
                ) from None
            if r.ndim != 1 or r.size < 2:
                raise LogReadError(f"{self.path}: entry {k}: 'range' must be a list of numbers")
            entries.append((t, r, odom))
        if not entries:
            raise LogReadError(f"{self.path}: the 'map' object is empty")
        entries.sort(key=lambda x: x[0])
        self._entries = entries

    def __len__(self) -> int:
        return len(self._entries)

    def describe(self) -> dict[str, object]:
        t = [e[0] for e in self._entries]
        return {"format": "intel-json", "scans": len(t), "duration_s": (t[-1] - t[0]) * 1e-9}

    def __iter__(self) -> Iterator[LogFrame]:
        for t, r, odom in self._entries:
            n = r.size
            scan = LaserScan(r, *_half_circle(n), 0.0, self.range_max, t)
            yield LogFrame(t, scan=scan, odom=odom)


# ---------------------------------------------------------------------- CARMEN
class CarmenReader:
    """CARMEN logs: ``FLASER``/``RLASER``, ``ROBOTLASER1`` and ``ODOM`` lines (optionally gzip).

    ``FLASER n r1..rn x y theta odom_x odom_y odom_theta timestamp host logger_ts``:
    180 deg field of view centred ahead; the odometry pose is taken from the line.
    ``ROBOTLASER1`` carries its own start angle, FOV, resolution and maximum range.
    A laser line that is too short raises :class:`LogReadError` with file and line.
    """

    def __init__(self, path: str | Path, *, range_max_m: float = 80.0) -> None:
        self.path = Path(path)
        self.range_max = range_max_m
        self.stats: dict[str, int] = {"carmen_lines_ignored": 0}
        if not self.path.is_file():
            raise LogReadError(f"{self.path}: file not found")

    def _lines(self) -> Iterator[str]:
        opener = gzip.open if self.path.suffix == ".gz" else open
        try:
            with opener(self.path, "rt", errors="replace") as fh:
                yield from fh
        except (OSError, EOFError) as e:
            raise LogReadError(f"{self.path}: cannot read ({e})") from e

    def _bad(self, lineno: int, msg: str) -> LogReadError:
        return LogReadError(f"{self.path}:{lineno}: {msg}")

    def __iter__(self) -> Iterator[LogFrame]:
        for lineno, line in enumerate(self._lines(), start=1):
            f = line.split()
            if not f or f[0].startswith("#"):
                continue
            tag = f[0]
            if tag in ("FLASER", "RLASER"):
                yield self._flaser(f, lineno)
            elif tag == "ROBOTLASER1":
                yield self._robotlaser(f, lineno)
            else:
                self.stats["carmen_lines_ignored"] += 1

    def _floats(self, f: list[str], lineno: int) -> list[float]:
        try:
            return [float(v) for v in f]
        except ValueError as e:
            raise self._bad(lineno, f"{f[0] if f else ''} line has a non-numeric field") from e

    def _flaser(self, f: list[str], lineno: int) -> LogFrame:
        try:
            n = int(f[1])
        except (IndexError, ValueError):
            raise self._bad(lineno, f"{f[0]} line has no beam count") from None
        need = 2 + n + 6 + 1
        if n < 2 or len(f) < need:
            raise self._bad(lineno, f"{f[0]} line has {len(f)} fields, needs at least {need}")
        vals = self._floats(f[2 : 2 + n + 7], lineno)
        r = np.asarray(vals[:n], dtype=np.float32)
        odom = np.array([vals[n + 3], vals[n + 4], canonical_yaw(vals[n + 5])])
        t = self._stamp(f[2 + n + 6], lineno)
        scan = LaserScan(r, *_half_circle(n), 0.0, self.range_max, t)
        return LogFrame(t, scan=scan, odom=odom)

    def _robotlaser(self, f: list[str], lineno: int) -> LogFrame:
        try:
            n = int(f[8])
            nrem = int(f[9 + n])
        except (IndexError, ValueError):
            raise self._bad(lineno, "ROBOTLASER1 line is too short") from None
        base = 10 + n + nrem
        need = base + 12
        if len(f) < need:
            raise self._bad(lineno, f"ROBOTLASER1 line has {len(f)} fields, needs {need}")
        head = self._floats(f[2:8], lineno)
        start, _fov, res, rmax = head[0], head[1], head[2], head[3]
        r = np.asarray(self._floats(f[9 : 9 + n], lineno), dtype=np.float32)
        robot = self._floats(f[base + 3 : base + 6], lineno)
        t = self._stamp(f[base + 11], lineno)
        rmax = rmax if rmax > 0 else self.range_max
        scan = LaserScan(r, _f32(start), _f32(res), 0.0, _f32(rmax), t)
        return LogFrame(t, scan=scan, odom=np.array([robot[0], robot[1], canonical_yaw(robot[2])]))

    def _stamp(self, text: str, lineno: int) -> int:
        try:
            return _ns_from_decimal(text)
        except ValueError:
            raise self._bad(lineno, f"bad timestamp {text!r}") from None

    def describe(self) -> dict[str, object]:
        return {"format": "carmen"}


# ---------------------------------------------------------------------- ROS bags
def ros1_typestore():
    """The ROS 1 Noetic typestore, with ``tf2_msgs/msg/TFMessage`` registered."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    if TFMESSAGE not in ts.types:
        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TFMESSAGE))
    return ts


def _stamp_ns(header, fallback: int) -> int:
    st = header.stamp
    t = int(st.sec) * 1_000_000_000 + int(getattr(st, "nanosec", getattr(st, "nsec", 0)))
    return t if t > 0 else int(fallback)


def pointcloud2_xyz(msg) -> FloatArray:
    """``(N, 3)`` float64 x, y, z of a ``sensor_msgs/PointCloud2`` (finite points only)."""
    names = {f.name: f for f in msg.fields}
    if not all(k in names for k in ("x", "y", "z")):
        raise LogReadError("PointCloud2 message lacks x/y/z fields")
    dt = {7: np.float32, 8: np.float64}
    n = int(msg.width) * int(msg.height)
    raw = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    step = int(msg.point_step)
    if raw.size < n * step:
        raise LogReadError("PointCloud2 data is shorter than width*height*point_step")
    rows = raw[: n * step].reshape(n, step)
    cols = []
    endian = ">" if msg.is_bigendian else "<"
    for k in ("x", "y", "z"):
        fd = names[k]
        typ = np.dtype(dt.get(int(fd.datatype), np.float32)).newbyteorder(endian)
        o = int(fd.offset)
        cols.append(rows[:, o : o + typ.itemsize].copy().view(typ).reshape(-1))
    pts = np.column_stack(cols).astype(np.float64)
    return pts[np.all(np.isfinite(pts), axis=1)]


class RosbagReader:
    """ROS 1 / ROS 2 bags through rosbags ``AnyReader``.

    The scan topic is auto-detected when the bag has exactly one ``LaserScan`` topic
    (or, failing that, one ``PointCloud2`` topic); odometry comes from a
    ``nav_msgs/Odometry`` topic (auto-detected likewise) or, without one, from the
    ``odom -> base`` transform on ``/tf``; the pose at a scan's time is the latest
    odometry message at or before it.
    """

    def __init__(
        self, path: str | Path, *, scan_topic: str | None = None, odom_topic: str | None = None
    ) -> None:
        self.path = Path(path)
        self.stats: dict[str, int] = {"bag_messages_unreadable": 0}
        if not self.path.exists():
            raise LogReadError(f"{self.path}: file not found")
        try:
            from rosbags.highlevel import AnyReader

            self._reader = AnyReader([self.path], default_typestore=ros1_typestore())
            self._reader.open()
        except Exception as e:  # rosbags raises several reader errors on bad files
            raise LogReadError(f"{self.path}: cannot open bag ({type(e).__name__}: {e})") from e
        topics = {c.topic: c.msgtype for c in self._reader.connections}
        self.topics = topics
        scans = sorted(t for t, m in topics.items() if m == LASERSCAN)
        clouds = sorted(t for t, m in topics.items() if m == POINTCLOUD2)
        listing = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "none"
        if scan_topic is not None:
            if scan_topic not in topics:
                raise LogReadError(
                    f"{self.path}: topic {scan_topic} not in the bag; it has: {listing}"
                )
            if topics[scan_topic] not in (LASERSCAN, POINTCLOUD2):
                raise LogReadError(
                    f"{self.path}: topic {scan_topic} is {topics[scan_topic]}, "
                    "not sensor_msgs/LaserScan or PointCloud2"
                )
            self.scan_topic = scan_topic
        elif len(scans) == 1:
            self.scan_topic = scans[0]
        elif len(scans) > 1:
            raise LogReadError(
                f"{self.path}: several LaserScan topics ({', '.join(scans)}): pick one with "
                "--scan-topic"
            )
        elif len(clouds) == 1:
            self.scan_topic = clouds[0]
        else:
            raise LogReadError(f"{self.path}: no sensor_msgs/LaserScan topic; it has: {listing}")
        self.scan_type = topics[self.scan_topic]
        odoms = sorted(t for t, m in topics.items() if m == ODOMETRY)
        if odom_topic is not None:
            if topics.get(odom_topic) != ODOMETRY:
                raise LogReadError(
                    f"{self.path}: odometry topic {odom_topic} is not a nav_msgs/Odometry "
                    f"topic of the bag; it has: {listing}"
                )
            self.odom_topic: str | None = odom_topic
        else:
            self.odom_topic = odoms[0] if len(odoms) >= 1 else None
        self.tf_topic = next(
            (t for t, m in topics.items() if m == TFMESSAGE and t in ("/tf", "tf")), None
        )

    def describe(self) -> dict[str, object]:
        r = self._reader
        return {
            "format": "rosbag",
            "scan_topic": self.scan_topic,
            "odom_topic": self.odom_topic,
            "duration_s": (r.end_time - r.start_time) * 1e-9 if r.message_count else 0.0,
            "topics": self.topics,
        }

    def _odom_from_tf(self, msg) -> FloatArray | None:
        for tr in msg.transforms:
            parent = tr.header.frame_id.lstrip("/")
            if parent == "odom":
                q = tr.transform.rotation
                v = tr.transform.translation
                return np.array([v.x, v.y, canonical_yaw(_yaw_from_quat(q.x, q.y, q.z, q.w))])
        return None

    def __iter__(self) -> Iterator[LogFrame]:
        r = self._reader
        wanted = [self.scan_topic]
        if self.odom_topic:
            wanted.append(self.odom_topic)
        elif self.tf_topic:
            wanted.append(self.tf_topic)
        conns = [c for c in r.connections if c.topic in wanted]
        odom: FloatArray | None = None
        try:
            for conn, t_bag, raw in r.messages(connections=conns):
                try:
                    msg = r.deserialize(raw, conn.msgtype)
                except Exception:  # a corrupt message: count it, keep going
                    self.stats["bag_messages_unreadable"] += 1
                    continue
                if conn.topic == self.scan_topic:
                    t = _stamp_ns(msg.header, t_bag)
                    if self.scan_type == LASERSCAN:
                        scan = LaserScan(
                            np.asarray(msg.ranges, dtype=np.float32),
                            float(msg.angle_min),
                            float(msg.angle_increment),
                            max(float(msg.range_min), 0.0),
                            float(msg.range_max)
                            if msg.range_max > max(msg.range_min, 0.0)
                            else float("inf"),
                            t,
                            msg.header.frame_id,
                        )
                        yield LogFrame(t, scan=scan, odom=None if odom is None else odom.copy())
                    else:
                        yield LogFrame(
                            t,
                            cloud=pointcloud2_xyz(msg),
                            odom=None if odom is None else odom.copy(),
                        )
                elif conn.msgtype == ODOMETRY:
                    p = msg.pose.pose
                    q = p.orientation
                    yaw = canonical_yaw(_yaw_from_quat(q.x, q.y, q.z, q.w))
                    odom = np.array([p.position.x, p.position.y, yaw])
                elif conn.msgtype == TFMESSAGE:
                    o = self._odom_from_tf(msg)
                    if o is not None:
                        odom = o
        except LogReadError:
            raise
        except Exception as e:  # truncated chunk, bad compression, ...
            raise LogReadError(
                f"{self.path}: bag is truncated or corrupt ({type(e).__name__}: {e})"
            ) from e

    def close(self) -> None:
        self._reader.close()


# ---------------------------------------------------------------------- picking
def open_log(
    path: str | Path, scan_topic: str | None = None, odom_topic: str | None = None
) -> IntelJsonReader | CarmenReader | RosbagReader:
    """The reader for ``path``, chosen from its name (and, for folders, its contents)."""
    p = Path(path)
    if not p.exists():
        raise LogReadError(f"{p}: file not found")
    name = p.name.lower()
    if p.is_dir() or name.endswith((".bag", ".mcap", ".db3")):
        return RosbagReader(p, scan_topic=scan_topic, odom_topic=odom_topic)
    if name.endswith(".json"):
        return IntelJsonReader(p)
    if name.endswith((".log", ".log.gz", ".clf", ".clf.gz", ".carmen", ".gz")):
        return CarmenReader(p)
    raise LogReadError(
        f"{p}: unknown log format (expected .json, .log[.gz]/.clf, .bag, .mcap, .db3 "
        "or a ROS 2 bag folder)"
    )


@dataclass
class Trajectory:
    """Times (integer ns) and poses ``(N, 3)`` read from a TUM file."""

    times_ns: NDArray[np.int64]
    poses: FloatArray
    meta: dict[str, object] = field(default_factory=dict)


def read_tum(path: str | Path) -> Trajectory:
    """A TUM trajectory ``t x y z qx qy qz qw`` -> planar poses (yaw from the quaternion)."""
    p = Path(path)
    if not p.is_file():
        raise LogReadError(f"{p}: trajectory file not found")
    times, poses = [], []
    for lineno, line in enumerate(p.read_text().splitlines(), start=1):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        if len(f) != 8:
            raise LogReadError(f"{p}:{lineno}: a TUM line needs 8 fields, got {len(f)}")
        try:
            t = _ns_from_decimal(f[0])
            x, y, _z, qx, qy, qz, qw = (float(v) for v in f[1:])
        except ValueError:
            raise LogReadError(f"{p}:{lineno}: non-numeric field in a TUM line") from None
        times.append(t)
        poses.append([x, y, _yaw_from_quat(qx, qy, qz, qw)])
    if not times:
        raise LogReadError(f"{p}: no poses in the trajectory file")
    return Trajectory(np.asarray(times, dtype=np.int64), np.asarray(poses, dtype=np.float64))
