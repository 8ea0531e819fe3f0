"""Writers: maps (map_server PGM + YAML, PNG), TUM trajectories, summary JSON, and bags.

Files are written to a temporary name beside the target and renamed into place, so
an interrupted run never leaves a half-written output. TUM lines are
``t x y z qx qy qz qw`` (seconds, metres, unit quaternion of the yaw, ``z = 0``),
readable by evo. :func:`write_bag` writes ``LogFrame`` s as a ROS 1 bag or a ROS 2
bag (sqlite3 or mcap) with ``sensor_msgs/LaserScan`` on ``/scan``,
``nav_msgs/Odometry`` on ``/odom`` and the ``odom -> base_link`` transform on ``/tf``.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from maslam.slam.errors import SlamError
from maslam.slam.grid import OccupancyGrid
from maslam.slam.readers import TFMESSAGE, LogFrame, ros1_typestore


class LogWriteError(SlamError):
    """An output file or bag cannot be written."""


def _atomic_text(path: Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as e:
        raise LogWriteError(f"{path}: cannot write ({e})") from e
    return path


def format_stamp(t_ns: int) -> str:
    """Integer nanoseconds -> ``"sec.nnnnnnnnn"`` (exact)."""
    t = int(t_ns)
    sign = "-" if t < 0 else ""
    t = abs(t)
    return f"{sign}{t // 1_000_000_000}.{t % 1_000_000_000:09d}"


def write_tum(path: str | Path, times_ns: NDArray[np.int64], poses: NDArray[np.float64]) -> Path:
    """Write a planar trajectory as TUM (``z = 0``, yaw-only quaternion)."""
    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    t = np.asarray(times_ns, dtype=np.int64).reshape(-1)
    if len(t) != len(p):
        raise LogWriteError(f"{path}: {len(t)} times for {len(p)} poses")
    lines = ["# timestamp x y z qx qy qz qw"]
    for ti, (x, y, yaw) in zip(t, p, strict=True):
        lines.append(
            f"{format_stamp(ti)} {x:.9f} {y:.9f} 0.0 0.0 0.0 "
            f"{math.sin(yaw / 2):.12f} {math.cos(yaw / 2):.12f}"
        )
    return _atomic_text(Path(path), "\n".join(lines) + "\n")


def write_summary(path: str | Path, summary: dict[str, object]) -> Path:
    return _atomic_text(Path(path), json.dumps(summary, indent=2, sort_keys=False) + "\n")


def write_map(out_dir: str | Path, grid: OccupancyGrid, stem: str = "map") -> list[Path]:
    """``<stem>.pgm`` + ``<stem>.yaml`` (map_server) and ``<stem>.png`` in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{stem}.tmpdir"
    tmp.mkdir(exist_ok=True)
    try:
        grid.save(tmp / f"{stem}.yaml")
        grid.save_png(tmp / f"{stem}.png")
        written = []
        for name in (f"{stem}.pgm", f"{stem}.png", f"{stem}.yaml"):
            os.replace(tmp / name, out / name)
            written.append(out / name)
    except OSError as e:
        raise LogWriteError(f"{out}: cannot write the map ({e})") from e
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return written


# ---------------------------------------------------------------------- bags
BAG_FORMATS = ("ros1", "ros2-mcap", "ros2-sqlite3")


def _quat(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)


def write_bag(
    out: str | Path,
    frames: Iterable[LogFrame],
    fmt: str,
    *,
    scan_topic: str = "/scan",
    odom_topic: str = "/odom",
    cloud_topic: str = "/points",
    laser_frame: str = "laser",
    odometry_topic: bool = True,
) -> dict[str, int]:
    """Write ``frames`` as a bag; returns message counts.

    2D scans become ``sensor_msgs/LaserScan`` on ``scan_topic``, 3D clouds
    ``sensor_msgs/PointCloud2`` (float32 x, y, z) on ``cloud_topic``; odometry goes to
    ``odom_topic`` (unless ``odometry_topic`` is False) and ``/tf``.

    ``fmt``: ``ros1`` (``out`` is a ``.bag`` file), ``ros2-mcap`` or ``ros2-sqlite3``
    (``out`` is the bag folder, which must not exist yet).
    """
    if fmt not in BAG_FORMATS:
        raise LogWriteError(f"unknown bag format {fmt!r} (use {', '.join(BAG_FORMATS)})")
    out = Path(out)
    if out.exists():
        raise LogWriteError(f"{out}: already exists (remove it or pick another name)")
    if fmt == "ros1":
        from rosbags.rosbag1 import Writer

        ts = ros1_typestore()
        writer = Writer(out)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        ts = get_typestore(Stores.ROS2_HUMBLE)
        plugin = StoragePlugin.MCAP if fmt == "ros2-mcap" else StoragePlugin.SQLITE3
        writer = Writer(out, version=9, storage_plugin=plugin)
    m = ts.types
    Header = m["std_msgs/msg/Header"]
    Time = m["builtin_interfaces/msg/Time"]
    Scan = m["sensor_msgs/msg/LaserScan"]
    Odom = m["nav_msgs/msg/Odometry"]
    PoseWC = m["geometry_msgs/msg/PoseWithCovariance"]
    TwistWC = m["geometry_msgs/msg/TwistWithCovariance"]
    Pose = m["geometry_msgs/msg/Pose"]
    Point = m["geometry_msgs/msg/Point"]
    Quat = m["geometry_msgs/msg/Quaternion"]
    Twist = m["geometry_msgs/msg/Twist"]
    Vec3 = m["geometry_msgs/msg/Vector3"]
    TfS = m["geometry_msgs/msg/TransformStamped"]
    Tr = m["geometry_msgs/msg/Transform"]
    TfM = m[TFMESSAGE]
    Cloud = m["sensor_msgs/msg/PointCloud2"]
    Field = m["sensor_msgs/msg/PointField"]
    ros1 = fmt == "ros1"

    def header(t: int, frame: str):
        stamp = Time(sec=t // 1_000_000_000, nanosec=t % 1_000_000_000)
        if ros1:
            return Header(seq=0, stamp=stamp, frame_id=frame)
        return Header(stamp=stamp, frame_id=frame)

    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    counts = {"scans": 0, "clouds": 0, "odom": 0, "tf": 0}
    try:
        writer.open()
        c_scan = None
        c_odom = (
            writer.add_connection(odom_topic, Odom.__msgtype__, typestore=ts)
            if odometry_topic
            else None
        )
        c_tf = writer.add_connection("/tf", TfM.__msgtype__, typestore=ts)
        c_cloud = None
        zero_cov = np.zeros(36, dtype=np.float64)
        for fr in frames:
            if fr.scan is None and fr.cloud is None:
                continue
            s = fr.scan
            t = int(fr.stamp_ns)
            if fr.odom is not None:
                x, y, yaw = (float(v) for v in fr.odom)
                q = Quat(*_quat(yaw))
                od = Odom(
                    header=header(t, "odom"),
                    child_frame_id="base_link",
                    pose=PoseWC(
                        pose=Pose(position=Point(x=x, y=y, z=0.0), orientation=q),
                        covariance=zero_cov,
                    ),
                    twist=TwistWC(
                        twist=Twist(
                            linear=Vec3(x=0.0, y=0.0, z=0.0), angular=Vec3(x=0.0, y=0.0, z=0.0)
                        ),
                        covariance=zero_cov,
                    ),
                )
                if c_odom is not None:
                    writer.write(c_odom, t, ser(od, Odom.__msgtype__))
                tf = TfM(
                    transforms=[
                        TfS(
                            header=header(t, "odom"),
                            child_frame_id="base_link",
                            transform=Tr(translation=Vec3(x=x, y=y, z=0.0), rotation=q),
                        )
                    ]
                )
                writer.write(c_tf, t, ser(tf, TfM.__msgtype__))
                counts["odom"] += 1
                counts["tf"] += 1
            if fr.cloud is not None:
                if c_cloud is None:
                    c_cloud = writer.add_connection(cloud_topic, Cloud.__msgtype__, typestore=ts)
                pts = np.ascontiguousarray(fr.cloud, dtype="<f4").reshape(-1, 3)
                fields = [
                    Field(name=n, offset=4 * k, datatype=7, count=1) for k, n in enumerate("xyz")
                ]
                cmsg = Cloud(
                    header=header(t, laser_frame),
                    height=1,
                    width=len(pts),
                    fields=fields,
                    is_bigendian=False,
                    point_step=12,
                    row_step=12 * len(pts),
                    data=np.frombuffer(pts.tobytes(), dtype=np.uint8),
                    is_dense=True,
                )
                writer.write(c_cloud, t + 1, ser(cmsg, Cloud.__msgtype__))
                counts["clouds"] += 1
                continue
            msg = Scan(
                header=header(t, laser_frame),
                angle_min=float(s.angle_min),
                angle_max=float(s.angle_max),
                angle_increment=float(s.angle_increment),
                time_increment=0.0,
                scan_time=0.0,
                range_min=float(s.range_min),
                range_max=float(s.range_max) if math.isfinite(s.range_max) else 1e9,
                ranges=np.asarray(s.ranges, dtype=np.float32),
                intensities=np.zeros(0, dtype=np.float32),
            )
            if c_scan is None:
                c_scan = writer.add_connection(scan_topic, Scan.__msgtype__, typestore=ts)
            writer.write(c_scan, t + 1, ser(msg, Scan.__msgtype__))
            counts["scans"] += 1
    except SlamError:
        raise
    except Exception as e:
        raise LogWriteError(f"{out}: cannot write the bag ({type(e).__name__}: {e})") from e
    finally:
        writer.close()
    return counts
