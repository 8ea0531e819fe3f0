"""``maslam/Explore-v0``: one step = one waypoint decision (paper section III-D), fast mode.

Observation (the paper's ``S_t = (O_t, a_{t-1}, A_{t-1})``), a Dict:

* ``"map"``: the structured map ``M' = cat{M_d, M_v, M_p}``, float32 ``(3, F, G)``
  (``maslam.structure.StructuredMap.tensor``; M_d in {-1, 0, 1}, M_v / M_p in {0, 1});
* ``"prev_action"``: the previous action ``a_{t-1}`` in ``[-1, 1]^2`` (zeros at reset);
* ``"completeness"``: ``A_{t-1}``, covered explorable area / explorable area, in [0, 1].

Action: ``Box(-1, 1, (2,))``, mapped to world ``[x, y]`` through the structured map's
observation frame (``frame.obs_to_world``; or, with ``action_frame="robot"``, as an
offset from the robot, :mod:`maslam.decision.actions`), refined by the AOU
(:mod:`maslam.decision.aou`), planned with the grid planner on the current map, driven
by :class:`FastRobot` and mapped by :class:`FastMapper` with ground-truth poses (cheap;
evaluation uses the real SLAM). With the candidate head, an action that is a listed
row's (clipped) action stands for that row's point (:meth:`ExploreEnv.listed_point`),
even beyond the action box, as the explorer aims at the policy's chosen row.

Reward ``r_t = mu * DeltaC_t - ||L_t - L_{t-1}||_2`` (``mu = coverage_scale``, 0.02):
``DeltaC_t`` is the explorable area newly covered by the step -- cells of the world's
explorable mask that the mapper has seen, times the cell area -- counted in units of
``coverage_unit_m2`` (0.01 m^2, one cell at the paper's 0.1 m resolution), and ``L_t`` the
waypoint (world m) chosen at step t after the AOU (``L_{-1}``: the start position), so the
distance term is metres between consecutive waypoints. Both are independent of the
grid's own resolution; see docs/decision.md for the scale this gives.

Episode: ``episode_length`` (40) decisions (truncation), or terminated when the boundary
list L is empty (nothing left to explore; with the end-game on, when L is empty and no
point of the full-resolution L is feasible either, squeezed through a narrowed door
included), the AOU finds no feasible boundary point, or (with
``episode_done_completeness``) the completeness has reached that fraction.
With ``warmup_decisions = N > 0`` an episode starts after a uniform 0..N decisions of the
nearest-boundary demonstrator in the same run (``warmup_steps`` after reset), so that
training also sees half-explored maps; the episode's first observation then has no
previous action, and its distance term starts at the robot's position.
Worlds: env1 with probability ``env1_probability``, otherwise one of ``generated_worlds``
generated offices (seed and flavour drawn from the env's ``np_random``), or an explicit
``worlds=`` list. All randomness comes from the env's seeded generator.
"""

from __future__ import annotations

import copy
import functools
import logging
import math
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import ArrayLike, NDArray

from maslam.decision.actions import (
    ROW_MATCH_TOL,
    action_to_world,
    candidate_space,
    candidate_table,
    world_to_actions,
)
from maslam.decision.aou import (
    ActionOptimizationUnit,
    AouResult,
    approach_point,
    reachable_mask,
)
from maslam.decision.candidates import (
    Candidates,
    DirectBoundary,
    branch_choice,
    find_candidates,
    gain_choice,
    gain_ranking,
    look_around,
    marked_choice,
)
from maslam.decision.config import DecisionConfig
from maslam.decision.errors import DecisionError
from maslam.decision.explorer import FACE_MIN_TURN_RAD, unknown_near
from maslam.decision.teacher import (
    BoundaryScoreExplorer,
    demonstration_action,
    nearest_boundary_point,
)
from maslam.planning.costmap import Costmap
from maslam.planning.follower import blocked_clearance, polyline_blocked
from maslam.planning.planner import plan
from maslam.sim.generator import FLAVOURS, generate_office
from maslam.sim.mapping_fast import FastMapper
from maslam.sim.robot import FastRobot, PathResult
from maslam.sim.worlds import World, load_world
from maslam.slam import pose2
from maslam.structure.boundary import direct_boundary_points
from maslam.structure.config import StructureParams
from maslam.structure.state import StructureState
from maslam.structure.structured_map import StructuredMap

log = logging.getLogger(__name__)

ROLLOUT_SHORT_M = 10_000.0
"""Rollout demonstrator: metres of cost per unit of completeness a rollout ends short of
its target (0.01 short costs 100 m)."""

ENV_ID = "maslam/Explore-v0"
#: a robot shut in by a door the map narrowed decides with a footprint this much (m)
#: smaller (the run loop's ``eval.explore_squeeze_m``)
SQUEEZE_M = 0.05
_FLAVOURS = tuple(FLAVOURS)
#: a reached waypoint that uncovered less than this (m^2) goes into Q (never again);
#: the ma-slam explorer applies the same rule (``maslam.decision.masl.MIN_GAIN_M2``)
MIN_GAIN_M2 = 0.5


@functools.lru_cache(maxsize=64)
def _office(seed: int, area_m2: float, flavour: str) -> World:
    return generate_office(seed, target_area_m2=area_m2, flavour=flavour)


@functools.lru_cache(maxsize=8)
def _builtin(name: str) -> World:
    return load_world(name)


def training_world(seed: int, area_m2: float) -> World:
    """Generated office number ``seed`` (flavour cycles with the seed), cached."""
    return _office(int(seed), float(area_m2), _FLAVOURS[int(seed) % len(_FLAVOURS)])


class ExploreEnv(gym.Env):
    """Waypoint-level exploration in the fast simulator (see the module docstring).

    ``config``: a :class:`DecisionConfig` (defaults: the paper's values); keyword
    ``overrides`` replace its fields. ``worlds``: explicit built-in names or
    :class:`World` objects to draw from (uniformly) instead of env1 + generated offices.
    ``structure``: parameters of the structured map.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        config: DecisionConfig | None = None,
        *,
        worlds: Sequence[str | World] | None = None,
        structure: StructureParams | None = None,
        **overrides: Any,
    ) -> None:
        super().__init__()
        cfg = config if config is not None else DecisionConfig()
        if overrides:
            cfg = cfg.model_copy(update=overrides)
            DecisionConfig.model_validate(cfg.model_dump())
        self.cfg = cfg
        self.structure = structure if structure is not None else StructureParams()
        self._worlds = list(worlds) if worlds is not None else None
        if self._worlds is not None and not self._worlds:
            raise DecisionError("ExploreEnv: worlds= is an empty list")
        if self._worlds is None and cfg.generated_worlds == 0 and cfg.env1_probability < 1:
            raise DecisionError("ExploreEnv: generated_worlds=0 needs env1_probability=1")
        f, g = self.structure.map_rows, self.structure.map_cols
        obs_spaces: dict[str, spaces.Space[Any]] = {
            "map": spaces.Box(-1.0, 1.0, (3, f, g), dtype=np.float32),
            "prev_action": spaces.Box(-1.0, 1.0, (2,), dtype=np.float32),
            "completeness": spaces.Box(0.0, 1.0, (1,), dtype=np.float32),
        }
        if cfg.action_head == "candidate":
            obs_spaces["candidates"] = candidate_space(
                cfg.max_candidates, f, g, scores=cfg.candidate_scores
            )
        self.observation_space = spaces.Dict(obs_spaces)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.aou = ActionOptimizationUnit(
            enabled=cfg.aou, approach_m=cfg.approach_m, snap_free=cfg.action_frame == "robot"
        )
        self.world: World | None = None
        self._cands: Candidates | None = None
        self._rows: tuple[NDArray[np.float64], NDArray[np.float32]] | None = None
        # the last rollout choice: the points rolled out (world [x, y], m; the rule's
        # ranking) and their costs (m)
        self.rollout_costs: NDArray[np.float64] | None = None
        self.rollout_points: NDArray[np.float64] | None = None
        self.step_ms: list[float] = []
        self._squeezed = False  # this step decides with the squeezed footprint

    # ------------------------------------------------------------------ helpers
    def _pick_world(self) -> World:
        rng = self.np_random
        if self._worlds is not None:
            w = self._worlds[int(rng.integers(len(self._worlds)))]
            return _builtin(w) if isinstance(w, str) else w
        if self.cfg.generated_worlds == 0 or rng.random() < self.cfg.env1_probability:
            return _builtin("env1")
        seed = int(rng.integers(self.cfg.generated_worlds))
        return training_world(seed, self.cfg.generated_area_m2)

    def _integrate(self, res: PathResult) -> None:
        for pose, scan in zip(res.poses, res.scans, strict=True):
            self.mapper.integrate(pose, scan)
        self.grid = self.mapper.to_grid()

    def _covered_m2(self) -> float:
        assert self.world is not None
        seen = self.mapper.touched & self.world.explorable_mask
        return float(np.count_nonzero(seen)) * self.world.grid.resolution**2

    def _observe(self) -> dict[str, NDArray[np.float32]]:
        robot_window = self.cfg.observation_window == "robot"
        self._cands = None  # of this observation, once
        self._rows = None
        self.sm = StructuredMap.from_grid(
            self.grid,
            self.robot.ground_truth_pose(),
            self.structure,
            self.state,
            centre_scale=self.cfg.window_scale if robot_window else None,
        )
        obs = {
            "map": self.sm.tensor.copy(),
            "prev_action": self.prev_action.copy(),
            "completeness": np.array([self.completeness], dtype=np.float32),
        }
        if self.cfg.action_head == "candidate":
            cands = self.candidates()
            scores = self.cfg.candidate_scores
            obs["candidates"], order = candidate_table(
                cands.points,
                self.sm.frame,
                self.robot.ground_truth_pose(),
                max_candidates=self.cfg.max_candidates,
                rows=self.structure.map_rows,
                cols=self.structure.map_cols,
                action_frame=self.cfg.action_frame,
                radius_m=self.cfg.action_radius_m,
                path_m=cands.path_m if scores else None,
                view_m2=cands.view_m2 if scores else None,
            )
            # the listed points and their actions as the policy outputs them (clipped):
            # an action that is a row's stands for that row's point (see step)
            self._rows = (
                cands.points[order],
                np.clip(obs["candidates"][: len(order), 0:2], -1.0, 1.0),
            )
        return obs

    def listed_point(self, action: ArrayLike) -> NDArray[np.float64] | None:
        """Candidate head: the world point (m) of the first row of this observation's
        table whose clipped action ``action`` is (within ``ROW_MATCH_TOL``), else
        ``None``. A listed point beyond the action box has a clipped action that may
        lie nearer another point; the env aims at the row itself, as the explorer does
        with the policy's chosen row."""
        if self._rows is None:
            return None
        points, acts = self._rows
        if len(points) == 0:
            return None
        a = np.asarray(action, dtype=np.float64).reshape(1, 2)
        hit = np.flatnonzero(np.abs(acts - a).max(axis=1) <= ROW_MATCH_TOL)
        return points[hit[0]].copy() if len(hit) else None

    @property
    def completeness(self) -> float:
        assert self.world is not None
        return float(min(1.0, self.covered_m2 / self.world.explorable_area_m2))

    def demonstrated_point(self) -> NDArray[np.float64] | None:
        """The demonstrator's choice now (:mod:`maslam.decision.teacher`: the feasible
        point of L nearest by path; with ``demonstrator: boundary-score`` the one with
        the best explore_lite score; with ``boundary-gain`` the best trade of path cost
        against the unknown area visible from it), world ``[x, y]`` (m), or ``None``
        when no point of L is feasible."""
        if self.world is None:
            raise DecisionError("ExploreEnv: a demonstration needs reset() first")
        if self.cfg.demonstrator == "rollout":
            return self._rollout_point()
        if self.cfg.demonstrator == "boundary-gain":
            cands = self.candidates()
            k = gain_choice(
                cands, self.robot.ground_truth_pose(), min_view_m2=self.cfg.endgame_min_view_m2
            )
            return None if k is None else cands.points[k].copy()
        if self.cfg.demonstrator == "branch":
            cands = self.candidates()
            k = branch_choice(
                cands,
                self.robot.ground_truth_pose(),
                self.unexplored_mask(),
                self.world.grid,
                radius_m=self.cfg.branch_radius_m,
                min_area_m2=self.cfg.branch_min_m2,
                min_view_m2=self.cfg.endgame_min_view_m2,
            )
            return None if k is None else cands.points[k].copy()
        if self.cfg.demonstrator == "branch-model":
            cands = self.candidates()
            model = self._branch_model()
            k = marked_choice(
                cands,
                self.robot.ground_truth_pose(),
                model.marked(self.grid, cands),
                radius_m=model.radius_m,
                min_view_m2=self.cfg.endgame_min_view_m2,
            )
            return None if k is None else cands.points[k].copy()
        cm = self._demonstrator_costmap()
        score: dict[str, Any] = {}
        if self.cfg.demonstrator == "boundary-score":
            score = BoundaryScoreExplorer.score_arguments(self.grid, self.sm.boundary_points)
        got = nearest_boundary_point(
            self.sm.boundary_points,
            self.grid,
            self.robot.ground_truth_pose(),
            self.state,
            cm,
            approach_m=self.cfg.approach_m,
            **score,
        )
        return None if got is None else self.sm.boundary_points[got[0]].copy()

    def unexplored_mask(self) -> NDArray[np.bool_]:
        """Privileged: the true world's free cells not seen yet, ``(H, W)`` on the world
        grid (the branches of :func:`maslam.decision.candidates.true_branches`)."""
        assert self.world is not None
        return self.world.explorable_mask & ~self.mapper.touched

    def _branch_model(self) -> Any:
        """``decision.branch_model`` loaded once (torch is imported for it only)."""
        if not hasattr(self, "_branch"):
            from maslam.decision.masl import branch_model_of

            self._branch = branch_model_of(self.cfg.branch_model, self.cfg.branch_threshold)
            if self._branch is None:
                raise DecisionError("demonstrator 'branch-model' needs decision.branch_model")
        return self._branch

    def _rollout_point(self) -> NDArray[np.float64] | None:
        """The rollout demonstrator: of boundary-gain's ``rollout_candidates`` best
        points, the one with the shortest rollout (:meth:`rollout_path_m`); one step of
        policy improvement over the rule, with the true world (privileged)."""
        assert self.world is not None
        self.rollout_costs = None  # set below when there is a choice to make
        self.rollout_points = None
        cands = self.candidates()
        order = gain_ranking(
            cands, self.robot.ground_truth_pose(), min_view_m2=self.cfg.endgame_min_view_m2
        )[: self.cfg.rollout_candidates]
        if len(order) == 0:
            return None
        if len(order) == 1:
            return cands.points[order[0]].copy()
        costs = [self.rollout_path_m(cands.points[i]) for i in order]
        self.rollout_costs = np.asarray(costs, dtype=np.float64)
        self.rollout_points = cands.points[order].copy()
        return cands.points[order[int(np.argmin(costs))]].copy()

    def rollout_path_m(self, point: NDArray[np.float64]) -> float:
        """Path length (m) driven in a copy of this env that first aims at world
        ``point`` and then follows the rule boundary-gain until the completeness reaches
        ``rollout_done_completeness`` (or L is empty, or ``rollout_max_decisions``), plus
        ``ROLLOUT_SHORT_M`` per unit of completeness it stopped short of that. This env
        is unchanged. Fast mode is deterministic, so one rollout is the exact cost."""
        assert self.world is not None
        # the worlds are read-only: share them, copy the robot, the map and L
        memo: dict[int, Any] = {id(self.world): self.world, id(self.step_ms): []}
        if self._worlds is not None:
            memo[id(self._worlds)] = self._worlds
        sim = copy.deepcopy(self, memo)
        sim.cfg = self.cfg.model_copy(update={"demonstrator": "boundary-gain"})
        start = sim.path_length_m
        target: NDArray[np.float64] | None = point
        for _ in range(self.cfg.rollout_max_decisions):
            if target is None:
                break
            _, _, terminated, _, _ = sim.step(sim.action_for(target))
            if terminated or sim.completeness >= self.cfg.rollout_done_completeness:
                break
            target = sim.demonstrated_point()
        short = max(0.0, self.cfg.rollout_done_completeness - sim.completeness)
        # a rollout that stops short (L empty, nothing feasible) is not a shortcut
        return float(sim.path_length_m - start) + ROLLOUT_SHORT_M * short

    def candidates(self) -> Candidates:
        """This observation's candidates (:func:`maslam.decision.candidates.
        find_candidates`): the points of L the AOU can snap to now, nearest first, with
        their approach cells, path costs and views, on the full-footprint costmap; in the
        end-game (``endgame_min_view_m2 > 0``) also the full-resolution frontier's
        points. With ``follow_checks``, when none is feasible but L is not empty (a door
        the map narrowed), those of the footprint ``SQUEEZE_M`` smaller, through which
        :meth:`step` squeezes. The view is computed only when something reads it (the
        candidate scores, the boundary-gain and rollout demonstrators, the end-game)."""
        if self.world is None:
            raise DecisionError("ExploreEnv: candidates need reset() first")
        if self._cands is None:
            self._cands = self._find_candidates(self._demonstrator_costmap())
            if not len(self._cands) and self.cfg.follow_checks and self._boundary_left():
                # shut in by a door the map narrowed: step() then squeezes through (as
                # the run loop does), so the candidates are those of the squeezed
                # footprint; else the demonstrator would stop where the robot goes on
                self._cands = self._find_candidates(self._squeezed_costmap())
        return self._cands

    def _boundary_left(self) -> bool:
        """True while L has a point, or (with the end-game on) the full-resolution L has
        one: the structured map's density screening drops small remnants from L, and the
        end-game goes on with them."""
        if len(self.sm.boundary_points):
            return True
        if self.cfg.endgame_min_view_m2 <= 0:
            return False
        return len(direct_boundary_points(self.grid, self.structure, self.state)) > 0

    def _adds_points(self) -> bool:
        """Whether the candidates can hold points that are not in L (the end-game's, the
        stand-ins), which the AOU then snaps to as well."""
        return self.cfg.endgame_min_view_m2 > 0 or self.cfg.boundary_repair_m > 0

    def _find_candidates(self, cm: Costmap) -> Candidates:
        cfg = self.cfg
        endgame = cfg.endgame_min_view_m2
        repair = cfg.boundary_repair_m
        full = DirectBoundary(self.grid, self.structure, self.state)
        return find_candidates(
            self.sm.boundary_points,
            self.grid,
            self.robot.ground_truth_pose(),
            self.state,
            cm,
            approach_m=cfg.approach_m,
            direct=full.points if endgame > 0 or repair > 0 else None,
            min_view_m2=endgame,
            view=cfg.candidate_scores
            or cfg.demonstrator in ("boundary-gain", "rollout", "branch", "branch-model")
            or endgame > 0,
            repair_m=repair,
            cells=full.cells if repair > 0 else None,
        )

    def feasible_points(self) -> NDArray[np.float64]:
        """The points the AOU can snap to now (world ``(K, 2)`` m), nearest first
        (Euclidean): :meth:`candidates` (the demonstrator's candidates, what the snap
        loss of :func:`maslam.decision.imitation.behaviour_clone` ranks, and, the first
        ``max_candidates`` of them, the candidate head's ``candidates`` table)."""
        return self.candidates().points.copy()

    def _demonstrator_costmap(self) -> Costmap:
        """The map inflated with the full footprint (never squeezed): what the
        demonstrator and its recorded candidates are judged on."""
        return Costmap.from_grid(
            self.grid, robot_radius_m=self.cfg.robot_radius_m, margin_m=self.cfg.margin_m
        )

    def candidate_actions(self, points: NDArray[np.float64] | None = None) -> NDArray[np.float32]:
        """``points`` (world ``(K, 2)`` m, default :meth:`feasible_points`) as actions
        ``(K, 2)`` in the configured frame, *not* clipped to the action box (a point
        beyond it is still where the AOU snaps a clipped action to when it is the
        nearest)."""
        pts = self.feasible_points() if points is None else np.asarray(points).reshape(-1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2), dtype=np.float32)
        return world_to_actions(
            pts,
            self.sm.frame,
            self.robot.ground_truth_pose(),
            action_frame=self.cfg.action_frame,
            radius_m=self.cfg.action_radius_m,
        ).astype(np.float32)

    def demonstration(self) -> NDArray[np.float32] | None:
        """The demonstrator's action now: :meth:`demonstrated_point` as an action in the
        configured frame, or ``None`` when no point of L is feasible."""
        point = self.demonstrated_point()
        if point is None:
            return None
        return self.action_for(point)

    def action_for(self, point: NDArray[np.float64]) -> NDArray[np.float32]:
        """The action (clipped to the box) that points at world ``point`` (m) now."""
        return demonstration_action(
            point,
            self.sm.frame,
            self.robot.ground_truth_pose(),
            action_frame=self.cfg.action_frame,
            radius_m=self.cfg.action_radius_m,
        )

    # ---------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:
        super().reset(seed=seed)
        obs = self._fresh()
        warm = 0
        for _ in range(int(self.np_random.integers(self.cfg.warmup_decisions + 1))):
            a = self.demonstration()
            if a is None:
                break
            obs, _, terminated, _, _ = self.step(a)
            warm += 1
            if terminated:  # explored to the end: start this episode from scratch
                obs = self._fresh()
                warm = 0
                break
        if warm:
            # the episode starts here: no decision taken yet, no previous action
            self.steps = 0
            self.prev_action = np.zeros(2, dtype=np.float32)
            self.last_waypoint = self.robot.ground_truth_pose()[:2].copy()
            self.path_length_m = 0.0
            self.time_s = 0.0
            obs = self._observe()
        self.warmup_steps = warm
        assert self.world is not None
        return obs, {"world": self.world.name, "coverage": self.completeness}

    def _fresh(self) -> dict[str, NDArray[np.float32]]:
        """A new world and robot, one turn in place scanned: the start of a run."""
        self.world = self._pick_world()
        rseed = int(self.np_random.integers(2**31 - 1))
        self.robot = FastRobot(self.world, seed=rseed)
        self.mapper = FastMapper(self.world.grid, max_range=self.robot.lidar.range_max)
        self._integrate(self.robot.turn(2.0 * math.pi))
        self.state = StructureState(self.structure)
        self.covered_m2 = self._covered_m2()
        self.prev_action = np.zeros(2, dtype=np.float32)
        self.last_waypoint = self.robot.ground_truth_pose()[:2].copy()
        self.steps = 0
        self.path_length_m = 0.0
        self.time_s = 0.0
        return self._observe()

    def step(
        self, action: NDArray[np.float32]
    ) -> tuple[dict[str, NDArray[np.float32]], float, bool, bool, dict[str, Any]]:
        if self.world is None:
            raise DecisionError("ExploreEnv.step() before reset()")
        t0 = time.perf_counter()
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        pose = self.robot.ground_truth_pose()
        raw = self.listed_point(a)
        if raw is None:
            raw = action_to_world(
                a,
                self.sm.frame,
                pose,
                action_frame=self.cfg.action_frame,
                radius_m=self.cfg.action_radius_m,
            )
        self._squeezed = False
        cm = self._costmap()
        reach = reachable_mask(cm, pose)
        snap = self.sm.boundary_points
        if self._adds_points():  # the end-game's points and the stand-ins join L
            snap = self.candidates().snap_set(snap)
        res: AouResult = self.aou(raw, snap, self.grid, self.state, reachable=reach)
        if res.target is None and len(snap) and self.cfg.follow_checks:
            # Shut in by a door the map narrowed (the run loop squeezes the same way):
            # decide and drive once with a footprint SQUEEZE_M smaller and no margin.
            self._squeezed = True
            cm = self._costmap()
            reach = reachable_mask(cm, pose)
            res = self.aou(raw, snap, self.grid, self.state, reachable=reach)
            self._squeezed = res.target is not None
            if not self._squeezed:
                cm = self._costmap()
                reach = reachable_mask(cm, pose)
        self.steps += 1
        self.prev_action = a.astype(np.float32)
        info: dict[str, Any] = {
            "raw_target": raw,
            "aou_reason": res.reason,
            "aou_fired": res.snapped,
            "plan_reason": "",
            "path_length_m": 0.0,
            "squeezed": self._squeezed,
        }
        if res.target is None:
            obs = self._observe()
            info.update(target=None, coverage=self.completeness, delta_c_m2=0.0)
            self.step_ms.append((time.perf_counter() - t0) * 1e3)
            return obs, 0.0, True, False, info
        target = res.target
        dist = float(np.linalg.norm(target - self.last_waypoint))
        self.last_waypoint = target.copy()
        before = self.covered_m2
        goal = approach_point(self.grid, reach, target, self.cfg.approach_m)
        failed = goal is None
        if goal is not None:
            failed = not self._drive(cm, pose, goal, target, info)
        else:
            info["plan_reason"] = "no_approach"
        self.covered_m2 = self._covered_m2()
        gain = self.covered_m2 - before
        if failed or gain < MIN_GAIN_M2:
            self.state.exclude(target)
        reward = self.cfg.coverage_scale * gain / self.cfg.coverage_unit_m2 - dist
        if failed:
            reward -= self.cfg.unreachable_penalty
        obs = self._observe()
        done_at = self.cfg.episode_done_completeness
        terminated = (done_at is not None and self.completeness >= done_at) or not (
            len(self.sm.boundary_points)
            or (self.cfg.endgame_min_view_m2 > 0 and len(self.candidates()))
        )
        truncated = not terminated and self.steps >= self.cfg.episode_length
        info.update(
            target=target,
            goal=goal,
            delta_c_m2=gain,
            distance_m=dist,
            coverage=self.completeness,
            unreachable=failed,
        )
        self.step_ms.append((time.perf_counter() - t0) * 1e3)
        return obs, float(reward), terminated, truncated, info

    def _costmap(self) -> Costmap:
        """The current map inflated for this step's footprint (squeezed or not)."""
        if self._squeezed:
            return self._squeezed_costmap()
        return Costmap.from_grid(
            self.grid, robot_radius_m=self.cfg.robot_radius_m, margin_m=self.cfg.margin_m
        )

    def _squeezed_costmap(self) -> Costmap:
        """The map inflated with the footprint ``SQUEEZE_M`` smaller and no margin."""
        return Costmap.from_grid(
            self.grid, robot_radius_m=self.cfg.robot_radius_m - SQUEEZE_M, margin_m=0.0
        )

    def _plan(self, cm: Costmap, pose: NDArray[np.float64], goal: NDArray[np.float64]) -> Any:
        return plan(cm, pose, goal, planner="grid")

    def _drive(
        self,
        cm: Costmap,
        pose: NDArray[np.float64],
        goal: NDArray[np.float64],
        target: NDArray[np.float64],
        info: dict[str, Any],
    ) -> bool:
        """Plan to ``goal`` and drive there, mapping on the way; False when no plan.

        With ``follow_checks`` the path is driven in parts of ``scan_every_m`` as the
        run loop does (:class:`maslam.eval.explore.ExplorationRun`, fast mode): a scan
        that blocks the path ahead makes a new plan from here (at most 3), the target
        retires once no unknown cell is left within 1 m of it, and the robot then turns
        to face it.
        """
        pr = self._plan(cm, pose, goal)
        info["plan_reason"] = pr.reason
        if not (pr.ok and pr.path is not None):
            return False
        if not self.cfg.follow_checks:
            self._account(
                self.robot.follow_path(
                    pr.path, scan_every_m=self.cfg.scan_every_m, scan_at_start=False
                ),
                info,
            )
            return True
        clearance = blocked_clearance(cm.robot_radius_m, cm.margin_m)
        replans = 0
        path = pr.path
        while True:
            done_m, blocked = 0.0, False
            for part in self.robot.follow_path_in_parts(
                path[1:], self.cfg.scan_every_m, self.cfg.scan_every_m, scan_at_start=False
            ):
                self._account(part, info)
                done_m += part.length_m
                if not part.completed or not unknown_near(self.grid, target):
                    break
                if part.scans:
                    pts = pose2.transform_points(part.poses[-1], part.scans[-1].points())
                    if polyline_blocked(path, done_m, pts, clearance):
                        blocked = True
                        break
            if not blocked or replans >= 3:
                break
            replans += 1
            here = self.robot.ground_truth_pose()
            cm = self._costmap()
            again = self._plan(cm, here, goal)
            if not (again.ok and again.path is not None and len(again.path) >= 2):
                break
            path = again.path
        info["replans"] = replans
        here = self.robot.ground_truth_pose()
        turn = pose2.wrap_angle(math.atan2(*(target - here[:2])[::-1]) - here[2])
        if abs(float(turn)) >= FACE_MIN_TURN_RAD:
            self._account(self.robot.turn(float(turn)), info)
        self._look_around(info)
        return True

    def _look_around(self, info: dict[str, Any]) -> None:
        """The run loop's look round on arrival (``look_around_m2``; 0: off)."""
        n = look_around(
            lambda: self.grid,
            self.robot.ground_truth_pose,
            lambda t: self._account(self.robot.turn(t), info),
            self.cfg.look_around_m2,
            fov_rad=self.robot.lidar.fov_rad,
            range_m=self.robot.lidar.range_max,
        )
        if n:
            info["look_arounds"] = n

    def _account(self, res: PathResult, info: dict[str, Any]) -> None:
        """Map one motion's scans and add its length and time to the episode's."""
        self._integrate(res)
        self.path_length_m += res.length_m
        self.time_s += res.time_s
        info["path_length_m"] = info.get("path_length_m", 0.0) + res.length_m


def register_env() -> None:
    """Register ``maslam/Explore-v0`` with gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="maslam.decision.env:ExploreEnv")


register_env()
