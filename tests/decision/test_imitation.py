"""Imitation warm start: demonstrations, behaviour cloning, the train command's use of it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _decision_grids import replay_actions, small_training_config

from maslam.decision.errors import DecisionError
from maslam.decision.imitation import Demonstrations, behaviour_clone, collect_demonstrations

CFG = small_training_config()


@pytest.fixture(scope="module")
def demos() -> Demonstrations:
    return collect_demonstrations(CFG, 4, seed=1)


def test_demonstrations_are_whole_episodes_and_repeatable(demos: Demonstrations) -> None:
    assert len(demos.episodes) == 4
    for e in demos.episodes:
        t = len(e["actions"])
        assert 1 <= t <= CFG.episode_length
        assert e["obs"]["map"].shape == (t, 3, 32, 64)
        assert e["obs"]["prev_action"].shape == (t, 2) and e["rewards"].shape == (t,)
        assert np.all(np.abs(e["actions"]) <= 1.0)
        np.testing.assert_array_equal(e["obs"]["prev_action"][0], 0.0)  # episode start
        np.testing.assert_array_equal(e["obs"]["prev_action"][1:], e["actions"][:-1])
    again = collect_demonstrations(CFG, 4, seed=1)
    for a, b in zip(demos.episodes, again.episodes, strict=True):
        np.testing.assert_array_equal(a["actions"], b["actions"])


def test_discounted_returns() -> None:
    d = Demonstrations([{"rewards": np.array([1.0, 2.0, 4.0]), "actions": np.zeros((3, 2))}])
    np.testing.assert_allclose(d.returns(0.5)[0], [1 + 0.5 * 2 + 0.25 * 4, 2 + 0.5 * 4, 4.0])


def _policy_error(model, demos: Demonstrations) -> float:
    got, want = replay_actions(model, demos)
    return float(np.mean(((got - want) ** 2).sum(axis=1)))


def test_cloning_brings_the_policy_to_the_demonstrated_actions(demos: Demonstrations) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    model = make_model(DummyVecEnv([lambda: ExploreEnv(CFG)]), CFG, seed=0)
    before = _policy_error(model, demos)
    hist = behaviour_clone(model, demos, epochs=40, batch_episodes=4, learning_rate=3e-3)
    assert hist[-1]["action_mse"] < 0.5 * hist[0]["action_mse"]
    assert hist[-1]["value_mse"] < hist[0]["value_mse"]
    after = _policy_error(model, demos)
    # predict() (sb3's inference path, LSTM state carried step by step) agrees with the
    # sequence loss the cloning minimised
    assert after < 0.5 * before
    assert after == pytest.approx(hist[-1]["action_mse"], rel=0.5, abs=0.01)


def test_train_with_demonstrations_only(tmp_path: Path) -> None:
    from maslam.decision.masl import MaSlamExplorer
    from maslam.decision.train import train

    res = train(0, tmp_path, seed=0, cfg=CFG, demos=3, bc_epochs=2, checkpoint_every=0)
    assert res.timesteps == 0
    meta = json.loads((tmp_path / "model.json").read_text())
    assert meta["imitation"]["episodes"] == 3 and meta["imitation"]["epochs"] == 2
    assert len((tmp_path / "bc.csv").read_text().splitlines()) == 3  # header + 2 epochs
    assert (tmp_path / "bc_model.zip").is_file()
    MaSlamExplorer(weights=tmp_path / "model.zip")  # loads as a policy


def test_train_builds_every_structured_map_with_the_given_structure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from maslam.decision.train import train
    from maslam.structure.config import StructureParams
    from maslam.structure.structured_map import StructuredMap

    seen: list[float] = []
    real = StructuredMap.from_grid.__func__

    def spy(cls, grid, pose, params=None, state=None, **kw):
        seen.append(None if params is None else params.bandwidth_quantile)
        return real(cls, grid, pose, params, state, **kw)

    monkeypatch.setattr(StructuredMap, "from_grid", classmethod(spy))
    fine = StructureParams(bandwidth_quantile=0.1)
    train(8, tmp_path, seed=0, cfg=CFG, demos=2, bc_epochs=1, checkpoint_every=0, structure=fine)
    assert len(seen) > 10 and set(seen) == {0.1}  # demonstrations and PPO alike
    meta = json.loads((tmp_path / "model.json").read_text())
    assert meta["structure_config"]["bandwidth_quantile"] == 0.1


def test_train_clones_a_demonstrations_file_first(tmp_path: Path) -> None:
    from maslam.decision.train import train

    # recorded for the candidate head: its table also clones into the MLP head
    cand = small_training_config(
        action_head="candidate", action_frame="robot", observation_window="robot"
    )
    d = collect_demonstrations(cand, 2, seed=4)
    path = d.save(tmp_path / "d.npz")
    robot = small_training_config(action_frame="robot", observation_window="robot")
    train(0, tmp_path / "run", cfg=robot, demos=1, bc_epochs=1, checkpoint_every=0, demos_file=path)
    meta = json.loads((tmp_path / "run" / "model.json").read_text())
    # no new episodes in the first round: the file's, and only those
    assert meta["imitation"]["episodes"] == len(d.episodes)
    assert meta["imitation"]["decisions"] == d.steps
    assert meta["imitation"]["demos_file"] == str(path)
    # one DAgger round adds what it collects
    train(
        0,
        tmp_path / "dagger",
        cfg=cand,
        demos=1,
        bc_epochs=1,
        dagger_rounds=1,
        checkpoint_every=0,
        demos_file=path,
    )
    meta = json.loads((tmp_path / "dagger" / "model.json").read_text())
    assert meta["imitation"]["episodes"] == len(d.episodes) + 1
    with pytest.raises(DecisionError, match="needs --demos > 0"):
        train(0, tmp_path / "x", cfg=cand, demos=0, demos_file=path)
    with pytest.raises(DecisionError, match="not a demonstrations file"):
        train(0, tmp_path / "y", cfg=cand, demos=1, demos_file=tmp_path / "missing.npz")


def test_train_needs_ppo_steps_or_demonstrations(tmp_path: Path) -> None:
    from maslam.decision.train import train

    with pytest.raises(DecisionError, match="timesteps > 0 or demos > 0"):
        train(0, tmp_path, cfg=CFG, demos=0)


def test_dagger_lets_the_policy_drive_and_the_demonstrator_label(tmp_path: Path) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    model = make_model(DummyVecEnv([lambda: ExploreEnv(CFG)]), CFG, seed=0)
    path = tmp_path / "p.zip"
    model.save(str(path))
    d = collect_demonstrations(CFG, 2, seed=1, policy=path)
    labelled = collect_demonstrations(CFG, 2, seed=1)
    assert len(d.episodes) == 2
    e = d.episodes[0]
    # prev_action is what was executed (the policy's action), not the label
    assert not np.allclose(e["obs"]["prev_action"][1:], e["actions"][:-1])
    assert np.all(np.abs(e["actions"]) <= 1.0)
    # same first state (same seed), so the same first label as the demonstrator's own run
    np.testing.assert_allclose(e["actions"][0], labelled.episodes[0]["actions"][0])


def test_action_noise_is_scaled_for_fine_tuning(tmp_path: Path) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.imitation import set_action_noise
    from maslam.decision.policy import make_model

    env = ExploreEnv(CFG)
    model = make_model(DummyVecEnv([lambda: ExploreEnv(CFG)]), CFG, seed=0)
    obs, _ = env.reset(seed=3)

    def spread() -> float:
        det, _ = model.predict(obs, episode_start=np.array([True]), deterministic=True)
        out = []
        for _ in range(10):
            model.policy.reset_noise()
            a, _ = model.predict(obs, episode_start=np.array([True]), deterministic=False)
            out.append(np.abs(np.asarray(a) - det).max())
        return float(np.mean(out))

    wide = spread()
    log_std = set_action_noise(model, env, 0.02)
    assert np.isfinite(log_std) and log_std < 0
    assert spread() < 0.05 < wide


def test_train_starts_from_given_weights(tmp_path: Path) -> None:
    from maslam.decision.masl import load_policy
    from maslam.decision.train import train

    first = train(0, tmp_path / "a", cfg=CFG, demos=2, bc_epochs=1, checkpoint_every=0)
    res = train(
        32,
        tmp_path / "b",
        cfg=CFG,
        init_weights=first.model_path,
        action_noise=0.1,
        checkpoint_every=0,
    )
    meta = json.loads(res.meta_path.read_text())
    assert meta["imitation"]["init_weights"] == str(first.model_path)
    assert np.isfinite(meta["imitation"]["log_std"])
    assert res.timesteps >= 32
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    a = load_policy(first.model_path, (3, 32, 64)).policy.state_dict()
    b = load_policy(res.model_path, (3, 32, 64)).policy.state_dict()
    fresh = make_model(DummyVecEnv([lambda: ExploreEnv(CFG)]), CFG, seed=0).policy.state_dict()

    def dist(x: dict, y: dict) -> float:
        return sum(float((x[k] - y[k]).abs().sum()) for k in x if k != "log_std")

    # 32 PPO steps move the cloned parameters a little; a fresh policy is far from them
    assert dist(a, b) < 0.2 * dist(a, fresh)


def test_on_policy_agreement_tells_the_demonstrator_from_an_untrained_policy() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.imitation import on_policy_agreement
    from maslam.decision.policy import make_model

    env = ExploreEnv(CFG)

    class Demonstrator:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return env.demonstration(), state

    res = on_policy_agreement(Demonstrator(), CFG, env=env, episodes=2, seed=3)
    assert res["steps"] >= 2
    assert res["agree"] == 1.0 and res["action_mse"] < 1e-10 and res["median_off_m"] < 1e-6
    untrained = make_model(DummyVecEnv([lambda: ExploreEnv(CFG)]), CFG, seed=0)
    other = on_policy_agreement(untrained, CFG, episodes=2, seed=3)
    assert other["agree"] < 1.0 and other["action_mse"] > 1e-3


def test_a_diverged_ppo_run_is_one_clear_error(tmp_path: Path, monkeypatch) -> None:
    from sb3_contrib import RecurrentPPO

    from maslam.decision.train import train

    def diverge(self, *a, **k):
        raise ValueError("Expected parameter loc ... but found invalid values: tensor([[nan]])")

    monkeypatch.setattr(RecurrentPPO, "learn", diverge)
    with pytest.raises(DecisionError, match="PPO diverged"):
        train(64, tmp_path, cfg=CFG, checkpoint_every=0)


def test_demonstrations_round_trip_through_a_file(demos: Demonstrations, tmp_path: Path) -> None:
    path = demos.save(tmp_path / "d.npz")
    back = Demonstrations.load(path)
    assert back.steps == demos.steps
    for a, b in zip(demos.episodes, back.episodes, strict=True):
        for k in a["obs"]:
            np.testing.assert_array_equal(a["obs"][k], b["obs"][k])
        np.testing.assert_array_equal(a["actions"], b["actions"])
        np.testing.assert_array_equal(a["rewards"], b["rewards"])
        np.testing.assert_array_equal(a["candidates"], b["candidates"])
        np.testing.assert_array_equal(a["choice"], b["choice"])
    with pytest.raises(DecisionError, match="not a demonstrations file"):
        Demonstrations.load(tmp_path / "missing.npz")


def test_demonstrations_record_the_feasible_points_and_the_choice(
    demos: Demonstrations,
) -> None:
    for e in demos.episodes:
        t = len(e["actions"])
        cands, choice = e["candidates"], e["choice"]
        assert cands.shape[0] == t and cands.shape[2] == 2 and choice.shape == (t,)
        assert np.all(choice >= 0)
        for s in range(t):
            valid = ~np.isnan(cands[s, :, 0])
            assert valid[choice[s]]
            # NaN padding only after the valid points
            assert np.all(valid[: valid.sum()])
            # the chosen point is the demonstrated action (before the clip to the box)
            np.testing.assert_allclose(
                np.clip(cands[s, choice[s]], -1, 1), e["actions"][s], atol=1e-6
            )


def test_snap_loss_ranks_by_the_nearest_candidate() -> None:
    import torch as th

    from maslam.decision.imitation import snap_loss

    cands = th.tensor([[[0.0, 0.0], [1.0, 0.0], [np.nan, np.nan]]] * 4, dtype=th.float32)
    choice = th.tensor([1, 1, 1, -1])
    act = th.tensor([[0.9, 0.0], [0.5, 0.0], [0.1, 0.0], [0.9, 0.0]])
    loss, hit = snap_loss(act, cands, choice, scale=0.5)
    assert loss[0] < loss[1] < loss[2]
    # halfway between two points: either snap as likely, -log 1/2 (the NaN point ignored)
    assert float(loss[1]) == pytest.approx(np.log(2.0), rel=1e-5)
    assert hit.tolist() == [True, False, False, False]
    assert float(loss[3]) == 0.0  # a step without a recorded choice


def test_snap_cloning_lands_actions_on_the_demonstrated_points(tmp_path: Path) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    cfg = small_training_config(action_frame="robot", bc_loss="snap")
    d = collect_demonstrations(cfg, 4, seed=2)
    model = make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0)
    hist = behaviour_clone(
        model, d, epochs=40, batch_episodes=4, learning_rate=3e-3, loss="snap", snap_scale=0.1
    )
    assert hist[-1]["snap_loss"] < 0.5 * hist[0]["snap_loss"]
    assert hist[-1]["snap_hit"] > hist[0]["snap_hit"]
    assert hist[-1]["snap_hit"] >= 0.7
    # with mirrored episodes the fit still improves, more slowly and noisily (each state
    # 4 ways, a new mirror each epoch), so the last epochs' mean is what is compared
    model = make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0)
    hist = behaviour_clone(
        model, d, epochs=60, batch_episodes=4, learning_rate=3e-3, loss="snap", flips=True
    )
    assert np.mean([h["snap_loss"] for h in hist[-5:]]) < 0.9 * hist[0]["snap_loss"]
    old = Demonstrations(
        [{k: v for k, v in e.items() if k not in ("candidates", "choice")} for e in d.episodes]
    )
    with pytest.raises(DecisionError, match="feasible points"):
        behaviour_clone(model, old, epochs=1, loss="snap")
    with pytest.raises(DecisionError, match="unknown loss"):
        behaviour_clone(model, d, epochs=1, loss="huber")


def test_cloning_with_geodesic_features_precomputes_them(demos: Demonstrations) -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    cfg = small_training_config(geodesic_features=True)
    model = make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0)
    before = _policy_error(model, demos)
    hist = behaviour_clone(model, demos, epochs=30, batch_episodes=4, learning_rate=3e-3)
    assert hist[-1]["action_mse"] < 0.5 * hist[0]["action_mse"]
    assert model.policy.features_extractor.precomputed_geo is None  # cleared after use
    # inference computes the channels itself and agrees with the fit
    assert _policy_error(model, demos) < 0.5 * before


def test_the_snap_loss_needs_the_robot_action_frame() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="action_frame 'robot'"):
        small_training_config(bc_loss="snap")


def test_a_mirrored_episode_is_the_mirrored_task() -> None:
    from maslam.decision.env import ExploreEnv
    from maslam.decision.imitation import mirror_episode

    cfg = small_training_config(action_frame="robot", observation_window="robot")
    d = collect_demonstrations(cfg, 1, seed=3)
    e = d.episodes[0]
    assert mirror_episode(e, False, False) is e
    m = mirror_episode(e, True, False)
    np.testing.assert_array_equal(m["obs"]["map"], e["obs"]["map"][..., ::-1])
    np.testing.assert_array_equal(m["actions"][:, 0], -e["actions"][:, 0])
    np.testing.assert_array_equal(m["actions"][:, 1], e["actions"][:, 1])
    np.testing.assert_array_equal(m["obs"]["prev_action"][:, 0], -e["obs"]["prev_action"][:, 0])
    np.testing.assert_array_equal(m["candidates"][..., 1], e["candidates"][..., 1])
    both = mirror_episode(e, True, True)
    np.testing.assert_array_equal(both["obs"]["map"], e["obs"]["map"][:, :, ::-1, ::-1])
    np.testing.assert_array_equal(both["actions"], -e["actions"])
    np.testing.assert_array_equal(e["obs"]["map"], d.episodes[0]["obs"]["map"])  # untouched
    # the symmetry holds: the robot's cell (M_p) mirrors onto the robot's cell, because
    # the window is centred on the robot
    env = ExploreEnv(cfg)
    obs, _ = env.reset(seed=5)
    robot = obs["map"][2]
    assert robot.any()
    rows, cols = np.nonzero(robot)
    f, g = robot.shape
    assert abs(rows.mean() - (f - 1) / 2) <= 0.5 and abs(cols.mean() - (g - 1) / 2) <= 0.5


def test_train_clones_the_rollout_teacher_with_a_soft_cost_target(tmp_path: Path) -> None:
    from maslam.decision.train import train

    cfg = small_training_config(
        action_head="candidate",
        action_frame="robot",
        observation_window="robot",
        candidate_scores=True,
        demonstrator="rollout",
        rollout_candidates=2,
        rollout_done_completeness=0.9,
        episode_length=3,
        bc_cost_temperature_m=5.0,
    )
    train(0, tmp_path, seed=0, cfg=cfg, demos=1, bc_epochs=1, checkpoint_every=0)
    meta = json.loads((tmp_path / "model.json").read_text())
    assert meta["imitation"]["bc_cost_temperature_m"] == 5.0
    kept = Demonstrations.load(tmp_path / "demos.npz").episodes[0]
    assert kept["costs"].shape == kept["candidates"].shape[:2]
    # the rule records no costs: a soft target for it is refused before any collection
    with pytest.raises(ValueError, match="bc_cost_temperature_m"):
        small_training_config(bc_cost_temperature_m=5.0, demonstrator="boundary-gain")
    with pytest.raises(ValueError, match="bc_cost_temperature_m"):
        small_training_config(bc_cost_temperature_m=5.0, demonstrator="rollout")  # mlp head
