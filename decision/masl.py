"""The ``ma-slam`` explorer: structured map -> RecurrentPPO policy -> AOU -> waypoint.

Usable as a library, without the simulator::

    ex = MaSlamExplorer(weights="runs/train/model.zip")
    ex.reset()
    d = ex.decide(grid, pose, state)     # Decision (target world m) or None when L is empty

Each decision builds the structured map (M', L) of the SLAM ``grid`` at ``pose``, feeds
``{map, prev_action, completeness}`` to the policy with the LSTM state carried over from
the previous decision (reset by :meth:`reset`: the first decision of a run is an
episode start), maps the action to the world through the structured map's frame and
applies the AOU. The returned target is a reachable cell at (or within ``approach_m``
of) the AOU's point; ``look_at`` is the AOU's point itself (the boundary to face).

Weights: ``weights=`` path, else ``decision/weights/ma-slam.zip`` in the package. A
missing file, a file that is no RecurrentPPO policy, or a policy trained on another
observation shape is a :class:`DecisionError` naming the file and the expected shape.

``completeness`` (the paper's ``A_{t-1}``): in training it is the covered fraction of the
world's explorable area; a deployed robot does not know that area, so it is
``known free area / explorable_area_m2`` when that is given, else an estimate: known free
area / (known free + unknown area inside the bounding box of the known cells grown by
2 m). The benchmark knows each world's explorable area and should pass it.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.decision.actions import CANDIDATE_COLUMNS, action_to_world, candidate_table
from maslam.decision.aou import (
    ActionOptimizationUnit,
    approach_point,
    optimize_action,
    reachable_mask,
)
from maslam.decision.candidates import (
    Candidates,
    DirectBoundary,
    behind_first_choice,
    check_behind_first,
    check_local_first,
    find_candidates,
    local_first_choice,
    marked_choice,
)
from maslam.decision.errors import DecisionError
from maslam.decision.explorer import Decision, register_explorer
from maslam.planning.costmap import Costmap
from maslam.slam.grid import OccupancyGrid
from maslam.structure.boundary import direct_boundary_points
from maslam.structure.config import StructureParams
from maslam.structure.state import StructureState
from maslam.structure.structured_map import StructuredMap

log = logging.getLogger(__name__)

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
DEFAULT_WEIGHTS = WEIGHTS_DIR / "ma-slam.zip"
#: a reached target whose trip uncovered less than this (m^2 of known area) goes into Q,
#: as in the training environment (``maslam.decision.env.MIN_GAIN_M2``)
MIN_GAIN_M2 = 0.5


def _trained_sections(weights: Path) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """The ``decision`` and ``structure`` config sections the policy in ``weights`` was
    trained with, ``({}, None)`` when unknown.

    Read from ``X.json`` beside ``X.zip`` (``decision_config``, ``structure_config``),
    else from the training run's ``model.json`` or resolved ``config.yaml``
    (``decision:``, ``structure:``) for a file in its ``checkpoints/``.
    """
    import json

    import yaml

    run = weights.parent.parent if weights.parent.name == "checkpoints" else weights.parent
    for side in (weights.with_suffix(".json"), run / "model.json", run / "config.yaml"):
        if not side.is_file():
            continue
        try:
            text = side.read_text()
            doc = json.loads(text) if side.suffix == ".json" else yaml.safe_load(text)
        except (OSError, ValueError, yaml.YAMLError):
            continue
        doc = doc or {}
        js = side.suffix == ".json"
        cfg = doc.get("decision_config" if js else "decision")
        if isinstance(cfg, dict):
            st = doc.get("structure_config" if js else "structure")
            return cfg, st if isinstance(st, dict) else None
    return {}, None


def _action_frame_of(cfg: dict[str, Any]) -> tuple[str, float]:
    """``(action_frame, action_radius_m)`` of a training run's decision section;
    ``("map", 10.0)`` when it predates the option (or is empty)."""
    return str(cfg.get("action_frame", "map")), float(cfg.get("action_radius_m", 10.0))


def _window_of(cfg: dict[str, Any]) -> int | None:
    """``centre_scale`` of a training run's observation window: ``None`` for the whole map
    (also when the run predates the option), else the robot window's ROIs per cell."""
    if str(cfg.get("observation_window", "map")) != "robot":
        return None
    return int(cfg.get("window_scale", 2))


def _trained_action_frame(weights: Path) -> tuple[str, float]:
    """``(action_frame, action_radius_m)`` the policy in ``weights`` was trained with
    (:func:`_trained_sections`)."""
    return _action_frame_of(_trained_sections(weights)[0])


def _candidate_rows(model: Any) -> tuple[int, bool]:
    """Rows of the ``candidates`` table ``model`` reads (its observation space), 0 when it
    reads none, and whether the table has the score columns (path cost, view)."""
    spaces_ = getattr(getattr(model, "observation_space", None), "spaces", None) or {}
    space = spaces_.get("candidates")
    if space is None:
        return 0, False
    return int(space.shape[0]), int(space.shape[1]) > len(CANDIDATE_COLUMNS)


def load_policy(path: str | Path, expected_map_shape: tuple[int, int, int]) -> Any:
    """Load a RecurrentPPO policy (CPU) and check its map observation shape."""
    p = Path(path)
    if not p.is_file():
        raise DecisionError(
            f"{p}: ma-slam weights file not found (train one with `maslam train --out DIR` "
            f"and pass weights=DIR/model.zip); expected observation map shape "
            f"{tuple(expected_map_shape)}"
        )
    from sb3_contrib import RecurrentPPO

    try:
        model = RecurrentPPO.load(str(p), device="cpu")
    except Exception as e:  # zip/pickle/torch errors of every kind
        raise DecisionError(f"{p}: not a RecurrentPPO policy file ({type(e).__name__}: {e})") from e
    space = getattr(model, "observation_space", None)
    spaces_ = getattr(space, "spaces", None)
    if not spaces_ or "map" not in spaces_:
        raise DecisionError(
            f"{p}: policy observation is not the ma-slam Dict (map, prev_action, completeness); "
            f"expected map shape {tuple(expected_map_shape)}"
        )
    got = tuple(int(v) for v in spaces_["map"].shape)
    if got != tuple(expected_map_shape):
        raise DecisionError(
            f"{p}: policy was trained on observation map shape {got}, expected "
            f"{tuple(expected_map_shape)} (structure.map_rows/map_cols)"
        )
    return model


def map_completeness(
    grid: OccupancyGrid, explorable_area_m2: float | None = None, *, pad_m: float = 2.0
) -> float:
    """``A``: known free area / ``explorable_area_m2`` (m^2), or, without it, the estimate
    known free / (known free + unknown area inside the known cells' bounding box grown by
    ``pad_m`` metres, clipped to the grid)."""
    free = grid.free_mask()
    free_m2 = float(np.count_nonzero(free)) * grid.cell_area_m2
    if explorable_area_m2 is not None and explorable_area_m2 > 0:
        return float(min(1.0, free_m2 / explorable_area_m2))
    known = ~grid.unknown_mask()
    if not known.any():
        return 0.0
    jj, ii = np.nonzero(known)
    k = round(pad_m / grid.resolution)
    j0, i0 = max(0, int(jj.min()) - k), max(0, int(ii.min()) - k)
    box = grid.unknown_mask()[j0 : int(jj.max()) + k + 1, i0 : int(ii.max()) + k + 1]
    unk_m2 = float(np.count_nonzero(box)) * grid.cell_area_m2
    return free_m2 / (free_m2 + unk_m2) if free_m2 + unk_m2 > 0 else 0.0


def branch_model_of(spec: Any, threshold: float | None = None) -> Any:
    """A :class:`maslam.decision.branch.BranchModel` from a model or a file path;
    ``None`` for ``None`` or ``""`` (torch is imported only for a model)."""
    if spec is None or (isinstance(spec, str) and not spec):
        return None
    if isinstance(spec, (str, Path)):
        from maslam.decision.branch import load_branch_model

        return load_branch_model(spec, threshold=threshold)
    return spec


class BoundaryTargetBook:
    """Q bookkeeping shared by the explorers that pick points of L.

    An unreachable approach target goes into Q with the boundary point it was chosen for
    (up to ``approach_m`` away); a reached one goes into Q when the next decision finds
    less than :data:`MIN_GAIN_M2` of new known area (the point cannot be observed from
    there). Subclasses set ``self._own_state`` before calling :meth:`_reset_book`, call
    :meth:`_begin` first in ``decide`` and :meth:`_chose` with the point they pick.
    """

    _own_state: StructureState

    def _reset_book(self) -> None:
        self._own_state.reset()
        self._state: StructureState = self._own_state
        self._last_target: NDArray[np.float64] | None = None
        self._last_known_m2 = 0.0
        self._reached = False

    def report_unreachable(self, target: NDArray[np.float64]) -> None:
        """The approach target could not be reached: it and its boundary point go into Q."""
        self._state.exclude(np.asarray(target, dtype=np.float64)[:2])
        if self._last_target is not None:
            self._state.exclude(self._last_target)
        self._last_target = None

    def report_reached(self, target: NDArray[np.float64]) -> None:
        """The robot arrived; the next decision checks what the trip uncovered."""
        self._reached = True

    def _begin(self, grid: OccupancyGrid, context: Any) -> tuple[StructureState, float]:
        """The run's state (``context`` when it is one, else our own) and the known area
        (m^2); the previous point goes into Q when reaching it uncovered too little."""
        state = context if isinstance(context, StructureState) else self._own_state
        self._state = state
        known_m2 = float(np.count_nonzero(~grid.unknown_mask())) * grid.cell_area_m2
        if (
            self._reached
            and self._last_target is not None
            and known_m2 - self._last_known_m2 < MIN_GAIN_M2
        ):
            state.exclude(self._last_target)
        self._reached = False
        return state, known_m2

    def _chose(self, point: NDArray[np.float64], known_m2: float) -> None:
        self._last_target = np.asarray(point, dtype=np.float64).copy()
        self._last_known_m2 = known_m2


@register_explorer("ma-slam")
class MaSlamExplorer(BoundaryTargetBook):
    """The paper's learned explorer (PPO + LSTM over the structured map, then the AOU)."""

    name = "ma-slam"

    def __init__(
        self,
        *,
        weights: str | Path | None = None,
        model: Any = None,
        aou: bool = True,
        deterministic: bool = True,
        structure: StructureParams | None = None,
        robot_radius_m: float = 0.25,
        margin_m: float = 0.0,
        approach_m: float = 1.0,
        explorable_area_m2: float | None = None,
        torch_threads: int = 1,
        direct_fallback: bool = True,
        action_frame: str | None = None,
        action_radius_m: float | None = None,
        observation_window: str | None = None,
        window_scale: int = 2,
        aou_refine_m: float = 0.0,
        endgame_min_view_m2: float | None = None,
        boundary_repair_m: float = 2.5,
        branch_model: Any = None,
        branch_threshold: float | None = None,
        local_first_m: float = 0.0,
        local_first_min_view_m2: float = 1.0,
        local_first_max_view_m2: float = 10.0,
        local_first_detour_m: float = 1.0,
        hidden_view: bool = False,
        behind_first_m: float = 0.0,
        behind_first_min_view_m2: float = 12.0,
        behind_first_max_m2: float = 40.0,
        behind_first_share: float = 0.25,
        stop_min_view_m2: float = 1.0,
        stop_view_per_m: float = 0.1,
        endgame_nearest_view_m2: float = 0.0,
        **_: Any,
    ) -> None:
        if not stop_min_view_m2 >= 0:
            raise DecisionError(
                f"stop_min_view_m2 must be >= 0 m^2 (0: stop only when L is empty), "
                f"got {stop_min_view_m2}"
            )
        #: the natural stop: no candidate shows this much unknown area (m^2;
        #: ``decision.stop_min_view_m2``; 0: only when L is empty)
        self.stop_min_view_m2 = float(stop_min_view_m2)
        if not stop_view_per_m >= 0:
            raise DecisionError(f"stop_view_per_m must be >= 0 m^2/m, got {stop_view_per_m}")
        #: ... plus this much view per metre of the candidate's path (m^2 / m)
        self.stop_view_per_m = float(stop_view_per_m)
        if not endgame_nearest_view_m2 >= 0:
            raise DecisionError(
                f"endgame_nearest_view_m2 must be >= 0 m^2 (0: off), got {endgame_nearest_view_m2}"
            )
        #: below this largest candidate view (m^2) the nearest candidate goes first
        self.endgame_nearest_view_m2 = float(endgame_nearest_view_m2)
        if not local_first_m >= 0:
            raise DecisionError(f"local_first_m must be >= 0 m (0: off), got {local_first_m}")
        if local_first_m > 0:
            check_local_first(
                local_first_m,
                local_first_min_view_m2,
                local_first_max_view_m2,
                local_first_detour_m,
            )
        #: pockets nearby that the chosen move would leave behind go first
        #: (``decision.local_first_m``; 0: off;
        #: :func:`maslam.decision.candidates.local_first_choice`)
        self.local_first = (
            {
                "local_m": float(local_first_m),
                "min_view_m2": float(local_first_min_view_m2),
                "max_view_m2": float(local_first_max_view_m2),
                "detour_m": float(local_first_detour_m),
            }
            if local_first_m > 0
            else None
        )
        if not behind_first_m >= 0:
            raise DecisionError(f"behind_first_m must be >= 0 m (0: off), got {behind_first_m}")
        if behind_first_m > 0:
            check_behind_first(
                behind_first_m, behind_first_min_view_m2, behind_first_max_m2, behind_first_share
            )
        #: a remnant room behind the chosen move goes first (``decision.behind_first_m``;
        #: 0: off; :func:`maslam.decision.candidates.behind_first_choice`)
        self.behind_first = (
            {
                "radius_m": float(behind_first_m),
                "min_view_m2": float(behind_first_min_view_m2),
                "max_total_m2": float(behind_first_max_m2),
                "max_share": float(behind_first_share),
            }
            if behind_first_m > 0
            else None
        )
        if not aou_refine_m >= 0:
            raise DecisionError(f"aou_refine_m must be >= 0 m, got {aou_refine_m}")
        self.aou_refine_m = float(aou_refine_m)
        if not boundary_repair_m >= 0:
            raise DecisionError(f"boundary_repair_m must be >= 0 m, got {boundary_repair_m}")
        #: stand-ins for L's infeasible points (``decision.boundary_repair_m``; 0: off)
        self.boundary_repair_m = float(boundary_repair_m)
        #: a candidate across a wall from its approach cell gets its point's view too
        #: (``decision.hidden_view``; session 35)
        self.hidden_view = bool(hidden_view)
        #: the learned branch test (:mod:`maslam.decision.branch`; ``decision.branch_model``):
        #: a candidate it marks within its radius goes first, in the rule's order, over the
        #: policy's choice (``None``: the policy alone)
        self.branch_model = branch_model_of(branch_model, branch_threshold)
        self.structure = structure if structure is not None else StructureParams()
        self.weights = Path(weights) if weights is not None else DEFAULT_WEIGHTS
        from_file = model is None
        # what the policy was trained with (its sidecar JSON or run config): the action
        # frame, the observation window and the structure parameters, unless given
        trained_cfg, trained_structure = (
            _trained_sections(self.weights) if from_file else ({}, None)
        )
        if trained_structure is not None:
            self.structure = self._structure_for(structure, trained_structure)
        shape = (3, self.structure.map_rows, self.structure.map_cols)
        if from_file:
            import torch

            torch.set_num_threads(torch_threads)
            model = load_policy(self.weights, shape)
        self.model = model
        self.deterministic = deterministic
        self.robot_radius_m = robot_radius_m
        self.margin_m = margin_m
        self.approach_m = approach_m
        self.explorable_area_m2 = explorable_area_m2
        self.direct_fallback = direct_fallback
        trained = _action_frame_of(trained_cfg)
        self.action_frame = action_frame if action_frame is not None else trained[0]
        self.action_radius_m = (
            float(action_radius_m) if action_radius_m is not None else float(trained[1])
        )
        if observation_window is None:
            self.centre_scale = _window_of(trained_cfg)
        elif observation_window == "robot":
            self.centre_scale = int(window_scale)
        elif observation_window == "map":
            self.centre_scale = None
        else:
            raise DecisionError(
                f"unknown observation window {observation_window!r}; valid: map, robot"
            )
        self.aou = ActionOptimizationUnit(
            enabled=aou, approach_m=approach_m, snap_free=self.action_frame == "robot"
        )
        #: rows of the candidate head's table (0: the policy reads no candidates), and
        #: whether its table has the path-cost and view columns
        self.max_candidates, self.candidate_scores = _candidate_rows(self.model)
        #: the end-game (``decision.endgame_min_view_m2``): that of the weights unless given
        self.endgame_min_view_m2 = (
            float(endgame_min_view_m2)
            if endgame_min_view_m2 is not None
            else float(trained_cfg.get("endgame_min_view_m2", 0.0))
        )
        if not self.endgame_min_view_m2 >= 0:
            raise DecisionError(
                f"endgame_min_view_m2 must be >= 0 m^2, got {self.endgame_min_view_m2}"
            )
        self._own_state = StructureState(self.structure)
        self.reset()

    def decision_fields(self) -> dict[str, Any]:
        """The ``decision:`` config fields this explorer acts with (those of its weights
        unless given): ``action_frame``, ``action_radius_m``, ``observation_window`` and,
        for the robot window, ``window_scale``."""
        out: dict[str, Any] = {
            "action_frame": self.action_frame,
            "action_radius_m": self.action_radius_m,
            "observation_window": "map" if self.centre_scale is None else "robot",
            "endgame_min_view_m2": self.endgame_min_view_m2,
        }
        if self.centre_scale is not None:
            out["window_scale"] = int(self.centre_scale)
        return out

    def _structure_for(
        self, given: StructureParams | None, trained: dict[str, Any]
    ) -> StructureParams:
        """The structure parameters to build M' and L with: those the weights were trained
        with, except the fields ``given`` sets explicitly (its ``model_fields_set``: a
        config's ``structure:`` section or ``MASLAM__STRUCTURE__*`` variables), which win
        with a warning when they differ from the trained ones."""
        mine = given if given is not None else StructureParams()
        try:
            then = StructureParams.model_validate(trained)
        except ValueError:  # an older or foreign section: keep the given parameters
            return mine
        explicit = {k: getattr(mine, k) for k in mine.model_fields_set}
        diff = {k: (getattr(then, k), v) for k, v in explicit.items() if getattr(then, k) != v}
        if diff:
            log.warning(
                "%s was trained with other structure parameters (trained, now): %s",
                self.weights,
                diff,
            )
        adopted = {
            k: v
            for k, v in then.model_dump().items()
            if k not in explicit and getattr(mine, k) != v
        }
        if adopted:
            log.info("%s: structure parameters of its training run: %s", self.weights, adopted)
        return then.model_copy(update=explicit)

    def reset(self, seed: int | None = None) -> None:
        """New run: LSTM state cleared (next decision is an episode start), own state,
        AOU counters and the previous action reset."""
        self.lstm_state: Any = None
        self.episode_start = True
        self._reset_book()
        self.prev_action = np.zeros(2, dtype=np.float32)
        self.aou.reset_counters()
        self.fallbacks = 0  # decisions that used the direct-extraction L
        self.last_candidates: Candidates | None = None  # what the last decision weighed
        self._table_order: NDArray[np.int64] = np.zeros(0, dtype=np.int64)
        self.refined = 0  # decisions whose AOU point the refinement replaced
        self.branch_firsts = 0  # decisions the branch test took over from the policy
        self.local_firsts = 0  # decisions that fetched a pocket left behind first
        self.behind_firsts = 0  # decisions that finished the side behind first
        self.view_stops = 0  # natural stops because no candidate was worth its trip
        self.nearest_firsts = 0  # end-game choices changed to the nearest candidate
        if seed is not None:
            import torch

            torch.manual_seed(seed)

    def _refine(
        self,
        point: NDArray[np.float64],
        boundary: NDArray[np.float64],
        grid: OccupancyGrid,
        pose: NDArray[np.float64],
        state: StructureState,
        cm: Costmap,
        reach: NDArray[np.bool_],
    ) -> NDArray[np.float64]:
        """The feasible point of ``boundary`` within ``aou_refine_m`` of the AOU's
        ``point`` (world m) with the best boundary-gain score; ``point`` when none."""
        # imported here: the teacher module imports this one (BoundaryTargetBook)
        from maslam.decision.teacher import BoundaryGainExplorer, nearest_boundary_point

        near = boundary[np.hypot(*(boundary - point).T) <= self.aou_refine_m]
        if len(near) < 2:
            return point
        got = nearest_boundary_point(
            near,
            grid,
            pose,
            state,
            cm,
            reachable=reach,
            approach_m=self.approach_m,
            **BoundaryGainExplorer.score_arguments(grid),
        )
        if got is None:
            return point
        best = near[got[0]].copy()
        self.refined += not np.array_equal(best, point)
        return best

    def _worth_a_trip(self, cands: Candidates) -> NDArray[np.bool_]:
        """Per candidate: its view reaches ``stop_min_view_m2`` plus ``stop_view_per_m``
        per metre of its path (what the natural stop and the end-game order count)."""
        path = np.asarray(cands.path_m, dtype=np.float64)
        return np.asarray(cands.view_m2) >= self.stop_min_view_m2 + self.stop_view_per_m * path

    def _chosen_candidate(self, cands: Candidates | None) -> NDArray[np.float64] | None:
        """The world point (m) of the candidate-table row the policy's last
        deterministic prediction chose; None for other heads, stochastic predictions, or
        a padding row."""
        pick = getattr(self.model.policy, "last_choice", None)
        # the table's rows as observation() listed them (none without the candidate head
        # or without candidates)
        order = self._table_order
        row = None if pick is None else int(pick.reshape(-1)[0])
        if row is None or cands is None or row >= len(order):
            return None
        return np.asarray(cands.points[order[row]], dtype=np.float64)

    def observation(
        self,
        sm: StructuredMap,
        grid: OccupancyGrid,
        cands: Candidates | None = None,
    ) -> dict[str, NDArray[np.float32]]:
        """The policy input for one decision; ``cands``: the points the AOU can snap to
        (:func:`maslam.decision.candidates.find_candidates`), listed for a policy with
        the candidate head."""
        obs = {
            "map": sm.tensor,
            "prev_action": self.prev_action.copy(),
            "completeness": np.array(
                [map_completeness(grid, self.explorable_area_m2)], dtype=np.float32
            ),
        }
        if self.max_candidates:
            c = Candidates.empty() if cands is None else cands
            obs["candidates"], self._table_order = candidate_table(
                c.points,
                sm.frame,
                sm.pose,
                max_candidates=self.max_candidates,
                rows=self.structure.map_rows,
                cols=self.structure.map_cols,
                action_frame=self.action_frame,
                radius_m=self.action_radius_m,
                path_m=c.path_m if self.candidate_scores else None,
                view_m2=c.view_m2 if self.candidate_scores else None,
            )
        return obs

    def decide(
        self, grid: OccupancyGrid, pose: NDArray[np.float64], context: Any = None
    ) -> Decision | None:
        state, known_m2 = self._begin(grid, context)
        pose = np.asarray(pose, dtype=np.float64).reshape(3)
        sm = StructuredMap.from_grid(
            grid, pose, state.params, state, centre_scale=self.centre_scale
        )
        boundary = sm.boundary_points
        fallback = False
        if len(boundary) == 0 and self.direct_fallback:
            # The structured map's density screening drops small frontier remnants, so
            # its L can run empty a few per cent short of the end; the full-resolution
            # frontier's L (same screening, same MeanShift) then still offers targets.
            boundary = direct_boundary_points(grid, state.params, state)
            fallback = len(boundary) > 0
        if len(boundary) == 0:
            return None
        self.fallbacks += fallback
        cm = Costmap.from_grid(grid, robot_radius_m=self.robot_radius_m, margin_m=self.margin_m)
        reach = reachable_mask(cm, pose)
        endgame = self.endgame_min_view_m2
        repair = self.boundary_repair_m
        cands = None
        branch = self.branch_model
        local = self.local_first
        behind = self.behind_first
        stop_view = self.stop_min_view_m2
        nearest_view = self.endgame_nearest_view_m2
        if (
            self.max_candidates
            or stop_view > 0
            or nearest_view > 0
            or endgame > 0
            or repair > 0
            or branch is not None
            or local is not None
            or behind is not None
        ):
            full = DirectBoundary(grid, state.params, state)
            cands = find_candidates(
                boundary,
                grid,
                pose,
                state,
                cm,
                reachable=reach,
                approach_m=self.approach_m,
                direct=full.points
                if (endgame > 0 or repair > 0) and not fallback and self.direct_fallback
                else None,
                cells=full.cells if repair > 0 else None,
                min_view_m2=endgame,
                view=self.candidate_scores
                or stop_view > 0
                or nearest_view > 0
                or endgame > 0
                or branch is not None
                or local is not None
                or behind is not None,
                repair_m=repair,
                hidden_view=self.hidden_view,
            )
        self.last_candidates = cands
        worth = None if cands is None else self._worth_a_trip(cands)
        if stop_view > 0 and worth is not None and len(worth) and not worth.any():
            # what is left are speckles, or remnants too small for their trips: the
            # natural stop (frontier's explorer drops its short frontiers the same way)
            self.view_stops += 1
            return None
        obs = self.observation(sm, grid, cands)
        action, self.lstm_state = self.model.predict(
            obs,
            state=self.lstm_state,
            episode_start=np.array([self.episode_start]),
            deterministic=self.deterministic,
        )
        self.episode_start = False
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        self.prev_action = a.astype(np.float32)
        raw = action_to_world(
            a, sm.frame, pose, action_frame=self.action_frame, radius_m=self.action_radius_m
        )
        chosen = self._chosen_candidate(cands)
        if chosen is not None:
            # the candidate head chose a listed point: aim at it, not at its action
            # clipped to the box (beyond the action radius that may snap elsewhere)
            raw = chosen
        nearest_first = False
        if nearest_view > 0 and cands is not None and worth is not None and len(cands):
            views = np.asarray(cands.view_m2, dtype=np.float64)
            if float(views.max()) < nearest_view:
                # only remnants are left: the policy ranks them by the view it learned
                # to trade against distance; the nearest goes first (frontier's end-game)
                if worth.any():
                    path = np.where(worth, np.asarray(cands.path_m, dtype=np.float64), np.inf)
                    k = int(np.argmin(path))
                    nearest_first = not np.array_equal(cands.points[k], raw)
                    raw = np.asarray(cands.points[k], dtype=np.float64)
                    self.nearest_firsts += nearest_first
        branch_first = False
        if branch is not None and cands is not None and len(cands):
            marked = branch.marked(grid, cands)
            k = marked_choice(cands, pose, marked, radius_m=branch.radius_m, min_view_m2=endgame)
            if k is not None and marked[k] and cands.path_m[k] <= branch.radius_m:
                # a side branch within reach goes first (docs/decision-history.md, session 25)
                branch_first = not np.array_equal(cands.points[k], raw)
                raw = np.asarray(cands.points[k], dtype=np.float64)
                self.branch_firsts += branch_first
        local_first = False
        if local is not None and cands is not None and len(cands):
            # the candidate the policy aimed at (the nearest to its raw target)
            k0 = int(np.argmin(np.hypot(*(cands.points - raw).T)))
            k = local_first_choice(cands, k0, **local)
            if k is not None:
                local_first = True
                raw = np.asarray(cands.points[k], dtype=np.float64)
                self.local_firsts += 1
        behind_first = False
        if behind is not None and cands is not None and len(cands):
            # the candidate the move aims at (the nearest to its target so far)
            k0 = int(np.argmin(np.hypot(*(cands.points - raw).T)))
            k = behind_first_choice(cands, k0, pose[:2], **behind)
            if k is not None:
                behind_first = True
                raw = np.asarray(cands.points[k], dtype=np.float64)
                self.behind_firsts += 1
        snap = boundary if cands is None else cands.snap_set(boundary)
        res = self.aou(raw, snap, grid, state, reachable=reach)
        if res.target is None and self.direct_fallback and not fallback:
            # L has points but none is feasible (excluded, or out of the robot's reach):
            # the full-resolution L may still have one; only when neither has is the
            # exploration over
            direct = direct_boundary_points(grid, state.params, state)
            if len(direct):
                alt = optimize_action(
                    raw,
                    direct,
                    grid,
                    state,
                    reachable=reach,
                    approach_m=self.aou.approach_m,
                    enabled=self.aou.enabled,
                    snap_free=self.aou.snap_free,
                )
                if alt.target is not None:
                    res, fallback = alt, True
                    self.fallbacks += 1
        if res.target is None:
            return None
        target = res.target
        if self.aou_refine_m > 0:
            target = self._refine(target, boundary, grid, pose, state, cm, reach)
        goal = approach_point(grid, reach, target, self.approach_m)
        self._chose(target, known_m2)
        return Decision(
            target=goal if goal is not None else target,
            look_at=target,
            info={
                "aou_point": res.target.tolist(),
                "refined": bool(not np.array_equal(target, res.target)),
                "action": a.tolist(),
                "raw_target": raw.tolist(),
                "aou_reason": res.reason,
                "aou_fired": res.snapped,
                "boundary_points": len(boundary),
                "direct_fallback": fallback,
                "branch_first": branch_first,
                "local_first": local_first,
                "behind_first": behind_first,
                "nearest_first": nearest_first,
            },
        )
