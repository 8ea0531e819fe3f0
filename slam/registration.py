"""2D scan registration: the facade over the scan matchers.

The front-end's workhorse is our own 2D point-to-line ICP against a local map (compiled
inner loops in :mod:`maslam.slam._kernels`): for 180..720-beam planar scans it is faster and more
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

from maslam.slam import _kernels, pose2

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
    """A static 2D target: points, a bucket grid and per-point unit normals (PCA of neighbours).

    Points whose neighbourhood is not line-like get a zero weight for the
    point-to-line term and are matched point-to-point instead. Nearest-neighbour
    queries (:meth:`nearest`) and the normals' neighbourhoods use the grid (compiled,
    exact).
    """

    #: bucket size of the nearest-neighbour grid (m): a few voxels of a wall per cell
    GRID_CELL_M = 0.25

    def __init__(self, points: FloatArray, *, normal_k: int = 8, linear_ratio: float = 0.3) -> None:
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        self.points = pts
        self.normals = np.zeros_like(pts)
        self.linear = np.zeros(len(pts), dtype=bool)
        self._grid = _kernels.grid_build(pts, self.GRID_CELL_M) if len(pts) else None
        if len(pts) >= normal_k and normal_k >= 3:
            x0, y0, nx, ny, start, order = self._grid
            nn = _kernels.grid_knn(pts, x0, y0, self.GRID_CELL_M, nx, ny, start, order, normal_k)
            self.normals, self.linear = _kernels.line_normals(pts, nn, float(linear_ratio))

    def nearest(self, query: FloatArray, gate_m: float) -> tuple[FloatArray, NDArray[np.int64]]:
        """Nearest map point of each query point closer than ``gate_m`` (m).

        ``(dist, idx)`` as ``cKDTree.query(k=1, distance_upper_bound=gate_m)`` gives
        them (``inf`` and ``len(self)`` where none), from a bucket grid: exact, and a
        few times faster than the tree for scan-sized queries.
        """
        q = np.ascontiguousarray(query, dtype=np.float64).reshape(-1, 2)
        if self._grid is None:
            return np.full(len(q), np.inf), np.full(len(q), 0, dtype=np.int64)
        x0, y0, nx, ny, start, order = self._grid
        return _kernels.grid_nearest(
            q, self.points, x0, y0, self.GRID_CELL_M, nx, ny, start, order, float(gate_m)
        )

    def __len__(self) -> int:
        return len(self.points)


def cap_information(
    info: FloatArray, floor_sigmas: tuple[float, float, float], min_ratio: float = 1e-4
) -> FloatArray:
    """``info`` (3x3, ``[x, y, yaw]``) rescaled so its best-constrained direction has the
    standard deviations ``floor_sigmas`` (m, m, rad), its shape kept.

    Weakly constrained directions (along a corridor) stay weak relative to the strong
    ones (down to ``min_ratio``), where an additive floor would make every direction
    equally strong.
    """
    sig = np.asarray(floor_sigmas, dtype=np.float64)
    m = (0.5 * (info + info.T)) * np.outer(sig, sig)  # in units of the floor
    w, v = np.linalg.eigh(m)
    if not np.all(np.isfinite(w)) or w[-1] <= 0:
        return np.diag(min_ratio / sig**2)
    w = np.clip(w / w[-1], min_ratio, 1.0)
    return ((v * w) @ v.T) / np.outer(sig, sig)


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
    cap_sigmas: tuple[float, float, float] | None = None,
) -> RegistrationResult:
    """Point-to-line ICP of ``source`` (points ``(M, 2)`` in the source frame) onto ``target``.

    Starts at ``initial`` (``T_target_source``) and shrinks the correspondence gate from
    ``max_correspondence_m`` to ``min_correspondence_m`` (by ``gate_decay`` per
    iteration, by half after a converged step); residuals get a Huber weight.
    ``prior_information`` (3x3, in the source body frame, like a ``BetweenFactor``'s
    noise) pulls the estimate towards ``initial`` (a Gauss-Newton prior): pass the
    odometry information so that directions the scan leaves unconstrained (corridors)
    stay at the odometry guess. ``cap_sigmas`` (m, m, rad) caps the scan term's pull
    against that prior: its information keeps its shape but is scaled so that its
    strongest direction has these standard deviations (a raw ICP Hessian is
    overconfident by orders of magnitude, so along a corridor a few stray points would
    outweigh the odometry and the estimate would slide back along it). The returned
    ``information`` is the scan term's information, also in the source body frame
    (``[x, y, yaw]`` right tangent), uncapped.
    """
    src = np.ascontiguousarray(source, dtype=np.float64).reshape(-1, 2)
    pose = np.asarray(initial, dtype=np.float64).copy()
    init = pose.copy()
    if len(target) == 0 or len(src) < 5:
        return RegistrationResult(pose, np.eye(3) * 1e-6, np.inf, 0.0, 0, 0, False)
    m0 = _frame_rotation(init[2])
    lam_prior = np.zeros((3, 3)) if prior_information is None else m0 @ prior_information @ m0.T
    huber_k = max(0.5 * min_correspondence_m, 0.05)
    x0, y0, nx, ny, start, order = target._grid
    use_cap = cap_sigmas is not None
    cap = np.asarray(cap_sigmas if use_cap else (1.0, 1.0, 1.0), dtype=np.float64)
    pose, h, sigma2, it, converged = _kernels.icp_loop(
        src,
        target.points,
        target.normals,
        target.linear,
        x0,
        y0,
        PointMap.GRID_CELL_M,
        nx,
        ny,
        start,
        order,
        init,
        np.ascontiguousarray(lam_prior, dtype=np.float64),
        use_cap,
        cap,
        int(max_iterations),
        float(max_correspondence_m),
        float(min_correspondence_m),
        float(gate_decay),
        float(tolerance),
        float(huber_k),
    )
    p = _kernels.transform(src, pose)
    d, idx = target.nearest(p, inlier_dist_m)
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
