import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from maslam.slam import pose2
from maslam.slam.errors import InputError
from maslam.slam.pose2 import Pose2

coord = st.floats(-100, 100, allow_nan=False)
angle = st.floats(-np.pi, np.pi - 1e-9, allow_nan=False)
pose_st = st.tuples(coord, coord, angle).map(np.array)
poses_st = arrays(np.float64, (5, 3), elements=st.floats(-50, 50, allow_nan=False))


def close_pose(a, b, tol=1e-12):
    a, b = np.asarray(a), np.asarray(b)
    assert np.allclose(a[..., :2], b[..., :2], atol=tol * 100, rtol=0)
    # angles compared on the circle
    assert np.all(np.abs(pose2.wrap_angle(a[..., 2] - b[..., 2])) <= tol)


@settings(max_examples=200, deadline=None)
@given(pose_st, pose_st, pose_st)
def test_compose_associative(a, b, c):
    close_pose(pose2.compose(pose2.compose(a, b), c), pose2.compose(a, pose2.compose(b, c)))


@settings(max_examples=200, deadline=None)
@given(pose_st)
def test_inverse_is_identity(a):
    close_pose(pose2.compose(a, pose2.inverse(a)), np.zeros(3))
    close_pose(pose2.compose(pose2.inverse(a), a), np.zeros(3))


@settings(max_examples=200, deadline=None)
@given(pose_st, pose_st)
def test_between_recovers(a, b):
    close_pose(pose2.compose(a, pose2.between(a, b)), b)


@settings(max_examples=100, deadline=None)
@given(poses_st, poses_st)
def test_vectorised_matches_single(a, b):
    out = pose2.compose(a, b)
    for k in range(len(a)):
        close_pose(out[k], pose2.compose(a[k], b[k]))


@settings(max_examples=100, deadline=None)
@given(pose_st)
def test_matrix_round_trip(a):
    close_pose(pose2.from_matrix(pose2.to_matrix(a)), pose2.compose(np.zeros(3), a))


def test_transform_points_known():
    p = np.array([1.0, 2.0, np.pi / 2])
    out = pose2.transform_points(p, [[1.0, 0.0], [0.0, 1.0]])
    assert np.allclose(out, [[1.0, 3.0], [0.0, 2.0]], atol=1e-12)


def test_transform_points_agrees_with_compose():
    rng = np.random.default_rng(1)
    p = rng.normal(size=3)
    pts = rng.normal(size=(10, 2))
    via_compose = pose2.compose(p, np.column_stack([pts, np.zeros(10)]))[:, :2]
    assert np.allclose(pose2.transform_points(p, pts), via_compose, atol=1e-12)


def test_wrap_angle_range():
    a = pose2.wrap_angle(np.linspace(-20, 20, 1001))
    assert a.min() >= -np.pi and a.max() < np.pi
    assert np.allclose(np.sin(a), np.sin(np.linspace(-20, 20, 1001)))


def test_interpolate_midpoint_and_short_arc():
    t = np.array([0, 1_000_000_000], dtype=np.int64)
    p = np.array([[0.0, 0.0, np.pi - 0.1], [2.0, 4.0, -np.pi + 0.1]])
    q = pose2.interpolate(t, p, [500_000_000])
    assert np.allclose(q[0, :2], [1.0, 2.0])
    assert abs(abs(q[0, 2]) - np.pi) < 1e-9  # through pi, not through 0


def test_interpolate_rejects_outside_and_unsorted():
    t = np.array([0, 10, 20])
    p = np.zeros((3, 3))
    with pytest.raises(InputError):
        pose2.interpolate(t, p, [25])
    with pytest.raises(InputError):
        pose2.interpolate([0, 20, 10], p, [5])


def test_pose2_class_matches_functions():
    a, b = Pose2(1, 2, 0.3), Pose2(-0.5, 0.7, -1.2)
    close_pose((a @ b).as_array(), pose2.compose(a.as_array(), b.as_array()))
    close_pose(a.between(b).as_array(), pose2.between(a.as_array(), b.as_array()))


def test_bad_shape():
    with pytest.raises(InputError):
        pose2.compose(np.zeros(2), np.zeros(3))
