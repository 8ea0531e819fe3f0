"""Where a policy action points: the normalised action ``[-1, 1]^2`` -> world ``[x, y]`` (m).

Two frames (``decision.action_frame``):

* ``"map"`` (the paper's): the action is a position in the structured map's
  observation window (``ObservationFrame.obs_to_world``), ``-1`` / ``+1`` its edges.
* ``"robot"``: the action is an offset from the robot, ``pose[:2] + radius_m * a``, in
  the world (map) axes the observation is drawn in. The zero action is the robot's own
  position, so the AOU's snap (every target is snapped in this frame, see
  :func:`maslam.decision.aou.optimize_action`'s ``snap_free``) makes an untrained,
  zero-mean policy the "nearest boundary point" explorer, and training only has to
  learn when to go elsewhere. The window is ``2 * radius_m`` wide whatever the map's
  size, so the action's resolution does not shrink as the map grows.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.decision.errors import DecisionError
from maslam.structure.frame import ObservationFrame

ActionFrame = Literal["map", "robot"]
ACTION_FRAMES: tuple[str, ...] = ("map", "robot")


def action_to_world(
    action: ArrayLike,
    frame: ObservationFrame,
    pose: ArrayLike,
    *,
    action_frame: str = "map",
    radius_m: float = 10.0,
) -> NDArray[np.float64]:
    """World ``[x, y]`` (m) of the normalised ``action`` (2,) in ``action_frame``.

    ``frame``: the structured map's observation frame (used by ``"map"``); ``pose``: the
    robot's ``[x, y, yaw]`` in the same world frame (used by ``"robot"``).
    """
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise DecisionError(f"an action must be 2 finite numbers, got {action!r}")
    if action_frame == "map":
        return frame.obs_to_world(a)
    if action_frame == "robot":
        if not radius_m > 0:
            raise DecisionError(f"action radius must be > 0 m, got {radius_m}")
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
        return p[:2] + radius_m * a
    raise DecisionError(f"unknown action frame {action_frame!r}; valid: {', '.join(ACTION_FRAMES)}")
