"""2D scan registration: the facade over the scan matchers.

The front-end's workhorse is our own vectorised 2D point-to-line ICP against a local
map (numpy + scipy ``cKDTree``): for 180..720-beam planar scans it is faster and more
accurate than a generic 3D matcher, and it accepts a prior (the wheel-odometry
increment) that keeps the estimate in place along directions the geometry does not
constrain (long corridors). :func:`refine_open3d` wraps open3d point-to-point ICP
(used optionally for loop-closure refinement), and :class:`KissIcp3D` wraps kiss-icp
for 3D point clouds (``sensor_msgs/PointCloud2``). The rest of the package sees numpy
arrays only.

Frames: a registration estimates ``T_target_source``, the pose of the source points'
frame in the target frame, as ``[x, y, yaw]`` (m, rad).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from maslam.slam import pose2

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass
class RegistrationResult:
    """Outcome of one registration.

    ``pose``: ``T_target_source`` ``[x, y, yaw]``; ``information``: 3x3 information
    matrix of ``pose`` (inverse covariance, in the tangent space ``[x, y, yaw]``);
    ``rmse``: RMS point-to-line distance of the inliers (m); ``inlier_ratio``: share
    of source points with a target point within ``inlier_dist_m``; ``n_inliers``.
    """

    pose: FloatArray
    information: FloatArray
    rmse: float
    inlier_ratio: float
    n_inliers: int
    iterations: int
    converged: bool = True
    extra: dict[str, float] = field(default_factory=dict)


def voxel_downsample(points: FloatArray, voxel_m: float) -> FloatArray:
    """One point per ``voxel_m`` square cell (the first point that falls in it)."""
    if len(points) == 0 or voxel_m <= 0:
        return points
    keys = np.floor(points / voxel_m).astype(np.int64)
    _, idx = np.unique(keys[:, 0] * 1_000_003 + keys[:, 1], return_index=True)
    return points[np.sort(idx)]


class PointMap:
    """A static 2D target: points, a KD-tree and per-point unit normals (PCA of neighbours).

    Points whose neighbourhood is not line-like get a zero weight for the
    point-to-line term and are matched point-to-point instead.
    """

    def __init__(self, points: FloatArray, *, normal_k: int = 8, linear_ratio: float = 0.3) -> None:
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self.points = pts
        self.tree = cKDTree(pts) if len(pts) else None
        self.normals = np.zeros_like(pts)
        self.linear = np.zeros(len(pts), dtype=bool)
        if len(pts) >= normal_k and normal_k >= 3:
            _, nn = self.tree.query(pts, k=normal_k)
            nb = pts[nn]  # (M, k, 2)
            c = nb - nb.mean(axis=1, keepdims=True)
            sxx = (c[..., 0] ** 2).sum(1)
            syy = (c[..., 1] ** 2).sum(1)
            sxy = (c[..., 0] * c[..., 1]).sum(1)
            # Smallest-eigenvalue eigenvector of [[sxx, sxy], [sxy, syy]] (closed form).
            tr = sxx + syy
            det = sxx * syy - sxy**2
            disc = np.sqrt(np.maximum(tr**2 / 4 - det, 0.0))
            lmin = tr / 2 - disc
            lmax = tr / 2 + disc
            nx = sxy
            ny = lmin - sxx
            # When sxy ~ 0 the axes are aligned: pick the axis of the smaller spread.
            deg = np.hypot(nx, ny) < 1e-12
            nx = np.where(deg, np.where(sxx < syy, 1.0, 0.0), nx)
            ny = np.where(deg, np.where(sxx < syy, 0.0, 1.0), ny)
            nrm = np.hypot(nx, ny)
            self.normals = np.column_stack([nx / nrm, ny / nrm])
            # line-like: small spread across the line relative to along it
            self.linear = lmin < linear_ratio * np.maximum(lmax, 1e-12)

    def __len__(self) -> int:
        return len(self.points)


def _frame_rotation(yaw: float) -> FloatArray:
    """``M`` with ``delta_aligned = M @ delta_body`` for ``[x, y, yaw]`` increments."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def icp_2d(
    source: FloatArray,
    target: PointMap,
    initial: FloatArray,
    *,
    max_iterations: int = 30,
    max_correspondence_m: float = 1.0,
    min_correspondence_m: float = 0.15,
    inlier_dist_m: float = 0.1,
    prior_information: FloatArray | None = None,
    tolerance: float = 1e-5,
    gate_decay: float = 0.8,
) -> RegistrationResult:
    """Point-to-line ICP of ``source`` (points ``(M, 2)`` in the source frame) onto ``target``.

    Starts at ``initial`` (``T_target_source``) and shrinks the correspondence gate from
    ``max_correspondence_m`` to ``min_correspondence_m`` (by ``gate_decay`` per
    iteration, by half after a converged step); residuals get a Huber weight.
    ``prior_information`` (3x3, in the source body frame, like a ``BetweenFactor``'s
    noise) pulls the estimate towards ``initial`` (a Gauss-Newton prior): pass the
    odometry information so that directions the scan leaves unconstrained (corridors)
    stay at the odometry guess. The returned ``information`` is the scan term's
    information, also in the source body frame (``[x, y, yaw]`` right tangent).
    """
    src = np.asarray(source, dtype=np.float64).reshape(-1, 2)
    pose = np.asarray(initial, dtype=np.float64).copy()
    init = pose.copy()
    if target.tree is None or len(src) < 5:
        return RegistrationResult(pose, np.eye(3) * 1e-6, np.inf, 0.0, 0, 0, False)
    m0 = _frame_rotation(init[2])
    lam_prior = np.zeros((3, 3)) if prior_information is None else m0 @ prior_information @ m0.T
    gate = max_correspondence_m
    converged = False
    it = 0
    h = np.eye(3) * 1e-9
    sigma2 = 0.01**2
    huber_k = max(0.5 * min_correspondence_m, 0.05)
    for it in range(1, max_iterations + 1):  # noqa: B007
        c, s = np.cos(pose[2]), np.sin(pose[2])
        p = src @ np.array([[c, s], [-s, c]]) + pose[:2]
        d, idx = target.tree.query(p, k=1, distance_upper_bound=gate)
        ok = np.isfinite(d)
        if ok.sum() < 5:
            break
        pi, qi = p[ok], target.points[idx[ok]]
        ni = target.normals[idx[ok]]
        lin = target.linear[idx[ok]]
        diff = pi - qi
        rel = pi - pose[:2]  # increments rotate about the current sensor position
        r_line = (diff * ni).sum(1)
        jl = np.column_stack([ni[:, 0], ni[:, 1], -ni[:, 0] * rel[:, 1] + ni[:, 1] * rel[:, 0]])
        pl = ~lin
        npl = int(pl.sum())
        if npl:
            jx = np.column_stack([np.ones(npl), np.zeros(npl), -rel[pl, 1]])
            jy = np.column_stack([np.zeros(npl), np.ones(npl), rel[pl, 0]])
            r = np.concatenate([r_line[lin], diff[pl, 0], diff[pl, 1]])
            jac = np.vstack([jl[lin], jx, jy])
        else:
            r, jac = r_line, jl
        ar = np.abs(r)
        w = np.where(ar <= huber_k, 1.0, huber_k / np.maximum(ar, 1e-12))
        jw = jac * w[:, None]
        h = jw.T @ jac
        g = jw.T @ r
        sigma2 = max(float((w * r * r).sum() / max(w.sum(), 1.0)), 1e-6)
        dp = pose - init
        dp[2] = pose2.wrap_angle(dp[2])
        a = h / sigma2 + lam_prior + np.eye(3) * 1e-9
        b = g / sigma2 + lam_prior @ dp
        try:
            delta = -np.linalg.solve(a, b)
        except np.linalg.LinAlgError:
            break
        pose = np.array(
            [pose[0] + delta[0], pose[1] + delta[1], pose2.wrap_angle(pose[2] + delta[2])]
        )
        if np.hypot(delta[0], delta[1]) < tolerance and abs(delta[2]) < tolerance:
            if gate <= min_correspondence_m + 1e-9:
                converged = True
                break
            gate = max(min_correspondence_m, gate * 0.5)
        else:
            gate = max(min_correspondence_m, gate * gate_decay)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    p = src @ np.array([[c, s], [-s, c]]) + pose[:2]
    d, idx = target.tree.query(p, k=1, distance_upper_bound=inlier_dist_m)
    ok = np.isfinite(d)
    n_in = int(ok.sum())
    if n_in:
        q = target.points[idx[ok]]
        ni = target.normals[idx[ok]]
        lin = target.linear[idx[ok]]
        diff = p[ok] - q
        e = np.where(lin, np.abs((diff * ni).sum(1)), np.hypot(diff[:, 0], diff[:, 1]))
        rmse = float(np.sqrt(np.mean(e**2)))
    else:
        rmse = float("inf")
    # Scan-term information with a 1 cm residual floor, rotated into the body frame.
    m1 = _frame_rotation(pose[2])
    info = m1.T @ (h / max(sigma2, 0.01**2)) @ m1
    return RegistrationResult(
        pose, info, rmse, n_in / max(len(src), 1), n_in, it, converged, {"sigma2": sigma2}
    )


def refine_open3d(
    source: FloatArray,
    target: FloatArray,
    initial: FloatArray,
    *,
    max_correspondence_m: float = 0.3,
    max_iterations: int = 30,
) -> tuple[FloatArray, float, float]:
    """open3d point-to-point ICP on 2D points (z = 0), projected back to SE(2).

    Returns ``(T_target_source, fitness, inlier_rmse)``.
    """
    import open3d as o3d

    def cloud(p: FloatArray):
        pc = o3d.geometry.PointCloud()
        pc.points = o3d.utility.Vector3dVector(np.column_stack([p, np.zeros(len(p))]))
        return pc

    m = np.eye(4)
    m[:3, :3] = 0.0
    m[:2, :2] = pose2.to_matrix(initial)[:2, :2]
    m[2, 2] = 1.0
    m[:2, 3] = initial[:2]
    res = o3d.pipelines.registration.registration_icp(
        cloud(source),
        cloud(target),
        max_correspondence_m,
        m,
        o3d.pipelines.registration.TransformationEstimationPointToPoint(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=max_iterations),
    )
    t = np.asarray(res.transformation)
    yaw = float(np.arctan2(t[1, 0], t[0, 0]))
    return np.array([t[0, 3], t[1, 3], yaw]), float(res.fitness), float(res.inlier_rmse)


class KissIcp3D:
    """kiss-icp 3D lidar odometry, projected to SE(2) (for ``sensor_msgs/PointCloud2``).

    ``register(points_xyz, stamp_s)`` returns the sensor pose ``[x, y, yaw]`` in the
    frame of the first cloud. ``max_range_m`` / ``voxel_size_m`` are kiss-icp's settings.
    """

    def __init__(self, *, max_range_m: float = 30.0, voxel_size_m: float | None = None) -> None:
        from kiss_icp.config import KISSConfig
        from kiss_icp.kiss_icp import KissICP

        cfg = KISSConfig()
        cfg.data.max_range = max_range_m
        cfg.data.min_range = 0.0
        cfg.data.deskew = False
        if voxel_size_m is not None:
            cfg.mapping.voxel_size = voxel_size_m
        else:
            cfg.mapping.voxel_size = max_range_m / 100.0
        self._icp = KissICP(cfg)

    def register(self, points_xyz: FloatArray) -> FloatArray:
        pts = np.ascontiguousarray(points_xyz, dtype=np.float64).reshape(-1, 3)
        ts = np.zeros(len(pts))
        self._icp.register_frame(pts, ts)
        t = np.asarray(self._icp.last_pose)
        return np.array([t[0, 3], t[1, 3], float(np.arctan2(t[1, 0], t[0, 0]))])
