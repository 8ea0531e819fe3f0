"""Trajectory accuracy metrics: Kümmerle et al. (2009) relation errors and ATE.

* :func:`relation_errors`: for each ground-truth relation ``(t1, t2, T_12)`` whose two
  times are both in the estimated trajectory (matched within ``tol_ns``), the error
  of the estimated relative pose ``between(est(t1), est(t2))`` against the measured
  one: the absolute translational error (m) and the absolute wrapped yaw error (rad).
* :func:`ate`: absolute trajectory error after the SE(2) least-squares alignment
  (Umeyama / Horn, no scale) of the estimate onto the reference on matched times.

Times are integer nanoseconds, poses ``(N, 3)`` ``[x, y, yaw]`` (m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from maslam.eval.errors import EvalError
from maslam.slam import pose2


@dataclass
class Relations:
    """Relative-pose ground truth: times ``(M, 2)`` int ns and relative poses ``(M, 3)``."""

    times_ns: NDArray[np.int64]
    poses: NDArray[np.float64]


def read_relations(path: str | Path) -> Relations:
    """Read a Kümmerle relations file: ``t1 t2 dx dy dz roll pitch dyaw`` per line."""
    from maslam.slam.readers import _ns_from_decimal

    p = Path(path)
    if not p.is_file():
        raise EvalError(f"{p}: relations file not found")
    times, rel = [], []
    for lineno, line in enumerate(p.read_text().splitlines(), start=1):
        f = line.split()
        if not f or f[0].startswith("#"):
            continue
        if len(f) < 8:
            raise EvalError(f"{p}:{lineno}: a relation needs 8 fields, got {len(f)}")
        try:
            times.append((_ns_from_decimal(f[0]), _ns_from_decimal(f[1])))
            rel.append((float(f[2]), float(f[3]), float(f[7])))
        except ValueError:
            raise EvalError(f"{p}:{lineno}: non-numeric field in a relation") from None
    if not times:
        raise EvalError(f"{p}: no relations in the file")
    return Relations(np.asarray(times, dtype=np.int64), np.asarray(rel, dtype=np.float64))


def match_times(
    query_ns: NDArray[np.int64], times_ns: NDArray[np.int64], tol_ns: int
) -> NDArray[np.int64]:
    """Index of the nearest of ``times_ns`` (sorted) for each query, ``-1`` beyond ``tol_ns``."""
    t = np.asarray(times_ns, dtype=np.int64)
    q = np.asarray(query_ns, dtype=np.int64)
    if len(t) == 0:
        return np.full(q.shape, -1, dtype=np.int64)
    i = np.clip(np.searchsorted(t, q), 1, max(len(t) - 1, 1))
    i0 = np.clip(i - 1, 0, len(t) - 1)
    i1 = np.clip(i, 0, len(t) - 1)
    pick = np.where(np.abs(t[i0] - q) <= np.abs(t[i1] - q), i0, i1)
    return np.where(np.abs(t[pick] - q) <= tol_ns, pick, -1)


def relation_errors(
    times_ns: NDArray[np.int64],
    poses: NDArray[np.float64],
    relations: Relations,
    *,
    tol_ns: int = 1_000_000,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Translational (m) and rotational (rad) absolute errors of the usable relations."""
    order = np.argsort(times_ns, kind="stable")
    t = np.asarray(times_ns, dtype=np.int64)[order]
    p = np.asarray(poses, dtype=np.float64)[order]
    a = match_times(relations.times_ns[:, 0], t, tol_ns)
    b = match_times(relations.times_ns[:, 1], t, tol_ns)
    ok = (a >= 0) & (b >= 0)
    if not ok.any():
        return np.zeros(0), np.zeros(0)
    est = pose2.between(p[a[ok]], p[b[ok]])
    ref = relations.poses[ok]
    trans = np.hypot(est[:, 0] - ref[:, 0], est[:, 1] - ref[:, 1])
    rot = np.abs(pose2.wrap_angle(est[:, 2] - ref[:, 2]))
    return trans, rot


def relation_summary(trans: NDArray[np.float64], rot: NDArray[np.float64]) -> dict[str, float]:
    """The JSON object of ``maslam eval relations``."""
    if len(trans) == 0:
        raise EvalError("no relation has both of its times in the trajectory")
    return {
        "n": len(trans),
        "trans_mean_m": float(trans.mean()),
        "trans_std_m": float(trans.std()),
        "rot_mean_deg": float(np.rad2deg(rot).mean()),
        "rot_std_deg": float(np.rad2deg(rot).std()),
    }


def align_se2(est_xy: NDArray[np.float64], ref_xy: NDArray[np.float64]) -> NDArray[np.float64]:
    """The SE(2) transform ``[x, y, yaw]`` that best maps ``est_xy`` onto ``ref_xy`` (LSQ)."""
    ma, mb = est_xy.mean(0), ref_xy.mean(0)
    h = (est_xy - ma).T @ (ref_xy - mb)
    u, _s, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, d]) @ u.T
    t = mb - r @ ma
    return np.array([t[0], t[1], float(np.arctan2(r[1, 0], r[0, 0]))])


def ate(
    est_times_ns: NDArray[np.int64],
    est_poses: NDArray[np.float64],
    ref_times_ns: NDArray[np.int64],
    ref_poses: NDArray[np.float64],
    *,
    tol_ns: int = 1_000_000,
    align: bool = True,
) -> dict[str, float]:
    """Absolute trajectory error on matched times: ``n, rmse_m, mean_m, max_m`` (m) and
    ``yaw_rmse_rad, yaw_max_rad`` (heading error, rad).

    With ``align`` (the default) the estimate is first moved by the SE(2) transform that
    best fits its positions to the reference's (the usual ATE: it scores the shape of the
    trajectory). With ``align=False`` it is compared in the frame it is given in, so an
    estimate that is right in shape but turned about its start (heading drift that no
    loop closure corrected) shows its full error. Both trajectories must then be in one
    frame, e.g. the SLAM frame composed with the start pose.
    """
    order = np.argsort(ref_times_ns, kind="stable")
    rt = np.asarray(ref_times_ns, dtype=np.int64)[order]
    rp = np.asarray(ref_poses, dtype=np.float64)[order]
    idx = match_times(np.asarray(est_times_ns, dtype=np.int64), rt, tol_ns)
    ok = idx >= 0
    if ok.sum() < 2:
        raise EvalError(f"only {int(ok.sum())} estimated poses match a reference time")
    e = np.asarray(est_poses, dtype=np.float64)[ok]
    r = rp[idx[ok]]
    if align:
        e = pose2.compose(align_se2(e[:, :2], r[:, :2]), e)
    d = np.hypot(e[:, 0] - r[:, 0], e[:, 1] - r[:, 1])
    dyaw = np.abs(pose2.wrap_angle(e[:, 2] - r[:, 2]))
    return {
        "n": int(ok.sum()),
        "rmse_m": float(np.sqrt(np.mean(d**2))),
        "mean_m": float(d.mean()),
        "max_m": float(d.max()),
        "yaw_rmse_rad": float(np.sqrt(np.mean(dyaw**2))),
        "yaw_max_rad": float(dyaw.max()),
    }


def load_trajectory(path: str | Path) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Times and poses from a TUM file, or from an Intel-format JSON log (its odometry)."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        from maslam.slam.readers import IntelJsonReader

        frames = list(IntelJsonReader(p))
        return (
            np.array([f.stamp_ns for f in frames], dtype=np.int64),
            np.array([f.odom for f in frames], dtype=np.float64),
        )
    from maslam.slam.readers import read_tum

    tr = read_tum(p)
    return tr.times_ns, tr.poses
