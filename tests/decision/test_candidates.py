"""The candidates of one decision: feasibility, path costs, views, the end-game, the rule."""

from __future__ import annotations

import numpy as np
import pytest
from _decision_grids import half_known_grid, small_training_config

from maslam.decision.actions import candidate_space, candidate_table
from maslam.decision.candidates import (
    Candidates,
    DirectBoundary,
    find_candidates,
    gain_choice,
    gain_ranking,
    heading_views_m2,
    visible_unknown_m2,
)
from maslam.decision.errors import DecisionError
from maslam.planning.costmap import Costmap
from maslam.slam.grid import OccupancyGrid
from maslam.structure.config import StructureParams
from maslam.structure.state import StructureState
from maslam.structure.structured_map import StructuredMap

POSE = np.array([1.0, 2.0, 0.0])


def _pocket_grid() -> OccupancyGrid:
    """The half-known room (free for x < 5 m, unknown beyond) with a 0.3 m unknown pocket
    around (1.55, 2.05): a remnant of L that shows almost nothing."""
    g = half_known_grid()
    d = g.data.copy()
    d[19:22, 14:17] = -1
    return OccupancyGrid(d, g.resolution, g.origin)


def _scored_config(**overrides: object):
    """A small robot-frame training config for the candidate head with the score
    columns (8 rows unless overridden)."""
    base: dict[str, object] = {
        "action_head": "candidate",
        "action_frame": "robot",
        "observation_window": "robot",
        "max_candidates": 8,
        "candidate_scores": True,
    }
    return small_training_config(**{**base, **overrides})


def _saved_candidate_weights(path, **overrides: object):
    """An untrained robot-frame candidate-head policy saved at ``path`` with its
    ``.json`` config, as an explorer loads it."""
    import json

    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    cfg = _scored_config(**overrides)
    make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0).save(str(path))
    path.with_suffix(".json").write_text(json.dumps({"decision_config": cfg.model_dump()}))
    return path


def test_heading_views_face_the_unknown_and_walls_block_them() -> None:
    data = np.zeros((120, 120), dtype=np.int8)  # 6 m x 6 m at 0.05 m, free
    data[:, 80:] = -1  # unknown east of x = 4 m
    grid = OccupancyGrid(data, 0.05, np.zeros(3))
    p = np.array([3.0, 3.0])
    east, north, west = heading_views_m2(grid, p, np.array([0.0, np.pi / 2, np.pi]))
    assert east > 2.0 and west == 0.0
    assert 0.0 < north < east  # half of the field of view reaches the unknown side
    # a full-circle field of view sees each cell once, as the 360-degree gain does
    full = heading_views_m2(grid, p, np.array([0.0, 1.0]), fov_rad=2 * np.pi, range_m=3.0)
    assert full[0] == pytest.approx(full[1])
    assert full[0] == pytest.approx(visible_unknown_m2(grid, p[None], range_m=3.0, rays=180)[0])
    data[:, 70] = 100  # a wall between the robot and the unknown
    walled = heading_views_m2(OccupancyGrid(data, 0.05, np.zeros(3)), p, np.array([0.0]))
    assert walled[0] == 0.0
    with pytest.raises(DecisionError):
        heading_views_m2(grid, p, np.array([0.0]), fov_rad=0.0)


def test_find_candidates_keeps_the_feasible_points_nearest_first() -> None:
    grid = _pocket_grid()
    cm = Costmap.from_grid(grid, robot_radius_m=0.25)
    state = StructureState()
    state.exclude(np.array([4.9, 3.4]))
    boundary = np.array([[4.9, 1.0], [1.55, 2.05], [9.0, 2.0], [4.9, 3.4], [3.0, 1.5]])
    c = find_candidates(boundary, grid, POSE, state, cm, range_m=3.0)
    # excluded (in Q) and unreachable (deep in unknown space) points are not candidates
    np.testing.assert_array_equal(c.points, boundary[[1, 4, 0]])
    assert not c.direct.any()
    # path costs along the grid: at least the straight line, not much more in an open room
    straight = np.hypot(*(c.goals - POSE[:2]).T)
    assert np.all(c.path_m >= straight - 0.15) and np.all(c.path_m <= 1.2 * straight + 0.3)
    np.testing.assert_allclose(c.view_m2, visible_unknown_m2(grid, c.goals, range_m=3.0))
    # the frontier point shows far more than the pocket
    assert c.view_m2[2] > 5.0 > c.view_m2[0]
    blind = find_candidates(boundary, grid, POSE, state, cm, view=False)
    np.testing.assert_array_equal(blind.points, c.points)
    assert not blind.view_m2.any()
    assert len(find_candidates(np.zeros((0, 2)), grid, POSE, state, cm)) == 0


def test_the_endgame_adds_the_full_resolution_points_when_L_shows_too_little() -> None:
    grid = _pocket_grid()
    cm = Costmap.from_grid(grid, robot_radius_m=0.25)
    state = StructureState()
    remnant = np.array([[1.55, 2.05]])
    direct = np.array([[4.9, 1.0]])
    v = visible_unknown_m2(grid, np.vstack([remnant, direct]), range_m=3.0)
    assert v[1] > v[0]
    between = 0.5 * (v[0] + v[1])

    def cands(min_view: float, boundary: np.ndarray = remnant) -> Candidates:
        return find_candidates(
            boundary, grid, POSE, state, cm, direct=direct, min_view_m2=min_view, range_m=3.0
        )

    # off, or L shows enough: L alone
    assert len(cands(0.0)) == 1 and len(cands(0.5 * v[0])) == 1
    # L shows too little: the full-resolution points join, flagged
    end = cands(between)
    assert len(end) == 2 and end.direct.tolist() == [False, True]
    np.testing.assert_array_equal(end.snap_set(remnant), np.vstack([remnant, direct]))
    np.testing.assert_array_equal(cands(0.0).snap_set(remnant), remnant)
    # and the rule prefers the point that shows enough, though it is farther
    k = gain_choice(end, POSE, gain_scale=0.0, min_view_m2=between)
    assert end.direct[k]
    assert not end.direct[gain_choice(end, POSE, gain_scale=0.0)]
    # given as a function, the full-resolution L is computed only when it is needed
    calls: list[int] = []

    def lazy() -> np.ndarray:
        calls.append(1)
        return direct

    lazy_kw = {"direct": lazy, "range_m": 3.0}
    assert len(find_candidates(remnant, grid, POSE, state, cm, min_view_m2=0.0, **lazy_kw)) == 1
    assert not calls
    assert len(find_candidates(remnant, grid, POSE, state, cm, min_view_m2=between, **lazy_kw)) == 2
    assert len(calls) == 1
    # no feasible point of L at all: the full-resolution points, end-game or not
    state.exclude(remnant)
    assert cands(0.0).direct.all() and len(cands(0.0)) == 1


def test_stand_ins_replace_the_infeasible_points_of_L() -> None:
    """An ROI-centre point of L beyond reach (1.3 m into the unknown) gives way to the
    nearest feasible full-resolution point within ``repair_m``; feasible points stay."""
    grid = half_known_grid()
    cm = Costmap.from_grid(grid, robot_radius_m=0.25)
    state = StructureState()
    deep, near = np.array([6.3, 2.0]), np.array([3.0, 1.5])
    boundary = np.vstack([near, deep])
    # the full-resolution L: two frontier points, the first nearer the deep point
    direct = np.array([[4.9, 2.1], [4.9, 3.6], [9.0, 2.0]])

    def cands(repair_m: float, **kw: object) -> Candidates:
        return find_candidates(
            boundary, grid, POSE, state, cm, direct=direct, repair_m=repair_m, range_m=3.0, **kw
        )

    # off: the deep point is simply dropped
    np.testing.assert_array_equal(cands(0.0).points, near[None])
    # on: its stand-in is the nearest feasible frontier point, flagged as full-resolution
    # and in the AOU's snap set
    got = cands(2.5)
    np.testing.assert_array_equal(got.points, np.vstack([near, direct[0]]))
    assert got.direct.tolist() == [False, True]
    assert any(np.allclose(p, direct[0]) for p in got.snap_set(boundary))
    # feasible points keep their costs and views; the stand-in gets its own
    off = cands(0.0)
    assert got.path_m[0] == off.path_m[0] and got.view_m2[0] == off.view_m2[0]
    assert got.view_m2[1] > 0
    # too short a reach: nothing to stand in (the frontier is 1.4 m from the deep point)
    np.testing.assert_array_equal(cands(1.0).points, near[None])
    # a point in Q cannot stand in: the next nearest does (2.1 m away), if within reach
    state.exclude(direct[0])
    np.testing.assert_array_equal(cands(2.5).points, np.vstack([near, direct[1]]))
    np.testing.assert_array_equal(cands(2.0).points, near[None])
    with pytest.raises(DecisionError, match="repair_m"):
        cands(-1.0)


def test_stand_ins_from_the_frontier_cells() -> None:
    """With the full-resolution frontier's cells given, a stand-in is the nearest feasible
    cell: it is found where every MeanShift representative lies beyond ``repair_m``
    (session 37's stalled corridor start), and a cell in Q or out of reach is skipped."""
    grid = half_known_grid()
    cm = Costmap.from_grid(grid, robot_radius_m=0.25)
    state = StructureState()
    near, deep = np.array([3.0, 1.5]), np.array([6.3, 2.0])
    boundary = np.vstack([near, deep])
    reps = np.array([[4.9, 5.5]])  # the full-resolution L: one representative, far off
    cells = np.array([[4.9, 3.9], [4.9, 2.2], [4.9, 2.9], [7.0, 2.0]])

    def cands(**kw: object) -> Candidates:
        return find_candidates(
            boundary, grid, POSE, state, cm, direct=reps, repair_m=2.5, range_m=3.0, **kw
        )

    # representatives only: nothing within 2.5 m of the deep point stands in for it
    np.testing.assert_array_equal(cands().points, near[None])
    # cells: the nearest feasible one (1.42 m) does; the cell in the unknown (7.0, 2.0) is
    # nearer (0.7 m) but has no reachable cell within approach_m
    got = cands(cells=cells)
    np.testing.assert_array_equal(got.points, np.vstack([near, cells[1]]))
    assert got.direct.tolist() == [False, True]
    # a function is called for them; a cell in Q gives way to the next nearest (Q's
    # radius, 0.5 m, does not cover it)
    state.exclude(cells[1])
    got = cands(cells=lambda: cells)
    np.testing.assert_array_equal(got.points, np.vstack([near, cells[2]]))
    # without repair_m the cells are not used
    off = find_candidates(boundary, grid, POSE, state, cm, direct=reps, cells=cells, range_m=3.0)
    np.testing.assert_array_equal(off.points, near[None])


def test_direct_boundary_computes_once_and_matches_the_direct_set(monkeypatch) -> None:
    """:class:`DirectBoundary` gives the direct set's L and its screened cells, with at
    most one MeanShift, and only when the points are asked for."""
    import maslam.decision.candidates as cmod
    from maslam.structure.boundary import direct_boundary_sets

    grid = half_known_grid()
    state = StructureState()
    calls: list[int] = []
    real = cmod.direct_boundary_sets

    def counting(*args: object):
        calls.append(1)
        return real(*args)

    monkeypatch.setattr(cmod, "direct_boundary_sets", counting)
    want = direct_boundary_sets(grid, state.params, state)
    # the cells alone need no MeanShift
    full = DirectBoundary(grid, state.params, state)
    np.testing.assert_array_equal(full.cells(), want.feasible)
    assert calls == []
    # the points run it once, and the cells are then the sets' own
    full = DirectBoundary(grid, state.params, state)
    np.testing.assert_array_equal(full.points(), want.points)
    np.testing.assert_array_equal(full.points(), want.points)
    np.testing.assert_array_equal(full.cells(), want.feasible)
    assert len(calls) == 1 and len(full.cells()) > len(full.points()) > 0


def test_the_rule_and_the_env_take_the_stand_ins(monkeypatch) -> None:
    """boundary-gain and the env pass ``repair_m`` / ``decision.boundary_repair_m`` on."""
    from maslam.decision.teacher import BoundaryGainExplorer

    assert BoundaryGainExplorer(repair_m=2.5).repair_m == 2.5
    with pytest.raises(DecisionError, match="repair_m"):
        BoundaryGainExplorer(repair_m=-0.5)
    cfg = small_training_config(boundary_repair_m=2.5, demonstrator="boundary-gain")
    from maslam.decision.env import ExploreEnv

    env = ExploreEnv(cfg)
    env.reset(seed=3)
    calls: list[float] = []
    import maslam.decision.env as env_module

    real = env_module.find_candidates

    def spy(*args: object, **kw: object) -> Candidates:
        calls.append(float(kw["repair_m"]))
        assert kw["direct"] is not None  # the full-resolution L is there to stand in
        assert callable(kw["cells"])  # and its cells, to stand in from
        return real(*args, **kw)

    monkeypatch.setattr(env_module, "find_candidates", spy)
    env._cands = None
    env.candidates()
    assert calls and calls[0] == 2.5


def test_the_branch_rule_leaves_the_largest_branch_for_last() -> None:
    """Privileged rule ``branch``: a nearby separate branch of enough area goes before the
    rule's choice in the largest branch; too far, too small, or seen already: the rule."""
    from maslam.decision.candidates import branch_choice

    grid = OccupancyGrid(np.zeros((100, 100), dtype=np.int8), 0.1, (0.0, 0.0, 0.0))
    big = np.zeros((100, 100), dtype=bool)
    big[:, 60:] = True  # x 6-10 m: 40 m^2, the largest branch
    room = np.zeros_like(big)
    room[0:25, 0:20] = True  # x 0-2, y 0-2.5 m: 5 m^2
    tiny = np.zeros_like(big)
    tiny[80:90, 0:10] = True  # 1 m^2
    pts = np.array([[6.0, 5.0], [2.0, 1.0], [1.0, 8.5]])
    cands = Candidates(
        pts, pts.copy(), np.array([2.0, 4.0, 3.0]), np.array([40.0, 5.0, 1.0]), np.zeros(3, bool)
    )
    pose = np.array([4.0, 5.0, 0.0])
    unexplored = big | room | tiny
    assert gain_choice(cands, pose) == 0  # the rule: into the largest branch
    assert branch_choice(cands, pose, unexplored, grid) == 1  # the room first
    assert branch_choice(cands, pose, unexplored, grid, radius_m=3.0) == 0  # room too far
    assert branch_choice(cands, pose, unexplored, grid, min_area_m2=6.0) == 0  # too small
    assert branch_choice(cands, pose, big | tiny, grid) == 0  # the room is seen already
    assert branch_choice(Candidates.empty(), pose, unexplored, grid) is None
    with pytest.raises(DecisionError, match="shape"):
        branch_choice(cands, pose, unexplored[:50], grid)


def test_the_env_demonstrates_the_branch_rule() -> None:
    from maslam.decision.env import ExploreEnv

    env = ExploreEnv(small_training_config(demonstrator="branch"))
    env.reset(seed=2)
    point = env.demonstrated_point()
    assert point is not None
    assert np.isclose(np.hypot(*(env.candidates().points - point).T), 0).any()


def test_gain_choice_trades_path_against_view() -> None:
    goals = np.array([[2.0, 2.0], [6.0, 2.0], [4.0, 2.0], [1.05, 2.0]])
    c = Candidates(
        points=goals.copy(),
        goals=goals,
        path_m=np.array([1.0, 5.0, 3.0, 0.05]),
        view_m2=np.array([0.0, 60.0, 10.0, 90.0]),
        direct=np.zeros(4, dtype=bool),
    )
    # the point at the robot (within min_distance_m) is skipped while others exist
    assert gain_choice(c, POSE, gain_scale=0.1) == 1  # 5 - 6 beats 1 - 0 and 3 - 1
    assert gain_choice(c, POSE, gain_scale=0.01) == 0  # nearly the nearest point
    assert gain_choice(c, POSE, gain_scale=0.01, min_view_m2=20.0) == 1
    assert gain_choice(c, POSE, gain_scale=0.1, min_distance_m=0.0) == 3
    assert gain_choice(Candidates.empty(), POSE) is None
    # the ranking: best first, filtered points left out, its head is the choice
    np.testing.assert_array_equal(gain_ranking(c, POSE, gain_scale=0.1), [1, 0, 2])
    np.testing.assert_array_equal(gain_ranking(c, POSE, gain_scale=0.01), [0, 2, 1])
    np.testing.assert_array_equal(gain_ranking(c, POSE, gain_scale=0.01, min_view_m2=20.0), [1])
    assert len(gain_ranking(Candidates.empty(), POSE)) == 0


def test_the_rollout_demonstrator_takes_the_shortest_rollout_of_the_rules_best() -> None:
    from maslam.decision.env import ExploreEnv

    cfg = small_training_config(
        action_head="candidate",
        action_frame="robot",
        observation_window="robot",
        demonstrator="rollout",
        candidate_scores=True,
        endgame_min_view_m2=2.0,
        rollout_candidates=3,
        rollout_done_completeness=0.9,
        look_around_m2=0.0,  # the scenario below was picked without the look round
    )
    env = ExploreEnv(cfg)
    env.reset(seed=5)
    pose = env.robot.ground_truth_pose()
    c = env.candidates()
    best = gain_ranking(c, pose, min_view_m2=2.0)[:3]
    assert len(best) >= 2
    grid, length = env.grid.data.copy(), env.path_length_m
    costs = [env.rollout_path_m(c.points[i]) for i in best]
    # a rollout leaves the env as it was, and repeats exactly (fast mode)
    np.testing.assert_array_equal(env.grid.data, grid)
    assert env.path_length_m == length and np.array_equal(env.robot.ground_truth_pose(), pose)
    assert env.rollout_path_m(c.points[best[1]]) == costs[1]
    assert 0.0 < min(costs) < 1000.0  # a rollout that reached 90 % (no shortfall cost)
    assert int(np.argmin(costs)) != 0  # here the rule's own first choice drives longer
    got = env.demonstrated_point()
    np.testing.assert_array_equal(got, c.points[best[int(np.argmin(costs))]])
    np.testing.assert_allclose(env.rollout_costs, costs)
    np.testing.assert_array_equal(env.rollout_points, c.points[best])
    # with one candidate it is the rule itself
    one = ExploreEnv(cfg.model_copy(update={"rollout_candidates": 1}))
    one.reset(seed=5)
    np.testing.assert_array_equal(one.demonstrated_point(), c.points[best[0]])


def test_candidate_table_with_scores(half_known: OccupancyGrid) -> None:
    sm = StructuredMap.from_grid(half_known, POSE, StructureParams(), centre_scale=2)
    pts = np.array([[6.0, 2.0], [2.5, 2.0], [4.0, 3.0]])
    path = np.array([5.0, np.inf, 3.2])
    view = np.array([12.0, 400.0, 0.5])
    table, order = candidate_table(
        pts, sm.frame, POSE, max_candidates=4, rows=32, cols=64, path_m=path, view_m2=view
    )
    assert table.shape == (4, 7)
    np.testing.assert_array_equal(order, [1, 2, 0])
    # aligned with the nearest-first rows; no path -> the bound; views clipped
    np.testing.assert_allclose(table[:3, 5], [500.0, 3.2, 5.0], rtol=1e-6)
    np.testing.assert_allclose(table[:3, 6], [250.0, 0.5, 12.0], rtol=1e-6)
    assert candidate_space(4, 32, 64, scores=True).contains(table)
    assert not candidate_space(4, 32, 64).contains(table)
    with pytest.raises(DecisionError, match="both"):
        candidate_table(pts, sm.frame, POSE, max_candidates=4, rows=32, cols=64, path_m=path)
    with pytest.raises(DecisionError, match="path costs"):
        candidate_table(
            pts, sm.frame, POSE, max_candidates=4, rows=32, cols=64, path_m=path[:2], view_m2=view
        )


def test_the_env_scores_its_candidates_and_the_clone_follows_the_rule() -> None:
    torch = pytest.importorskip("torch")
    from stable_baselines3.common.env_checker import check_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.imitation import behaviour_clone, collect_demonstrations
    from maslam.decision.policy import CandidateMapFeatures, make_model

    cfg = small_training_config(
        action_head="candidate",
        action_frame="robot",
        observation_window="robot",
        max_candidates=16,
        demonstrator="boundary-gain",
        candidate_scores=True,
        endgame_min_view_m2=2.0,
    )
    check_env(ExploreEnv(cfg), warn=True)
    env = ExploreEnv(cfg)
    obs, _ = env.reset(seed=3)
    c = env.candidates()
    n = min(len(c), 16)
    assert obs["candidates"].shape == (16, 7) and n > 1
    np.testing.assert_allclose(obs["candidates"][:n, 5], c.path_m[:n], rtol=1e-5)
    np.testing.assert_allclose(obs["candidates"][:n, 6], c.view_m2[:n], rtol=1e-5)
    # the demonstrator is the rule on these candidates
    want = c.points[gain_choice(c, env.robot.ground_truth_pose(), min_view_m2=2.0)]
    np.testing.assert_array_equal(env.demonstrated_point(), want)

    torch.manual_seed(0)
    d = collect_demonstrations(cfg, 4, seed=2)
    model = make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0)
    fe = model.policy.features_extractor
    assert isinstance(fe, CandidateMapFeatures) and fe.scores
    hist = behaviour_clone(model, d, epochs=30, batch_episodes=4, learning_rate=3e-3, threads=1)
    assert hist[-1]["candidate_hit"] >= 0.9 > hist[0]["candidate_hit"]


def test_the_explorer_reads_scores_and_endgame_from_its_weights(tmp_path, half_known) -> None:
    pytest.importorskip("torch")
    from maslam.decision.masl import MaSlamExplorer

    path = _saved_candidate_weights(tmp_path / "scored.zip", endgame_min_view_m2=3.0)
    ex = MaSlamExplorer(weights=path)
    assert (ex.max_candidates, ex.candidate_scores, ex.endgame_min_view_m2) == (8, True, 3.0)
    assert ex.decision_fields()["endgame_min_view_m2"] == 3.0
    assert MaSlamExplorer(weights=path, endgame_min_view_m2=0.0).endgame_min_view_m2 == 0.0
    with pytest.raises(DecisionError, match="endgame"):
        MaSlamExplorer(weights=path, endgame_min_view_m2=-1.0)
    state = StructureState()
    d = ex.decide(half_known, POSE, state)
    assert d is not None
    sm = StructuredMap.from_grid(half_known, POSE, state.params, state, centre_scale=2)
    obs = ex.observation(
        sm,
        half_known,
        find_candidates(sm.boundary_points, half_known, POSE, state, Costmap.from_grid(half_known)),
    )
    table = obs["candidates"]
    assert table.shape == (8, 7) and table[0, 4] == 1.0 and table[0, 6] > 0


def test_the_rule_prior_starts_the_candidate_head_at_the_rule() -> None:
    pytest.importorskip("torch")
    from _decision_grids import replay_actions
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.imitation import collect_demonstrations
    from maslam.decision.policy import make_model

    base = {
        "action_head": "candidate",
        "action_frame": "robot",
        "observation_window": "robot",
        "max_candidates": 16,
        "demonstrator": "boundary-gain",
        "candidate_scores": True,
        "endgame_min_view_m2": 2.0,
    }
    cfg = small_training_config(**base, candidate_prior_m=1.0)
    d = collect_demonstrations(cfg, 4, seed=2)

    def agreement(c: object) -> float:
        model = make_model(DummyVecEnv([lambda: ExploreEnv(c)]), c, seed=0)
        got, want = replay_actions(model, d)
        return float(np.mean(np.all(np.abs(got - want) < 1e-6, axis=1)))

    # untrained, with the prior it is the rule (its residual starts at zero); without
    # it, it does not follow the rule
    assert agreement(cfg) >= 0.95
    assert agreement(small_training_config(**base)) < 0.9
    model = make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0)
    out = model.policy.score[2]
    assert not out.weight.any() and not out.bias.any()
    # cloning scores the demonstrator's choices, except those the prior masks out
    # (here, with the mask's threshold moved above every logit, all of them)
    from maslam.decision import policy as policy_module
    from maslam.decision.imitation import behaviour_clone

    hist = behaviour_clone(model, d, epochs=1, batch_episodes=4, threads=1)
    assert hist[0]["candidate_cross_entropy"] > 0 and hist[0]["candidate_hit"] > 0
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(policy_module, "PRIOR_MASKED_BELOW", 1.0e9)
        hist = behaviour_clone(model, d, epochs=1, batch_episodes=4, threads=1)
    assert hist[0]["candidate_cross_entropy"] == 0 and hist[0]["candidate_hit"] == 0
    with pytest.raises(DecisionError, match="score columns"):
        agreement(
            small_training_config(**{**base, "candidate_scores": False}, candidate_prior_m=1.0)
        )


def test_the_rule_prior_is_fixed_and_applies_the_rule_filters() -> None:
    torch = pytest.importorskip("torch")
    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import PRIOR_FILTER_LOGIT, CandidateMapFeatures

    cfg = _scored_config(max_candidates=4)
    space = ExploreEnv(cfg).observation_space
    obs = {k: torch.zeros((1, *v.shape)) for k, v in space.spaces.items()}
    # three points: 3 m away showing 1 m^2; 40 m away showing 2.5 m^2 (env2's long
    # trips to the last room); 0.1 m away (within the rule's minimum distance)
    obs["candidates"][0, 0] = torch.tensor([0.3, 0.0, 0.0, 1.0, 1.0, 3.0, 1.0])
    obs["candidates"][0, 1] = torch.tensor([0.6, 0.0, 0.0, 1.0, 1.0, 40.0, 2.5])
    obs["candidates"][0, 2] = torch.tensor([0.01, 0.0, 0.0, 1.0, 1.0, 0.1, 0.0])
    for min_view, want in ((0.0, 0), (2.0, 1)):
        fe = CandidateMapFeatures(space, prior_temperature_m=1.0, prior_min_view_m2=min_view)
        assert fe.prior is not None and not fe.prior.weight.requires_grad
        # its direction is fixed, its sharpness (a log-scale, 0 at the start) is learned
        assert fe.prior_log_scale.requires_grad and float(fe.prior_log_scale.detach()) == 0.0
        fe(obs)
        logits = fe.prior_logits[0, :3].detach()
        assert int(logits.argmax()) == want
        # the linear trade -(path - 0.1 view) / T, the near point masked out
        if min_view == 0.0:
            np.testing.assert_allclose(
                logits.numpy(), [-2.9, -39.75, PRIOR_FILTER_LOGIT - 0.1], rtol=1e-5
            )
            with torch.no_grad():
                fe.prior_log_scale.fill_(np.log(2.0))
            fe(obs)
            np.testing.assert_allclose(
                fe.prior_logits[0, :2].detach().numpy(), [-5.8, -79.5], rtol=1e-5
            )
    # with only the near point listed, it stays a candidate
    only = {k: v.clone() for k, v in obs.items()}
    only["candidates"][0, :2] = 0.0
    fe = CandidateMapFeatures(space, prior_temperature_m=1.0, prior_min_view_m2=2.0)
    fe(only)
    assert float(fe.prior_logits[0, 2].detach()) == pytest.approx(-0.1)


def test_the_explorer_aims_at_the_chosen_point_beyond_the_action_box(tmp_path, monkeypatch) -> None:
    """A chosen point outside the action box has a clipped action; the explorer must aim
    at the point itself, not at whichever point lies nearest the clipped action."""
    pytest.importorskip("torch")
    from maslam.decision.masl import MaSlamExplorer

    path = _saved_candidate_weights(
        tmp_path / "prior.zip",
        candidate_prior_m=1.0,  # untrained: the rule
        endgame_min_view_m2=14.0,
        action_radius_m=1.0,
    )
    g = half_known_grid()
    d = g.data.copy()
    d[30:40, 20:50] = -1  # an unknown strip along the top, its edge free
    d[30, 20:50] = 0
    grid = OccupancyGrid(d, g.resolution, g.origin)
    pose = np.array([1.0, 2.0, 0.0])

    def aimed(ex: MaSlamExplorer) -> tuple[np.ndarray, np.ndarray]:
        dec = ex.decide(grid, pose, StructureState())
        assert dec is not None and ex.last_candidates is not None
        rule = gain_choice(ex.last_candidates, pose, min_view_m2=14.0)
        return np.asarray(dec.info["aou_point"]), ex.last_candidates.points[rule]

    got, rule = aimed(MaSlamExplorer(weights=path))
    # the rule's point lies beyond the 1 m box, and the explorer goes there
    assert np.abs(rule - pose[:2]).max() > 1.0
    np.testing.assert_allclose(got, rule, atol=1e-9)
    # aiming at the clipped action instead snaps onto another, nearer point
    monkeypatch.setattr(MaSlamExplorer, "_chosen_candidate", lambda self, cands: None)
    clipped, _ = aimed(MaSlamExplorer(weights=path))
    assert np.hypot(*(clipped - rule)) > 0.5


def test_categorical_sampling_draws_listed_rows_and_the_env_aims_at_them() -> None:
    pytest.importorskip("torch")
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    cfg = _scored_config(candidate_sampling="categorical", max_candidates=16, action_radius_m=1.0)
    env = ExploreEnv(cfg)
    model = make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0)
    policy = model.policy
    obs, _ = env.reset(seed=4)
    table = obs["candidates"]
    n = int(table[:, 4].sum())
    assert n >= 3
    rows = np.clip(table[:n, 0:2], -1.0, 1.0)
    # samples are listed rows' (clipped) actions, and more than one row gets drawn
    torch.manual_seed(0)
    drawn = []
    for _ in range(30):
        a, _ = model.predict(obs, episode_start=np.array([True]), deterministic=False)
        d = np.abs(rows - np.asarray(a).reshape(1, 2)).max(axis=1)
        assert d.min() < 1e-6
        drawn.append(int(d.argmin()))
    assert len(set(drawn)) > 1
    # the log-probability is the categorical one (rows sharing a clipped action summed)
    obs_t, _ = policy.obs_to_tensor(obs)
    states = tuple(torch.zeros(1, 1, policy.lstm_actor.hidden_size) for _ in range(2))
    feats = policy.extract_features(obs_t)
    from maslam.decision.policy import RowChoiceDistribution

    with torch.no_grad():
        latent, _ = policy._process_sequence(feats, states, torch.ones(1), policy.lstm_actor)
        dist = policy._get_action_dist_from_latent(policy.mlp_extractor.forward_actor(latent))
        assert isinstance(dist, RowChoiceDistribution)
        logp = torch.log_softmax(
            policy.candidate_logits(policy.mlp_extractor.forward_actor(latent)), 1
        )[0]
        for k in range(n):
            same = np.flatnonzero(np.abs(rows - rows[k]).max(axis=1) < 1e-6)
            want = float(torch.logsumexp(logp[same], 0))
            got = float(dist.log_prob(torch.as_tensor(rows[k : k + 1])))
            assert got == pytest.approx(want, abs=1e-5)
    # a 1 m action box clips far rows; the env aims at the row itself, not at the
    # clipped action's nearest point
    far = int(np.argmax(np.hypot(*table[:n, 0:2].T)))
    assert np.hypot(*table[far, 0:2]) > 1.5
    point = env.listed_point(rows[far])
    assert point is not None
    _, _, _, _, info = env.step(rows[far])
    np.testing.assert_allclose(info["raw_target"], point)
    assert env.listed_point(np.array([5.0, 5.0])) is None


def test_entropy_relative_to_the_prior_is_a_kl_hold() -> None:
    """``entropy_reference: prior``: the distribution's entropy is -KL(policy || rule),
    zero for the untrained residual, negative once the residual departs, and PPO's
    entropy term then carries that KL (its logged entropy loss is the KL, >= 0)."""
    pytest.importorskip("torch")
    import torch
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import RowChoiceDistribution, make_model

    cfg = _scored_config(
        candidate_sampling="categorical",
        candidate_prior_m=1.0,
        entropy_reference="prior",
        ent_coef=1.0,
        max_candidates=16,
    )
    model = make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0)
    policy = model.policy
    obs, _ = ExploreEnv(cfg).reset(seed=4)
    obs_t, _ = policy.obs_to_tensor(obs)
    states = tuple(torch.zeros(1, 1, policy.lstm_actor.hidden_size) for _ in range(2))

    def dist() -> RowChoiceDistribution:
        feats = policy.extract_features(obs_t)
        latent, _ = policy._process_sequence(feats, states, torch.ones(1), policy.lstm_actor)
        d = policy._get_action_dist_from_latent(policy.mlp_extractor.forward_actor(latent))
        assert isinstance(d, RowChoiceDistribution) and d.reference is not None
        return d

    with torch.no_grad():
        assert int(obs["candidates"][:, 4].sum()) >= 3
        assert float(dist().entropy()) == pytest.approx(0.0, abs=1e-6)  # the rule itself
        torch.manual_seed(1)
        policy.score[2].weight.normal_(0.0, 3.0)  # a residual that departs from the rule
        d = dist()
        p, q = d.logits.exp()[0], d.reference.exp()[0]
        keep = p > 0
        want = float((p[keep] * (p[keep] / q[keep]).log()).sum())
        assert want > 1e-3
        assert float(d.entropy()) == pytest.approx(-want, rel=1e-4)
    model.learn(32)
    assert model.logger.name_to_value["train/entropy_loss"] > 0.0
    # the usual entropy instead: the loss is minus a (positive) entropy
    plain = make_model(
        DummyVecEnv([lambda: ExploreEnv(cfg)]),
        cfg.model_copy(update={"entropy_reference": "uniform"}),
        seed=0,
    )
    with torch.no_grad():
        plain.policy.score[2].weight.normal_(0.0, 3.0)
    plain.learn(32)
    assert plain.logger.name_to_value["train/entropy_loss"] < 0.0


def test_entropy_relative_to_the_prior_needs_the_prior() -> None:
    pytest.importorskip("torch")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    cfg = _scored_config(candidate_sampling="categorical", entropy_reference="prior")
    with pytest.raises(DecisionError, match="entropy_reference: prior"):
        make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0)


def _row_of_candidates() -> Candidates:
    """Five candidates on a line y = 2 m, the robot at x = 1 m: approach cells at x =
    0, 2, 3, 9 and 12 m with the path costs of a straight corridor, and their views."""
    goals = np.array([[0.0, 2.0], [2.0, 2.0], [3.0, 2.0], [9.0, 2.0], [12.0, 2.0]])
    return Candidates(
        points=goals.copy(),
        goals=goals,
        path_m=np.array([1.0, 1.0, 2.0, 8.0, 11.0]),
        view_m2=np.array([3.0, 2.0, 40.0, 30.0, 20.0]),
        direct=np.zeros(5, dtype=bool),
    )


def test_local_first_fetches_the_pocket_a_move_leaves_behind() -> None:
    from maslam.decision.candidates import local_first_choice

    c = _row_of_candidates()
    # moving to x = 9 m leaves the pocket at x = 0 (behind the robot) 9 m from there;
    # x = 2 and 3 m are on the way (no detour) and stay for the lidar to pass
    assert local_first_choice(c, 3, local_m=4.0) == 0
    # a near move leaves nothing beyond the neighbourhood
    assert local_first_choice(c, 2, local_m=4.0) is None
    # the pocket shows too little, or too much to be a pocket
    assert local_first_choice(c, 3, local_m=4.0, min_view_m2=5.0) is None
    assert local_first_choice(c, 3, local_m=4.0, max_view_m2=2.5) is None
    # the pocket is further than the neighbourhood
    assert local_first_choice(c, 3, local_m=0.5) is None
    # a detour allowance of 3 m counts the pocket at x = 0 as on the way (1 + 9 <= 8 + 3)
    assert local_first_choice(c, 3, local_m=4.0, detour_m=3.0) is None
    # the nearest of several left behind: a second pocket just off the corridor behind
    # the robot, 0.5 m of path away, goes before the one at x = 0 (1 m)
    c2 = Candidates(c.points, c.goals.copy(), c.path_m.copy(), c.view_m2, c.direct)
    c2.goals[1], c2.path_m[1] = [0.5, 4.0], 0.5
    assert local_first_choice(c2, 4, local_m=4.0, max_view_m2=5.0) == 1
    # ... unless it shows too little
    assert local_first_choice(c2, 4, local_m=4.0, min_view_m2=2.5, max_view_m2=5.0) == 0
    for bad in (
        {"local_m": 0.0},
        {"local_m": 4.0, "detour_m": -1.0},
        {"local_m": 4.0, "min_view_m2": 5.0, "max_view_m2": 1.0},
    ):
        with pytest.raises(DecisionError):
            local_first_choice(c, 3, **bad)
    with pytest.raises(DecisionError, match="not one of"):
        local_first_choice(c, 5, local_m=4.0)


def _walled_corridor() -> OccupancyGrid:
    """A corridor 4 m wide between two walls, known free for x in 3-7.8 m and unknown at
    both ends (0.1 m cells)."""
    d = np.full((40, 120), -1, dtype=np.int8)
    d[:, 30:78] = 0
    d[[0, -1], 30:78] = 100
    return OccupancyGrid(d, 0.1, (0.0, 0.0, 0.0))


def test_the_learned_explorer_fetches_what_its_move_leaves_behind() -> None:
    from maslam.decision.candidates import local_first_choice
    from maslam.decision.masl import MaSlamExplorer

    grid = _walled_corridor()  # two candidates, one at each end
    for x in (4.0, 6.5):
        pose = np.array([x, 2.0, 0.0])
        base = MaSlamExplorer()
        d0 = base.decide(grid, pose)
        assert d0 is not None and not d0.info["local_first"] and base.local_firsts == 0
        # both ends show ~15 m^2: pockets for a cap of 20 m^2; the far end is chosen or
        # not, and the other end is what the move leaves behind
        ex = MaSlamExplorer(local_first_m=4.0, local_first_max_view_m2=20.0)
        d1 = ex.decide(grid, pose)
        assert d1 is not None and ex.last_candidates is not None
        c = ex.last_candidates
        assert len(c) == 2
        k0 = int(np.argmin(np.hypot(*(c.points - np.array(d0.info["raw_target"])).T)))
        want = local_first_choice(c, k0, local_m=4.0, max_view_m2=20.0)
        assert want == 1 - k0  # the other end
        assert d1.info["local_first"] and ex.local_firsts == 1
        np.testing.assert_allclose(d1.look_at, c.points[want])
        assert not np.allclose(d1.look_at, d0.look_at)
        # a small neighbourhood, or a cap that makes both ends rooms: the policy's choice
        for kw in ({"local_first_m": 0.5}, {"local_first_m": 4.0, "local_first_max_view_m2": 5.0}):
            ex2 = MaSlamExplorer(**kw)
            d2 = ex2.decide(grid, pose)
            assert d2 is not None and not d2.info["local_first"]
            np.testing.assert_allclose(d2.look_at, d0.look_at)
    with pytest.raises(DecisionError, match="local_first_m"):
        MaSlamExplorer(local_first_m=-1.0)
    with pytest.raises(DecisionError, match="local_first_min_view_m2"):
        MaSlamExplorer(local_first_m=4.0, local_first_min_view_m2=5.0, local_first_max_view_m2=1.0)
    # the bounds are checked only when the option is on
    assert (
        MaSlamExplorer(local_first_min_view_m2=5.0, local_first_max_view_m2=1.0).local_first is None
    )


def _door_grid() -> OccupancyGrid:
    """10 m x 4 m at 0.1 m: a known room west of a wall at x = 5.0 m whose only opening
    (0.3 m, at y = 2.0 m) is too narrow to plan through, a strip of known free space
    just east of the wall, and the unknown beyond x = 5.4 m."""
    g = half_known_grid(frontier_col=54)
    d = g.data.copy()
    d[:, 50] = 100
    d[19:22, 50] = 0  # the narrow opening
    return OccupancyGrid(d, g.resolution, g.origin)


def test_hidden_view_scores_a_point_across_a_wall_with_its_own_view() -> None:
    from maslam.decision.candidates import hidden_from_goal

    grid = _door_grid()
    cm = Costmap.from_grid(grid, robot_radius_m=0.25)
    state = StructureState()
    boundary = np.array([[5.3, 1.0], [3.0, 1.5]])  # across the wall; in the room
    off = find_candidates(boundary, grid, POSE, state, cm, range_m=3.0)
    on = find_candidates(boundary, grid, POSE, state, cm, range_m=3.0, hidden_view=True)
    np.testing.assert_array_equal(on.points, off.points)
    k = int(np.flatnonzero(np.isclose(off.points[:, 0], 5.3))[0])
    assert off.goals[k, 0] < 5.0  # the only reachable cell near it is in the room
    hid = hidden_from_goal(cm, off.points, off.goals)
    assert hid[k] and hid.sum() == 1
    point_view = visible_unknown_m2(grid, off.points[k : k + 1], range_m=3.0)[0]
    assert off.view_m2[k] < 1.0 < point_view  # the wall hides the unknown from the goal
    assert on.view_m2[k] == pytest.approx(point_view)
    np.testing.assert_allclose(np.delete(on.view_m2, k), np.delete(off.view_m2, k))


def test_behind_first_finishes_the_remnant_a_move_turns_its_back_on() -> None:
    from maslam.decision.candidates import behind_first_choice

    c = _row_of_candidates()  # the robot at x = 1 m on the corridor y = 2 m
    robot = np.array([1.0, 2.0])
    big = {"radius_m": 4.0, "min_view_m2": 2.5}
    # moving east (to x = 9 m) turns its back on the room at x = 0 (3 m^2): a remnant, 3
    # of the 90 m^2 the three candidates ahead show (x = 2 m shows less than 2.5 m^2)
    assert behind_first_choice(c, 3, robot, **big) == 0
    # the same room is not a remnant when it may show at most 2 % of the work ahead
    assert behind_first_choice(c, 3, robot, **big, max_share=0.02) is None
    # ... or at most 2 m^2 in all
    assert behind_first_choice(c, 3, robot, **big, max_total_m2=2.0) is None
    # a room view of 5 m^2: the 3 m^2 at x = 0 is a sliver, so nothing is left behind
    assert behind_first_choice(c, 3, robot, radius_m=4.0, min_view_m2=5.0) is None
    # moving west (to x = 0): the work east of the robot is a wing (90 m^2), not a remnant
    assert behind_first_choice(c, 0, robot, radius_m=20.0, min_view_m2=2.5) is None
    # the remnant must lie within the radius
    assert behind_first_choice(c, 3, robot, radius_m=0.5, min_view_m2=2.5) is None
    # a move shorter than 0.5 m has no direction, so nothing is behind it
    c2 = Candidates(c.points, c.goals.copy(), c.path_m, c.view_m2, c.direct)
    c2.goals[1] = [1.2, 2.0]
    assert behind_first_choice(c2, 1, robot, radius_m=4.0, min_view_m2=2.5) is None
    # a candidate at right angles to the move is not behind it (cos = 0 is not < 0)
    c3 = Candidates(c.points, c.goals.copy(), c.path_m, c.view_m2, c.direct)
    c3.goals[0] = [1.0, 5.0]
    assert behind_first_choice(c3, 3, robot, **big) is None
    # the nearest of two behind goes first: a second room west, 0.5 m of path away
    c4 = Candidates(c.points, c.goals.copy(), c.path_m.copy(), c.view_m2.copy(), c.direct)
    c4.goals[1], c4.path_m[1], c4.view_m2[1] = [0.5, 2.5], 0.5, 3.0
    assert behind_first_choice(c4, 3, robot, **big) == 1
    for bad in ({"radius_m": 0.0}, {"radius_m": 4.0, "min_view_m2": -1.0}):
        with pytest.raises(DecisionError):
            behind_first_choice(c, 3, robot, **bad)
    with pytest.raises(DecisionError, match="not one of"):
        behind_first_choice(c, 5, robot, radius_m=4.0)


def test_the_learned_explorer_finishes_the_side_it_leaves() -> None:
    from maslam.decision.masl import MaSlamExplorer

    grid = _walled_corridor()  # two candidates, one at each end
    pose = np.array([4.0, 2.0, 0.0])
    base = MaSlamExplorer()
    d0 = base.decide(grid, pose)
    assert d0 is not None and not d0.info["behind_first"] and base.behind_firsts == 0
    # the other end is behind the move; as a share of the one end ahead it is a remnant
    # only when the share may exceed 1
    ex = MaSlamExplorer(behind_first_m=10.0, behind_first_min_view_m2=5.0, behind_first_share=2.0)
    d1 = ex.decide(grid, pose)
    assert d1 is not None and ex.last_candidates is not None and len(ex.last_candidates) == 2
    assert d1.info["behind_first"] and ex.behind_firsts == 1
    assert not np.allclose(d1.look_at, d0.look_at)
    # the two ends lie on opposite sides of the robot
    assert (d1.look_at[0] - pose[0]) * (d0.look_at[0] - pose[0]) < 0
    # with the default share (0.25) one end is not a remnant of the other: the policy's
    ex2 = MaSlamExplorer(behind_first_m=10.0, behind_first_min_view_m2=5.0)
    d2 = ex2.decide(grid, pose)
    assert d2 is not None and not d2.info["behind_first"]
    np.testing.assert_allclose(d2.look_at, d0.look_at)
    with pytest.raises(DecisionError, match="behind_first_m"):
        MaSlamExplorer(behind_first_m=-1.0)
    with pytest.raises(DecisionError, match="behind_first_share"):
        MaSlamExplorer(behind_first_m=4.0, behind_first_share=-1.0)
