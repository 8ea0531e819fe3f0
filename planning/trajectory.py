"""``smooth()``: a timed reference along a path under speed, acceleration and jerk limits.

The path's arc length ``s(t)`` is time-parameterised by chaining one ruckig segment per
polyline segment (never ruckig's intermediate waypoints). Each vertex gets a speed: 0 at
both ends, ``min(v_max, w_max * corner_radius_m / turn_angle)`` at a corner; a forward and
a backward pass then lower these speeds until every segment is long enough for the
jerk-limited speed change it asks for, so every ruckig segment exists and the speed
never goes negative. Collinear vertices (turn < 1 deg) are merged first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.planning import ruckig_facade
from maslam.planning.errors import PlanningError


@dataclass(frozen=True)
class Limits:
    """Motion limits: ``v_max`` m/s, ``a_max`` m/s^2, ``j_max`` m/s^3 (linear), ``w_max``
    rad/s (angular), ``corner_radius_m``: the distance over which the follower turns at a
    corner (sets the corner speed ``w_max * corner_radius_m / turn angle``)."""

    v_max: float = 0.45
    a_max: float = 0.5
    j_max: float = 2.0
    w_max: float = 1.5
    corner_radius_m: float = 0.25

    def __post_init__(self) -> None:
        for name in ("v_max", "a_max", "j_max", "w_max", "corner_radius_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise PlanningError(f"Limits.{name} must be a positive number, got {v}")


def speed_change_distance(v0: float, v1: float, a_max: float, j_max: float) -> float:
    """Shortest distance (m) to change speed from ``v0`` to ``v1`` (m/s) with zero
    acceleration at both ends under ``a_max``, ``j_max`` (the profile is point-symmetric,
    so the mean speed is ``(v0 + v1) / 2``)."""
    dv = abs(v1 - v0)
    if dv <= 0.0:
        return 0.0
    if dv >= a_max * a_max / j_max:
        t = dv / a_max + a_max / j_max
    else:
        t = 2.0 * math.sqrt(dv / j_max)
    return 0.5 * (v0 + v1) * t


def _reach(v0: float, length: float, cap: float, lim: Limits) -> float:
    """The highest speed <= ``cap`` reachable from ``v0`` (either way) within ``length``."""
    if speed_change_distance(v0, cap, lim.a_max, lim.j_max) <= length:
        return cap
    lo, hi = min(v0, cap), cap
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if speed_change_distance(v0, mid, lim.a_max, lim.j_max) <= length:
            lo = mid
        else:
            hi = mid
    return lo


def turn_angles(path: NDArray[np.float64]) -> NDArray[np.float64]:
    """Absolute heading change (rad, 0..pi) at each vertex of ``(N, 2)`` (0 at the ends)."""
    out = np.zeros(len(path))
    if len(path) < 3:
        return out
    d = np.diff(path, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    dh = np.abs((np.diff(h) + math.pi) % (2.0 * math.pi) - math.pi)
    out[1:-1] = dh
    return out


def _clean(path: NDArray[np.float64]) -> NDArray[np.float64]:
    """Drop repeated vertices and merge nearly collinear ones (turn < 1 deg)."""
    keep = [0]
    for k in range(1, len(path)):
        if np.linalg.norm(path[k] - path[keep[-1]]) > 1e-6:
            keep.append(k)
    p = path[keep]
    if len(p) < 3:
        return p
    changed = True
    while changed and len(p) >= 3:
        ang = turn_angles(p)
        small = np.flatnonzero(ang[1:-1] < math.radians(1.0)) + 1
        changed = small.size > 0
        if changed:
            p = np.delete(p, small[:1], axis=0)
    return p


@dataclass
class Trajectory:
    """A timed reference along a path (world frame).

    Samples at a fixed step: ``t (K,)`` s from 0, ``s (K,)`` arc length m, ``xy (K, 2)`` m,
    ``yaw (K,)`` rad (heading of the path segment), ``v (K,)`` m/s, ``a (K,)`` m/s^2 and
    ``j (K,)`` m/s^3 (finite differences of ``a``). ``path (N, 2)`` is the (cleaned)
    polyline, ``path_s (N,)`` its vertices' arc lengths. :meth:`sample` evaluates the exact
    ruckig profiles at any time.
    """

    t: NDArray[np.float64]
    s: NDArray[np.float64]
    xy: NDArray[np.float64]
    yaw: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    j: NDArray[np.float64]
    path: NDArray[np.float64]
    path_s: NDArray[np.float64]
    limits: Limits
    _segments: list[tuple[float, ruckig_facade.Segment1D, float]] = field(repr=False)

    @property
    def duration(self) -> float:
        """Total time (s)."""
        return float(self.t[-1])

    @property
    def length_m(self) -> float:
        return float(self.path_s[-1])

    def state_at(self, t: float) -> tuple[float, float, float]:
        """Arc length (m), speed (m/s) and acceleration (m/s^2) at time ``t`` (s)."""
        if not self._segments:
            return 0.0, 0.0, 0.0
        t = min(max(float(t), 0.0), self.duration)
        starts = [seg[0] for seg in self._segments]
        k = max(0, int(np.searchsorted(starts, t, side="right")) - 1)
        t_start, seg, s_start = self._segments[k]
        p, v, a = seg.state(t - t_start)
        return s_start + p, v, a

    def point_at_s(self, s: float) -> tuple[NDArray[np.float64], float]:
        """Position ``(2,)`` (m) and segment heading (rad) at arc length ``s`` (clamped)."""
        ps = self.path_s
        s = min(max(float(s), 0.0), float(ps[-1]))
        if len(ps) < 2 or ps[-1] <= 0.0:
            return self.path[0].copy(), 0.0
        k = min(int(np.searchsorted(ps, s, side="right")) - 1, len(ps) - 2)
        k = max(k, 0)
        seg = self.path[k + 1] - self.path[k]
        ln = float(ps[k + 1] - ps[k])
        f = 0.0 if ln <= 0 else (s - float(ps[k])) / ln
        return self.path[k] + f * seg, math.atan2(seg[1], seg[0])

    def points_at_s(self, s: ArrayLike) -> NDArray[np.float64]:
        """Positions ``(M, 2)`` (m) at the arc lengths ``s (M,)`` (clamped), vectorised."""
        ps = self.path_s
        q = np.clip(np.asarray(s, dtype=np.float64).reshape(-1), 0.0, float(ps[-1]))
        if len(ps) < 2 or ps[-1] <= 0.0:
            return np.repeat(self.path[:1], len(q), axis=0)
        return np.column_stack(
            [np.interp(q, ps, self.path[:, 0]), np.interp(q, ps, self.path[:, 1])]
        )

    def sample(self, t: float) -> tuple[NDArray[np.float64], float, float]:
        """``(xy (2,) m, yaw rad, v m/s)`` of the reference at time ``t`` (s)."""
        s, v, _ = self.state_at(t)
        xy, yaw = self.point_at_s(s)
        return xy, yaw, v


def smooth(
    path: ArrayLike, limits: Limits | None = None, *, v0: float = 0.0, dt: float = 0.02
) -> Trajectory:
    """Time-parameterise the world polyline ``path (N, 2)`` (m) under ``limits``.

    ``v0`` (m/s) is the speed at the start (0: standing), the end speed is 0; ``dt`` (s) is
    the sample step of the arrays. Raises :class:`PlanningError` on a bad path.
    """
    lim = limits or Limits()
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 1 or not np.all(np.isfinite(p)):
        raise PlanningError(f"smooth() needs a finite (N, 2) path, got shape {p.shape}")
    if not (math.isfinite(dt) and dt > 0):
        raise PlanningError(f"smooth() dt must be > 0 s, got {dt}")
    p = _clean(p)
    if len(p) == 1:
        p = np.vstack([p, p])
    seg_len = np.linalg.norm(np.diff(p, axis=0), axis=1)
    ps = np.concatenate([[0.0], np.cumsum(seg_len)])
    ang = turn_angles(p)
    cap = np.full(len(p), lim.v_max)
    corner = ang > 1e-6
    cap[corner] = np.minimum(lim.v_max, lim.w_max * lim.corner_radius_m / ang[corner])
    cap[0] = min(max(float(v0), 0.0), lim.v_max)
    cap[-1] = 0.0
    vv = cap.copy()
    slack = 0.98  # keep a little room so ruckig never sees a borderline-infeasible segment
    for k in range(len(p) - 1):
        vv[k + 1] = min(vv[k + 1], _reach(vv[k], seg_len[k] * slack, cap[k + 1], lim))
    for k in range(len(p) - 2, -1, -1):
        vv[k] = min(vv[k], _reach(vv[k + 1], seg_len[k] * slack, vv[k], lim))
    segments: list[tuple[float, ruckig_facade.Segment1D, float]] = []
    t_acc = 0.0
    for k in range(len(p) - 1):
        if seg_len[k] <= 1e-9:
            continue
        target = vv[k + 1]
        for _ in range(8):
            try:
                seg = ruckig_facade.segment(
                    0.0,
                    vv[k],
                    float(seg_len[k]),
                    target,
                    v_max=lim.v_max,
                    a_max=lim.a_max,
                    j_max=lim.j_max,
                )
                break
            except PlanningError:
                target *= 0.7  # numerically borderline: arrive a little slower
        else:
            raise PlanningError(f"smooth(): no feasible speed profile on segment {k}")
        vv[k + 1] = target
        segments.append((t_acc, seg, float(ps[k])))
        t_acc += seg.duration
    n = max(2, math.floor(t_acc / dt) + 1)
    t = np.arange(n) * dt
    if t[-1] < t_acc - 1e-9:
        t = np.append(t, t_acc)
    traj = Trajectory(
        t=t,
        s=np.zeros(len(t)),
        xy=np.zeros((len(t), 2)),
        yaw=np.zeros(len(t)),
        v=np.zeros(len(t)),
        a=np.zeros(len(t)),
        j=np.zeros(len(t)),
        path=p,
        path_s=ps,
        limits=lim,
        _segments=segments,
    )
    for k, tk in enumerate(t):
        s, v, a = traj.state_at(tk)
        xy, yaw = traj.point_at_s(s)
        traj.s[k], traj.v[k], traj.a[k], traj.yaw[k] = s, v, a, yaw
        traj.xy[k] = xy
    np.clip(traj.v, 0.0, lim.v_max, out=traj.v)
    np.clip(traj.a, -lim.a_max, lim.a_max, out=traj.a)
    if len(t) > 1:
        traj.j[:-1] = np.diff(traj.a) / np.diff(t)
    return traj
