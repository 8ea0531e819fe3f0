import numpy as np
import pytest

from maslam.slam import pose2
from maslam.slam.registration import PointMap, icp_2d, voxel_downsample


def _points(segments, pose, raycast, n=360):
    ang = -np.pi + np.arange(n) * 2 * np.pi / n
    r = raycast(segments, pose, ang, 8.0)
    ok = np.isfinite(r)
    return np.column_stack([r[ok] * np.cos(ang[ok]), r[ok] * np.sin(ang[ok])])


def test_icp_recovers_a_known_offset(office, raycast_fn):
    raycast = raycast_fn
    ref_pose = np.array([1.0, 0.5, 0.1])
    cur_pose = np.array([1.25, 0.4, 0.2])
    target = PointMap(pose2.transform_points(ref_pose, _points(office, ref_pose, raycast)))
    src = _points(office, cur_pose, raycast)
    guess = cur_pose + np.array([0.15, -0.1, 0.06])
    res = icp_2d(src, target, guess)
    assert res.converged
    assert np.hypot(*(res.pose[:2] - cur_pose[:2])) < 0.01
    assert abs(pose2.wrap_angle(res.pose[2] - cur_pose[2])) < 0.005
    assert res.inlier_ratio > 0.9
    assert res.rmse < 0.02
    # the information matrix is symmetric positive definite
    assert np.all(np.linalg.eigvalsh(res.information) > 0)


def test_prior_holds_the_unconstrained_corridor_direction():
    # two long parallel walls: the x direction is not observable
    xs = np.linspace(-20, 20, 800)
    walls = np.vstack(
        [
            np.column_stack([xs, np.full_like(xs, 1.0)]),
            np.column_stack([xs, np.full_like(xs, -1.0)]),
        ]
    )
    target = PointMap(walls)
    src = walls[np.abs(walls[:, 0]) < 6] - np.array([0.3, 0.0])  # scan taken at x = 0.3
    guess = np.array([0.5, 0.05, 0.0])  # odometry says 0.5
    prior = np.diag([100.0, 100.0, 1000.0])
    res = icp_2d(src, target, guess, prior_information=prior)
    # y is corrected by the walls, x stays near the odometry guess
    assert abs(res.pose[1]) < 0.01
    assert abs(res.pose[0] - 0.5) < 0.05
    # the information along the corridor is tiny compared to across it
    assert res.information[0, 0] < 1e-3 * res.information[1, 1]


def test_voxel_downsample_keeps_one_point_per_cell():
    p = np.array([[0.01, 0.01], [0.02, 0.03], [0.51, 0.0], [0.52, 0.01]])
    out = voxel_downsample(p, 0.1)
    assert len(out) == 2


def test_open3d_refinement_projects_back_to_se2(office, raycast_fn):
    from maslam.slam.registration import refine_open3d

    ref_pose = np.array([1.0, 0.5, 0.0])
    cur_pose = np.array([1.1, 0.45, 0.05])
    target = pose2.transform_points(ref_pose, _points(office, ref_pose, raycast_fn))
    src = _points(office, cur_pose, raycast_fn)
    pose, fitness, rmse = refine_open3d(src, target, cur_pose + np.array([0.05, 0.04, -0.02]))
    assert np.hypot(*(pose[:2] - cur_pose[:2])) < 0.03
    assert abs(pose2.wrap_angle(pose[2] - cur_pose[2])) < 0.01
    assert fitness > 0.8 and rmse < 0.05


def _corridor():
    from maslam.slam.registration import PointMap

    x = np.arange(-8.0, 8.0, 0.05)
    walls = np.vstack([np.column_stack([x, np.full_like(x, s)]) for s in (1.0, -1.0)])
    bump = np.array([[2.0, 0.95], [2.05, 0.95], [2.1, 0.95]])  # a small fixture on one wall
    target = PointMap(np.vstack([walls, bump]))
    seen = np.vstack([walls[np.abs(walls[:, 0] - 0.3) < 4.0], bump])
    return target, seen - np.array([0.3, 0.0])  # the robot truly moved 0.3 m along x


def test_capped_scan_information_leaves_a_weak_axis_to_the_odometry() -> None:
    target, src = _corridor()
    prior = np.diag([1 / 0.05**2, 1 / 0.05**2, 1 / 0.02**2])
    guess = np.array([0.5, 0.1, 0.02])  # odometry: 0.2 m too far along, 0.1 m off across
    free = icp_2d(src, target, guess, prior_information=prior)
    capped = icp_2d(src, target, guess, prior_information=prior, cap_sigmas=(0.003, 0.003, 0.0015))
    # uncapped, three points of the fixture pull the whole estimate along the corridor
    assert abs(free.pose[0] - 0.3) < 0.01
    # capped, that axis stays at the odometry; the walls still fix y and yaw
    assert abs(capped.pose[0] - 0.5) < 0.02
    assert abs(capped.pose[1]) < 0.005 and abs(capped.pose[2]) < 0.002


def test_cap_information_keeps_the_shape_and_caps_the_strongest_direction() -> None:
    from maslam.slam.registration import cap_information

    sig = np.array([0.003, 0.003, 0.0015])
    info = np.diag([4e6, 1e3, 9e6])  # strong across, weak along, strong in yaw
    cap = cap_information(info, tuple(sig))
    # in floor units the strongest direction is x (4e6 * 0.003^2 = 36): all scaled by 1/36
    np.testing.assert_allclose(cap, info / 36.0, rtol=1e-9)
    # a weak direction is kept at no less than 1e-4 of the strongest
    tiny = cap_information(np.diag([4e6, 1e-3, 9e6]), tuple(sig))
    assert tiny[1, 1] * sig[1] ** 2 == pytest.approx(1e-4)
