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

from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.decision.errors import DecisionError
from maslam.structure.frame import ObservationFrame

ActionFrame = Literal["map", "robot"]
ACTION_FRAMES: tuple[str, ...] = ("map", "robot")


#: two actions closer than this (max-norm, action units) are the same listed point's
#: (the candidate head's sampled row, read back by the env and by PPO's log-probability)
ROW_MATCH_TOL = 1.0e-5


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


#: columns of the candidate table (:func:`candidate_table`)
CANDIDATE_COLUMNS = ("ax", "ay", "cell", "inside", "valid")
#: bound of the candidate actions in the observation space (action units; a point 50
#: action radii away is far outside any window)
CANDIDATE_ACTION_BOUND = 50.0
#: the optional columns after them (``candidate_scores``): path cost (m), view (m^2)
CANDIDATE_SCORE_COLUMNS = ("path_m", "view_m2")
#: bounds of those columns (m: farther than any target in our worlds; m^2: above the
#: area of an 8 m lidar disc, 201 m^2)
CANDIDATE_PATH_BOUND_M = 500.0
CANDIDATE_VIEW_BOUND_M2 = 250.0


def world_to_actions(
    points: ArrayLike,
    frame: ObservationFrame,
    pose: ArrayLike,
    *,
    action_frame: str = "map",
    radius_m: float = 10.0,
) -> NDArray[np.float64]:
    """World points ``(K, 2)`` (m) as actions ``(K, 2)`` in ``action_frame``, not clipped:
    the inverse of :func:`action_to_world` for many points at once."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if action_frame == "map":
        return np.asarray(frame.world_to_obs(p), dtype=np.float64).reshape(-1, 2)
    if action_frame == "robot":
        if not radius_m > 0:
            raise DecisionError(f"action radius must be > 0 m, got {radius_m}")
        return (p - np.asarray(pose, dtype=np.float64).reshape(-1)[:2]) / radius_m
    raise DecisionError(f"unknown action frame {action_frame!r}; valid: {', '.join(ACTION_FRAMES)}")


def candidate_table(
    points: ArrayLike,
    frame: ObservationFrame,
    pose: ArrayLike,
    *,
    max_candidates: int,
    rows: int,
    cols: int,
    action_frame: str = "map",
    radius_m: float = 10.0,
    path_m: ArrayLike | None = None,
    view_m2: ArrayLike | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """The candidate head's observation of the feasible points of L.

    ``points``: world ``(K, 2)`` (m), the points the AOU can snap to now. They are taken
    nearest first (Euclidean distance from ``pose``), at most ``max_candidates``, into a
    float32 table ``(max_candidates, 5)`` whose columns are :data:`CANDIDATE_COLUMNS`:

    * ``ax, ay``: the point as an action in ``action_frame``, not clipped (bounded by
      :data:`CANDIDATE_ACTION_BOUND`);
    * ``cell``: the observation cell the point lies in, ``row * cols + col`` (clamped
      into the window);
    * ``inside``: 1 when the point lies inside the observation window, else 0;
    * ``valid``: 1 on a row that holds a point, 0 on the zero padding after them;
    * with ``path_m`` and ``view_m2`` (per point, aligned with ``points``), two more
      columns (:data:`CANDIDATE_SCORE_COLUMNS`): the path cost to the point (m, clipped
      to :data:`CANDIDATE_PATH_BOUND_M`) and the unknown area visible from it (m^2,
      clipped to :data:`CANDIDATE_VIEW_BOUND_M2`).

    Returns ``(table, order)``: ``order[i]`` is the index in ``points`` of row ``i``.
    """
    if max_candidates < 1:
        raise DecisionError(f"max_candidates must be >= 1, got {max_candidates}")
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    xy = np.asarray(pose, dtype=np.float64).reshape(-1)[:2]
    order = np.argsort(np.hypot(*(p - xy).T), kind="stable")[:max_candidates]
    scores = path_m is not None or view_m2 is not None
    if scores and (path_m is None or view_m2 is None):
        raise DecisionError("candidate_table: give both path_m and view_m2, or neither")
    width = len(CANDIDATE_COLUMNS) + (len(CANDIDATE_SCORE_COLUMNS) if scores else 0)
    table = np.zeros((max_candidates, width), dtype=np.float32)
    if len(order) == 0:
        return table, order.astype(np.int64)
    q = p[order]
    a = world_to_actions(q, frame, xy, action_frame=action_frame, radius_m=radius_m)
    gf = np.asarray(frame.world_to_cell(q), dtype=np.int64).reshape(-1, 2)
    col, row = gf[:, 0], gf[:, 1]
    inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
    cell = np.clip(row, 0, rows - 1) * cols + np.clip(col, 0, cols - 1)
    n = len(order)
    table[:n, 0:2] = np.clip(a, -CANDIDATE_ACTION_BOUND, CANDIDATE_ACTION_BOUND)
    table[:n, 2] = cell
    table[:n, 3] = inside
    table[:n, 4] = 1.0
    if scores:
        pm = np.asarray(path_m, dtype=np.float64).reshape(-1)
        vm = np.asarray(view_m2, dtype=np.float64).reshape(-1)
        if len(pm) != len(p) or len(vm) != len(p):
            raise DecisionError(
                f"candidate_table: {len(p)} points but {len(pm)} path costs, {len(vm)} views"
            )
        table[:n, 5] = np.clip(
            np.nan_to_num(pm[order], posinf=CANDIDATE_PATH_BOUND_M), 0.0, CANDIDATE_PATH_BOUND_M
        )
        table[:n, 6] = np.clip(vm[order], 0.0, CANDIDATE_VIEW_BOUND_M2)
    return table, order.astype(np.int64)


def candidate_space(max_candidates: int, rows: int, cols: int, *, scores: bool = False) -> Any:
    """The gymnasium ``Box`` of :func:`candidate_table`'s table (``scores``: with the
    path-cost and view columns)."""
    from gymnasium import spaces

    b = CANDIDATE_ACTION_BOUND
    low = [-b, -b, 0.0, 0.0, 0.0] + ([0.0, 0.0] if scores else [])
    high = [b, b, float(rows * cols - 1), 1.0, 1.0] + (
        [CANDIDATE_PATH_BOUND_M, CANDIDATE_VIEW_BOUND_M2] if scores else []
    )
    low = np.array(low, dtype=np.float32)
    high = np.array(high, dtype=np.float32)
    n = int(max_candidates)
    return spaces.Box(np.tile(low, (n, 1)), np.tile(high, (n, 1)), dtype=np.float32)
