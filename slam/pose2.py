"""SE(2) helpers on pose arrays.

A pose is ``[x, y, yaw]``: position in metres and heading in radians, of a body
frame expressed in a parent frame (``T_parent_body``). Every function accepts a
single pose of shape ``(3,)`` or a stack of shape ``(N, 3)`` (float64) and
broadcasts like numpy. Returned yaws are wrapped to ``[-pi, pi)``.

Conventions: ``compose(a, b)`` is ``a * b`` (``b`` expressed in ``a``'s frame,
mapped into ``a``'s parent); ``between(a, b) = inverse(a) * b`` is the pose of
``b`` in the frame of ``a`` (the relative pose an odometry or scan-match factor
measures).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.slam.errors import InputError

FloatArray = NDArray[np.float64]


def wrap_angle(a: ArrayLike) -> FloatArray:
    """Wrap angles (rad) to ``[-pi, pi)``."""
    a = np.asarray(a, dtype=np.float64)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def as_poses(p: ArrayLike) -> FloatArray:
    """Return ``p`` as a float64 array whose last axis has length 3; raise otherwise."""
    arr = np.asarray(p, dtype=np.float64)
    if arr.ndim not in (1, 2) or arr.shape[-1] != 3:
        raise InputError(f"a pose array must have shape (3,) or (N, 3), got {arr.shape}")
    return arr


def _wrap(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def compose(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """``a * b``: the pose ``b`` (given in frame ``a``) expressed in ``a``'s parent frame."""
    a, b = as_poses(a), as_poses(b)
    if a.ndim == 1 and b.ndim == 1:  # one pose each: scalar maths, no array temporaries
        ax, ay, at = a.tolist()
        bx, by, bt = b.tolist()
        c, s = math.cos(at), math.sin(at)
        return np.array([ax + c * bx - s * by, ay + s * bx + c * by, _wrap(at + bt)])
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def inverse(a: ArrayLike) -> FloatArray:
    """The inverse transform: ``compose(a, inverse(a))`` is the identity."""
    a = as_poses(a)
    if a.ndim == 1:
        ax, ay, at = a.tolist()
        c, s = math.cos(at), math.sin(at)
        return np.array([-c * ax - s * ay, s * ax - c * ay, _wrap(-at)])
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, wrap_angle(-a[..., 2])], axis=-1)


def between(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """``inverse(a) * b``: the pose of ``b`` in the frame of ``a``."""
    return compose(inverse(a), b)


def transform_points(pose: ArrayLike, points: ArrayLike) -> FloatArray:
    """Map 2D points ``(M, 2)`` from the frame of ``pose`` (shape ``(3,)``) into its parent."""
    p = as_poses(pose)
    if p.ndim != 1:
        raise InputError("transform_points takes a single pose of shape (3,)")
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    c, s = np.cos(p[2]), np.sin(p[2])
    rot = np.array([[c, -s], [s, c]])
    return pts @ rot.T + p[:2]


def to_matrix(a: ArrayLike) -> FloatArray:
    """Homogeneous 3x3 matrices, shape ``(3, 3)`` or ``(N, 3, 3)``."""
    a = as_poses(a)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    m = np.zeros((*a.shape[:-1], 3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = c, -s, a[..., 0]
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = s, c, a[..., 1]
    m[..., 2, 2] = 1.0
    return m


def from_matrix(m: ArrayLike) -> FloatArray:
    """Inverse of :func:`to_matrix` (the rotation part is read through atan2)."""
    m = np.asarray(m, dtype=np.float64)
    yaw = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    return np.stack([m[..., 0, 2], m[..., 1, 2], wrap_angle(yaw)], axis=-1)


def interpolate(times_ns: ArrayLike, poses: ArrayLike, query_ns: ArrayLike) -> FloatArray:
    """Linearly interpolate a trajectory at ``query_ns``.

    ``times_ns`` are strictly increasing integer nanoseconds, ``poses`` is ``(N, 3)``.
    Position is interpolated linearly and yaw along the shorter arc. Queries outside
    ``[times_ns[0], times_ns[-1]]`` raise :class:`InputError` (no extrapolation).
    """
    t = np.asarray(times_ns, dtype=np.int64)
    q = np.atleast_1d(np.asarray(query_ns, dtype=np.int64))
    p = as_poses(poses).reshape(-1, 3)
    if t.ndim != 1 or len(t) != len(p) or len(t) == 0:
        raise InputError("interpolate needs one time per pose")
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        raise InputError("interpolate needs strictly increasing times")
    if np.any(q < t[0]) or np.any(q > t[-1]):
        raise InputError("interpolate query outside the trajectory's time span")
    if len(t) == 1:
        return np.repeat(p, len(q), axis=0)
    i = np.clip(np.searchsorted(t, q, side="right") - 1, 0, len(t) - 2)
    w = ((q - t[i]) / (t[i + 1] - t[i]).astype(np.float64))[:, None]
    d = between(p[i], p[i + 1])
    # Interpolate in the tangent of the relative pose (straight segment, shortest arc yaw).
    out = p[i] + w * np.column_stack([p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1], d[:, 2]])
    out[:, 2] = wrap_angle(out[:, 2])
    return out


@dataclass(frozen=True, slots=True)
class Pose2:
    """A single SE(2) pose: ``x``, ``y`` in metres, ``yaw`` in radians.

    A convenience wrapper; bulk code should use the array functions of this module.
    """

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    @classmethod
    def from_array(cls, a: ArrayLike) -> Pose2:
        v = as_poses(a)
        if v.ndim != 1:
            raise InputError("Pose2.from_array takes shape (3,)")
        return cls(float(v[0]), float(v[1]), float(v[2]))

    def as_array(self) -> FloatArray:
        return np.array([self.x, self.y, self.yaw], dtype=np.float64)

    def __matmul__(self, other: Pose2) -> Pose2:
        return Pose2.from_array(compose(self.as_array(), other.as_array()))

    def inverse(self) -> Pose2:
        return Pose2.from_array(inverse(self.as_array()))

    def between(self, other: Pose2) -> Pose2:
        return Pose2.from_array(between(self.as_array(), other.as_array()))

    def transform_points(self, points: ArrayLike) -> FloatArray:
        return transform_points(self.as_array(), points)
