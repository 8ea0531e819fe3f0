"""The explorer interface and its registry.

An explorer looks at the current SLAM map and pose (and, when it wants, the paper's
structured map and the run's exclusion set) and returns the next navigation target in
the SLAM map frame, or ``None`` when it considers the exploration done (the natural
stop). Explorers are registered by name; ``maslam explore --method NAME`` and the
benchmark runner look them up here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from maslam.decision.errors import DecisionError
from maslam.slam.grid import OccupancyGrid


@dataclass(frozen=True)
class Decision:
    """One explorer decision: a target (m, SLAM map frame), optionally a point to face on
    arrival (so a limited-FOV lidar sees the frontier), and why it was chosen.

    ``hold``: drive to the target even when the map around it is already known (the run
    loops then do not retire it on the way; for a target chosen for what the map cannot
    show yet, as the privileged ``oracle`` does). ``look_around_m2``: on arrival, look
    round with this threshold (m^2) instead of the run's ``decision.look_around_m2``."""

    target: NDArray[np.float64]
    look_at: NDArray[np.float64] | None = None
    info: dict[str, Any] = field(default_factory=dict)
    hold: bool = False
    look_around_m2: float | None = None


#: a target is retired once no unknown cell is left this close (m) to it
RETIRE_RADIUS_M = 1.0
#: on arrival the robot turns to face the boundary it came for when it is this far off (rad)
FACE_MIN_TURN_RAD = 0.35


def unknown_near(
    grid: OccupancyGrid, point: NDArray[np.float64], radius_m: float = RETIRE_RADIUS_M
) -> bool:
    """True while an unknown cell lies within ``radius_m`` (square window) of ``point``
    (m, map frame), or the point is off the map.

    The run loops retire a target once this turns False on the way there: the boundary
    it was chosen for has been seen, so the robot re-decides instead of driving on.
    """
    r = max(1, round(radius_m / grid.resolution))
    ij = grid.world_to_cell(np.asarray(point, dtype=np.float64).reshape(1, 2))[0]
    i0, i1 = max(ij[0] - r, 0), min(ij[0] + r + 1, grid.width)
    j0, j1 = max(ij[1] - r, 0), min(ij[1] + r + 1, grid.height)
    if i0 >= i1 or j0 >= j1:
        return True  # outside the current map: surely unknown
    return bool((grid.data[j0:j1, i0:i1] < 0).any())


@runtime_checkable
class Explorer(Protocol):
    """What the run loop needs from an exploration method."""

    name: str

    def reset(self, seed: int | None = None) -> None:
        """Forget everything from a previous run."""

    def decide(
        self, grid: OccupancyGrid, pose: NDArray[np.float64], context: Any
    ) -> Decision | None:
        """The next target, or ``None`` when nothing is left to explore.

        ``context`` carries the run's shared state (the structured-map state with the
        exclusion set Q, and the latest structured map when one was computed).
        """

    def report_unreachable(self, target: NDArray[np.float64]) -> None:
        """The planner could not reach ``target``: never pick it (or its surroundings) again."""


ExplorerFactory = Callable[..., Explorer]
_REGISTRY: dict[str, ExplorerFactory] = {}


def register_explorer(name: str) -> Callable[[ExplorerFactory], ExplorerFactory]:
    """Class decorator: make an explorer available under ``name``."""

    def deco(factory: ExplorerFactory) -> ExplorerFactory:
        if name in _REGISTRY:
            raise DecisionError(f"explorer {name!r} is registered twice")
        _REGISTRY[name] = factory
        return factory

    return deco


def explorer_names() -> list[str]:
    _load_builtin()
    return sorted(_REGISTRY)


def make_explorer(name: str, **kwargs: Any) -> Explorer:
    """Build the explorer registered as ``name``; unknown names list the valid ones."""
    _load_builtin()
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise DecisionError(
            f"unknown method {name!r}; valid methods: {', '.join(sorted(_REGISTRY))}"
        ) from None
    return factory(**kwargs)


def explorer_accepts(name: str, keyword: str) -> bool:
    """True when the explorer registered as ``name`` takes the keyword argument
    ``keyword`` (by name; a bare ``**kwargs`` does not count)."""
    import inspect

    _load_builtin()
    factory = _REGISTRY.get(name)
    if factory is None:
        return False
    try:
        return keyword in inspect.signature(factory).parameters
    except (TypeError, ValueError):
        return False


def _load_builtin() -> None:
    # Importing the modules registers their explorers.
    from maslam.decision import frontier, masl, oracle, teacher  # noqa: F401
