"""The one module that talks to ruckig: single 1-DoF, jerk-limited segments.

Each call is one ruckig problem from ``(position, velocity, acceleration 0)`` to
``(position, velocity, acceleration 0)``; longer motions chain such segments. ruckig's
intermediate waypoints are a cloud (Pro) feature and are never used.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from maslam.planning.errors import PlanningError


@dataclass(frozen=True)
class Segment1D:
    """A time-optimal 1-DoF profile; ``state(t)`` returns ``(p, v, a)`` for ``t`` in
    ``[0, duration]`` (s; clamped outside)."""

    duration: float
    _traj: Any

    def state(self, t: float) -> tuple[float, float, float]:
        t = min(max(float(t), 0.0), self.duration)
        p, v, a = self._traj.at_time(t)
        return float(p[0]), float(v[0]), float(a[0])


def segment(
    p0: float, v0: float, p1: float, v1: float, *, v_max: float, a_max: float, j_max: float
) -> Segment1D:
    """The time-optimal profile from ``(p0, v0)`` to ``(p1, v1)`` (m, m/s), with zero
    acceleration at both ends, ``0 <= v <= v_max``, ``|a| <= a_max``, ``|j| <= j_max``.

    Raises :class:`PlanningError` when no such profile exists (the target speed cannot be
    reached within ``p1 - p0``).
    """
    from ruckig import InputParameter, Ruckig, RuckigError, Trajectory

    inp = InputParameter(1)
    inp.current_position = [float(p0)]
    inp.current_velocity = [float(v0)]
    inp.current_acceleration = [0.0]
    inp.target_position = [float(p1)]
    inp.target_velocity = [float(v1)]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [float(v_max)]
    inp.min_velocity = [0.0]
    inp.max_acceleration = [float(a_max)]
    inp.max_jerk = [float(j_max)]
    traj = Trajectory(1)
    try:
        Ruckig(1).calculate(inp, traj)
    except RuckigError as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else "no profile"
        raise PlanningError(
            f"ruckig: no profile from s={p0:.3f} m, v={v0:.3f} m/s to s={p1:.3f} m, "
            f"v={v1:.3f} m/s ({first})"
        ) from e
    return Segment1D(float(traj.duration), traj)
