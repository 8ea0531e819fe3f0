"""The candidate head: its table of feasible points, the choosing actor, cloning, reload."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _decision_grids import replay_actions, small_training_config

from maslam.decision.actions import candidate_table
from maslam.decision.errors import DecisionError
from maslam.slam.grid import OccupancyGrid
from maslam.structure.config import StructureParams
from maslam.structure.state import StructureState
from maslam.structure.structured_map import StructuredMap

torch = pytest.importorskip("torch")

CFG = small_training_config(
    action_head="candidate", action_frame="robot", observation_window="robot", max_candidates=16
)


def test_candidate_table_lists_the_nearest_points_first(half_known: OccupancyGrid) -> None:
    pose = np.array([2.0, 2.0, 0.0])
    sm = StructuredMap.from_grid(half_known, pose, StructureParams(), centre_scale=2)
    pts = np.array([[6.0, 2.0], [2.5, 2.0], [40.0, 2.0], [4.0, 3.0]])
    table, order = candidate_table(
        pts, sm.frame, pose, max_candidates=3, rows=32, cols=64, action_frame="robot", radius_m=5.0
    )
    assert table.shape == (3, 5)
    # nearest first, the farthest of the four left out
    np.testing.assert_array_equal(order, [1, 3, 0])
    np.testing.assert_allclose(table[:, :2], (pts[order] - pose[:2]) / 5.0, rtol=1e-6)
    gf = sm.frame.world_to_cell(pts[order])
    np.testing.assert_array_equal(table[:, 2], gf[:, 1] * 64 + gf[:, 0])
    np.testing.assert_array_equal(table[:, 3:], 1.0)
    # a point outside the window: flagged, its cell clamped to the window's edge
    far, _ = candidate_table(
        pts[2:3], sm.frame, pose, max_candidates=2, rows=32, cols=64, action_frame="robot"
    )
    assert far[0, 3] == 0.0 and far[0, 4] == 1.0 and 0 <= far[0, 2] < 32 * 64
    np.testing.assert_array_equal(far[1], 0.0)  # padding
    empty, order = candidate_table(
        np.zeros((0, 2)), sm.frame, pose, max_candidates=2, rows=32, cols=64
    )
    assert len(order) == 0 and not empty.any()
    with pytest.raises(DecisionError, match="max_candidates"):
        candidate_table(pts, sm.frame, pose, max_candidates=0, rows=32, cols=64)


def test_the_env_lists_its_feasible_points_and_passes_the_checkers() -> None:
    from gymnasium.utils.env_checker import check_env as gym_check
    from stable_baselines3.common.env_checker import check_env as sb3_check

    from maslam.decision.env import ExploreEnv

    env = ExploreEnv(CFG)
    gym_check(env, skip_render_check=True)
    sb3_check(ExploreEnv(CFG), warn=True)
    obs, _ = env.reset(seed=4)
    for _ in range(3):
        table = obs["candidates"]
        feasible = env.feasible_points()
        n = int(table[:, 4].sum())
        assert n == min(len(feasible), CFG.max_candidates) and n > 0
        # the rows are the feasible points nearest first, as the demonstrator sees them
        d = np.hypot(*(feasible - env.robot.ground_truth_pose()[:2]).T)
        assert np.all(np.diff(d) >= 0)
        np.testing.assert_allclose(table[:n, :2], env.candidate_actions(feasible)[:n], atol=1e-6)
        assert not table[n:].any()
        obs, _, term, trunc, _ = env.step(np.clip(table[n - 1, :2], -1, 1))
        if term or trunc:
            break


def _model() -> object:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import CandidateLstmPolicy, make_model

    model = make_model(DummyVecEnv([lambda: ExploreEnv(CFG)]), CFG, seed=0)
    assert isinstance(model.policy, CandidateLstmPolicy)
    return model


def test_the_policy_chooses_a_listed_point() -> None:
    from maslam.decision.env import ExploreEnv

    model = _model()
    obs, _ = ExploreEnv(CFG).reset(seed=5)
    table = obs["candidates"]
    n = int(table[:, 4].sum())
    assert n >= 1
    det, _ = model.predict(obs, episode_start=np.array([True]), deterministic=True)
    listed = np.clip(table[:n, :2], -1, 1)
    assert np.min(np.abs(listed - det.reshape(1, 2)).max(axis=1)) < 1e-6
    # padding rows are never chosen, whatever they hold
    bait = obs.copy()
    bait["candidates"] = table.copy()
    bait["candidates"][n:, :2] = 0.77
    det2, _ = model.predict(bait, episode_start=np.array([True]), deterministic=True)
    np.testing.assert_allclose(det2, det, atol=1e-6)
    # nothing listed: the zero action (the AOU's nearest point)
    none = {**obs, "candidates": np.zeros_like(table)}
    det3, _ = model.predict(none, episode_start=np.array([True]), deterministic=True)
    np.testing.assert_array_equal(det3, 0.0)
    # a stochastic action varies around the expected point
    draws = [model.predict(obs, episode_start=np.array([True]))[0] for _ in range(8)]
    assert np.std(np.array(draws), axis=0).max() > 0


def test_cloning_fits_the_demonstrators_choice(tmp_path: Path) -> None:
    from maslam.decision.imitation import Demonstrations, behaviour_clone, collect_demonstrations

    d = collect_demonstrations(CFG, 4, seed=2)
    e = d.episodes[0]
    assert e["obs"]["candidates"].shape == (len(e["actions"]), 16, 5)
    # the recorded choice indexes the observation's table (the same nearest-first order)
    for t in range(len(e["actions"])):
        c = int(e["choice"][t])
        np.testing.assert_allclose(
            np.clip(e["obs"]["candidates"][t, c, :2], -1, 1), e["actions"][t], atol=1e-6
        )
    again = Demonstrations.load(d.save(tmp_path / "d.npz"))
    np.testing.assert_array_equal(again.episodes[0]["obs"]["candidates"], e["obs"]["candidates"])
    np.testing.assert_array_equal(again.episodes[0]["candidates"], e["candidates"])

    model = _model()
    hist = behaviour_clone(model, d, epochs=30, batch_episodes=4, learning_rate=3e-3, threads=1)
    assert hist[-1]["candidate_cross_entropy"] < 0.5 * hist[0]["candidate_cross_entropy"]
    assert hist[-1]["candidate_hit"] >= 0.8 > hist[0]["candidate_hit"]
    # inference (the LSTM state carried step by step) agrees with the fit; a demonstrated
    # action is its chosen row's clipped action (checked above)
    got, want = replay_actions(model, d)
    hits = np.all(np.abs(got - want) < 1e-6, axis=1)
    assert np.mean(hits) >= 0.8

    stripped = Demonstrations(
        [{**x, "obs": {k: v for k, v in x["obs"].items() if k != "candidates"}} for x in d.episodes]
    )
    with pytest.raises(DecisionError, match="candidate head"):
        behaviour_clone(model, stripped, epochs=1)
    with pytest.raises(DecisionError, match="mirrored"):
        behaviour_clone(model, d, epochs=1, flips=True)


def test_the_explorer_lists_candidates_for_saved_weights(
    tmp_path: Path, half_known: OccupancyGrid
) -> None:
    from maslam.decision.masl import MaSlamExplorer

    model = _model()
    path = tmp_path / "cand.zip"
    model.save(str(path))
    (tmp_path / "cand.json").write_text(json.dumps({"decision_config": CFG.model_dump()}))
    ex = MaSlamExplorer(weights=path)
    assert ex.max_candidates == 16 and ex.action_frame == "robot"
    pose = np.array([2.0, 2.0, 0.0])
    state = StructureState()
    d = ex.decide(half_known, pose, state)
    assert d is not None
    # the policy's action is a listed feasible point, and the AOU keeps it
    sm = StructuredMap.from_grid(half_known, pose, state.params, state, centre_scale=2)
    assert np.min(np.hypot(*(sm.boundary_points - np.asarray(d.look_at)).T)) < 1e-9
    np.testing.assert_allclose(
        np.asarray(d.look_at),
        pose[:2] + ex.action_radius_m * np.asarray(d.info["action"]),
        atol=1e-5,
    )
    # an explorer whose policy reads no candidates lists none
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    mlp_cfg = small_training_config(action_frame="robot", observation_window="robot")
    mlp = make_model(DummyVecEnv([lambda: ExploreEnv(mlp_cfg)]), mlp_cfg, seed=0)
    plain = MaSlamExplorer(model=mlp, action_frame="robot", observation_window="robot")
    assert plain.max_candidates == 0
    assert "candidates" not in plain.observation(sm, half_known)


def test_soft_cost_targets_split_near_ties_and_follow_large_savings() -> None:
    from maslam.decision.imitation import soft_cost_targets

    nan = np.nan
    costs = np.array(
        [
            [50.0, 51.0, nan, 80.0],  # a near tie, and a point 30 m worse
            [50.0, nan, nan, nan],  # one point rolled out: no choice to learn
            [nan, nan, nan, nan],  # none
            [90.0, 60.0, 61.0, nan],
        ]
    )
    p = soft_cost_targets(costs, 5.0)
    np.testing.assert_allclose(p[[0, 3]].sum(axis=1), 1.0, rtol=1e-6)
    np.testing.assert_array_equal(p[1:3], 0.0)
    assert p[0, 2] == 0.0 and p[3, 3] == 0.0  # not rolled out: no mass
    np.testing.assert_allclose(p[0, 1] / p[0, 0], np.exp(-1.0 / 5.0), rtol=1e-5)
    assert p[0, 3] < 1e-2 and p[3, 0] < 1e-2
    # a cold target is the argmin, a hot one spreads evenly
    np.testing.assert_allclose(soft_cost_targets(costs, 1e-3)[3], [0, 1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(
        soft_cost_targets(costs, 1e6)[0], [1 / 3, 1 / 3, 0, 1 / 3], rtol=1e-4
    )


def test_rollout_demonstrations_record_the_costs_and_clone_softly(
    caplog: pytest.LogCaptureFixture,
) -> None:
    import logging

    from maslam.decision.imitation import behaviour_clone, collect_demonstrations

    cfg = CFG.model_copy(
        update={
            "demonstrator": "rollout",
            "candidate_scores": True,
            "rollout_candidates": 3,
            "rollout_done_completeness": 0.9,
            "episode_length": 4,
            # a stand-in and the point beside it can roll out the same run: a tie, which
            # a soft target splits and the hard choice does not; this test is about the
            # target's temperature, so its demonstrations have none (checked below)
            "boundary_repair_m": 0.0,
        }
    )
    with caplog.at_level(logging.INFO, logger="maslam.decision.imitation"):
        d = collect_demonstrations(cfg, 2, seed=5)
    # progress per episode (a teacher's episode is slow)
    assert "episode 1 / 2" in caplog.text and "episode 2 / 2" in caplog.text
    rolled = 0
    for e in d.episodes:
        assert e["costs"].shape == e["candidates"].shape[:2]
        for t, c in enumerate(e["costs"]):
            ok = np.isfinite(c)
            if ok.sum() >= 2:  # the teacher's choice is the cheapest rollout
                rolled += 1
                assert ok.sum() <= 3 and int(np.nanargmin(c)) == int(e["choice"][t])
                assert np.count_nonzero(c[ok] == np.nanmin(c)) == 1  # no tie
    assert rolled >= 2
    # the boundary-gain demonstrator records no costs, so there is no soft target
    plain = collect_demonstrations(CFG, 1, seed=5)
    assert "costs" not in plain.episodes[0]
    with pytest.raises(DecisionError, match="soft cost target"):
        behaviour_clone(_model(), plain, epochs=1, cost_temperature_m=5.0)
    with pytest.raises(DecisionError, match="cost_temperature_m"):
        behaviour_clone(_model(), d, epochs=1, cost_temperature_m=-1.0)
    # a cold soft target is the hard choice; a warm one is another loss (compared after
    # the last epoch: an epoch's figure is measured while it trains, so the first one is
    # mostly the untrained model's and nearly the same for every target)
    kw = {"epochs": 3, "batch_episodes": 2, "learning_rate": 3e-3, "threads": 1}
    hard = behaviour_clone(_model(), d, **kw)
    cold = behaviour_clone(_model(), d, cost_temperature_m=1e-4, **kw)
    warm = behaviour_clone(_model(), d, cost_temperature_m=50.0, **kw)
    for a, b in zip(hard, cold, strict=True):
        assert a["candidate_cross_entropy"] == pytest.approx(b["candidate_cross_entropy"], rel=1e-4)
    assert warm[-1]["candidate_cross_entropy"] != pytest.approx(
        hard[-1]["candidate_cross_entropy"], rel=1e-3
    )
