"""The policy: a 256-step training smoke run, save/reload, determinism, the ma-slam explorer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _decision_grids import half_known_grid

from maslam.decision.config import DecisionConfig
from maslam.decision.env import ExploreEnv
from maslam.decision.errors import DecisionError
from maslam.decision.masl import MaSlamExplorer, load_policy, map_completeness
from maslam.slam.grid import OccupancyGrid
from maslam.structure.config import StructureParams
from maslam.structure.state import StructureState

SMOKE_CFG = DecisionConfig(
    n_steps=64,
    n_epochs=2,
    generated_worlds=2,
    generated_area_m2=120.0,
    env1_probability=0.0,
    episode_length=10,
    eval_worlds=1,
)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from maslam.decision.train import train

    out = tmp_path_factory.mktemp("train")
    res = train(256, out, seed=0, cfg=SMOKE_CFG, checkpoint_every=128, eval_every=0)
    assert res.timesteps == 256
    return out


POSE = np.array([2.0, 2.0, 0.0])


def test_smoke_training_writes_its_outputs(trained: Path) -> None:
    assert (trained / "model.zip").is_file()
    meta = json.loads((trained / "model.json").read_text())
    assert meta["timesteps"] == 256 and meta["seed"] == 0
    assert meta["observation_shape"] == [3, 32, 64]
    assert meta["decision_config"]["batch_size"] == 32
    assert (trained / "checkpoints" / "ckpt_256_steps.zip").is_file()
    rows = (trained / "progress.csv").read_text().splitlines()
    assert len(rows) >= 3  # header + one row per update (256 / 64 = 4 updates)
    assert len((trained / "monitor.csv").read_text().splitlines()) > 2


def test_paper_hyper_parameters_are_the_defaults() -> None:
    from maslam.decision.policy import MapFeatures, ppo_kwargs

    kw = ppo_kwargs(DecisionConfig())
    assert (kw["batch_size"], kw["gamma"], kw["learning_rate"]) == (32, 0.99, 2.5e-4)
    assert kw["policy_kwargs"]["lstm_hidden_size"] == 32
    assert kw["policy_kwargs"]["features_extractor_class"] is MapFeatures
    assert kw["target_kl"] is None
    assert ppo_kwargs(DecisionConfig(target_kl=0.02))["target_kl"] == 0.02
    # the categorical choice is a candidate-head option only
    assert "categorical" not in kw["policy_kwargs"]
    cand = DecisionConfig(action_head="candidate", candidate_sampling="categorical")
    assert ppo_kwargs(cand)["policy_kwargs"]["categorical"] is True


def test_reload_gives_the_same_deterministic_actions(trained: Path) -> None:
    from sb3_contrib import RecurrentPPO

    a = RecurrentPPO.load(str(trained / "model.zip"), device="cpu")
    b = RecurrentPPO.load(str(trained / "model.zip"), device="cpu")
    env = ExploreEnv(SMOKE_CFG)
    obs, _ = env.reset(seed=5)
    sa = sb = None
    start = np.array([True])
    for _ in range(4):
        act_a, sa = a.predict(obs, state=sa, episode_start=start, deterministic=True)
        act_b, sb = b.predict(obs, state=sb, episode_start=start, deterministic=True)
        np.testing.assert_array_equal(act_a, act_b)
        obs, *_ = env.step(act_a)
        start = np.array([False])
    # stochastic actions are reproducible with the same torch seed
    import torch

    def sample(seed: int) -> np.ndarray:
        torch.manual_seed(seed)
        if a.use_sde:  # gSDE draws its exploration matrix once, not per action
            a.policy.reset_noise(1)
        act, _ = a.predict(obs, state=None, episode_start=np.array([True]), deterministic=False)
        return act

    np.testing.assert_array_equal(sample(1), sample(1))
    assert not np.array_equal(sample(1), sample(2))


def test_explorer_keeps_and_resets_the_lstm_state(trained: Path, half_known: OccupancyGrid) -> None:
    ex = MaSlamExplorer(weights=trained / "model.zip")
    ex.reset()
    d1 = ex.decide(half_known, POSE, StructureState())
    assert d1 is not None and ex.lstm_state is not None
    h1 = [np.copy(x) for x in ex.lstm_state[0]]
    d2 = ex.decide(half_known, POSE, StructureState())
    assert d2 is not None
    # the second decision fed the first one's LSTM state: the hidden state moved on
    assert not all(np.array_equal(x, y) for x, y in zip(h1, ex.lstm_state[0], strict=True))
    ex.reset()
    assert ex.lstm_state is None and ex.episode_start
    d3 = ex.decide(half_known, POSE, StructureState())
    assert d3 is not None
    assert d3.info["action"] == d1.info["action"]  # a fresh run starts from a zero state
    # the AOU keeps the target on the known side (the unknown half is x >= 5 m)
    assert d1.look_at is not None and d1.target[0] < 5.5
    assert ex.aou.calls == 1


def test_explorer_stops_when_L_is_empty(trained: Path, box_grid: OccupancyGrid) -> None:
    ex = MaSlamExplorer(weights=trained / "model.zip")
    assert ex.decide(box_grid, np.array([2.0, 0.0, 0.0]), StructureState()) is None


def test_registered_as_ma_slam(trained: Path) -> None:
    from maslam.decision.explorer import make_explorer

    ex = make_explorer("ma-slam", weights=trained / "model.zip")
    assert ex.name == "ma-slam"


def test_missing_weights_name_the_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.zip"
    with pytest.raises(DecisionError, match=r"nope\.zip.*not found.*\(3, 32, 64\)"):
        MaSlamExplorer(weights=missing)
    bad = tmp_path / "bad.zip"
    bad.write_text("not a zip")
    with pytest.raises(DecisionError, match=r"bad\.zip: not a RecurrentPPO"):
        load_policy(bad, (3, 32, 64))


def test_weights_from_another_observation_shape(tmp_path: Path) -> None:
    from maslam.decision.policy import make_model

    small = StructureParams(map_rows=16, map_cols=32)
    env = ExploreEnv(SMOKE_CFG, structure=small)
    path = tmp_path / "small.zip"
    make_model(env, SMOKE_CFG).save(str(path))
    with pytest.raises(DecisionError, match=r"small\.zip.*\(3, 16, 32\).*expected \(3, 32, 64\)"):
        MaSlamExplorer(weights=path)
    # the same file is fine for the matching structure parameters
    assert MaSlamExplorer(weights=path, structure=small).structure.map_rows == 16


def test_map_completeness(half_known: OccupancyGrid) -> None:
    free_m2 = float(np.count_nonzero(half_known.free_mask())) * 0.01
    assert map_completeness(half_known, 2 * free_m2) == pytest.approx(0.5)
    # no explorable area given: unknown cells within 2 m (20 columns) of the known box count
    unknown_m2 = 40 * 20 * 0.01
    assert map_completeness(half_known) == pytest.approx(free_m2 / (free_m2 + unknown_m2))


def test_reached_target_without_gain_goes_into_q(trained: Path, half_known: OccupancyGrid) -> None:
    ex = MaSlamExplorer(weights=trained / "model.zip")
    state = StructureState()
    d = ex.decide(half_known, POSE, state)
    assert d is not None and d.look_at is not None
    ex.report_reached(d.target)
    ex.decide(half_known, POSE, state)  # same map: the trip showed nothing new
    assert bool(state.is_excluded(d.look_at)[0])
    # without report_reached nothing is excluded
    ex2, state2 = MaSlamExplorer(weights=trained / "model.zip"), StructureState()
    d = ex2.decide(half_known, POSE, state2)
    ex2.decide(half_known, POSE, state2)
    assert d is not None and not bool(state2.is_excluded(d.look_at)[0])


def test_train_command_reads_the_config_and_stops_at_its_wall_budget(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from typer.testing import CliRunner

    from maslam.eval.cli import app

    for k, v in {
        "N_STEPS": "32",
        "N_EPOCHS": "1",
        "GENERATED_WORLDS": "1",
        "GENERATED_AREA_M2": "100",
        "ENV1_PROBABILITY": "0",
        "EPISODE_LENGTH": "5",
    }.items():
        monkeypatch.setenv(f"MASLAM__DECISION__{k}", v)
    out = tmp_path / "train"
    args = ["train", "--timesteps", "100000", "--max-wall-min", "0.1", "--out", str(out)]
    res = CliRunner().invoke(app, [*args, "--checkpoint-every", "0", "--eval-every", "0"])
    assert res.exit_code == 0, res.output
    meta = json.loads((out / "model.json").read_text())
    assert meta["stopped_by_wall_budget"] and 0 < meta["timesteps"] < 100000
    assert meta["decision_config"]["n_steps"] == 32
    assert "n_steps: 32" in (out / "config.yaml").read_text()
    assert (out / "model.zip").is_file()


def test_bench_decision_times_whole_decisions() -> None:
    from maslam.decision.bench import run_bench_decision

    r = run_bench_decision(worlds=["env4"], decisions_per_world=3, untrained=True)
    assert 1 <= r["decisions"] <= 3 and r["weights"] == "untrained"
    # a decision includes its global plan, so it costs at least as much as the plan
    assert r["decision_ms_p95"] >= r["decision_ms_mean"] * 0.5 > 0
    assert r["decision_ms_mean"] >= r["plan_ms_mean"] > 0


def test_direct_L_takes_over_when_the_structured_L_runs_empty(trained: Path) -> None:
    # the frontier runs exactly along an ROI edge (column 48 = 12 ROIs of 4): no boundary
    # ROI, so the structured map's L is empty while frontier cells remain
    g = half_known_grid(48)
    from maslam.structure.structured_map import StructuredMap

    assert len(StructuredMap.from_grid(g, POSE, StructureParams(), None).boundary_points) == 0
    off = MaSlamExplorer(weights=trained / "model.zip", direct_fallback=False)
    assert off.decide(g, POSE, StructureState()) is None
    on = MaSlamExplorer(weights=trained / "model.zip")
    dec = on.decide(g, POSE, StructureState())
    assert dec is not None and dec.info["direct_fallback"] and on.fallbacks == 1
    assert dec.look_at is not None and 4.0 < dec.look_at[0] < 5.2  # at the frontier x=4.8


def test_direct_L_takes_over_when_no_structured_point_is_feasible(
    trained: Path, monkeypatch
) -> None:
    # a structured L whose only point lies deep in unknown space, > 1 m from any cell the
    # robot can reach: the AOU finds nothing feasible, which must not end the run while
    # the full-resolution frontier still has reachable points
    from maslam.structure.structured_map import StructuredMap

    far = property(lambda self: np.array([[9.5, 2.0]]))
    monkeypatch.setattr(StructuredMap, "boundary_points", far)
    g = half_known_grid(50)
    off = MaSlamExplorer(weights=trained / "model.zip", direct_fallback=False)
    assert off.decide(g, POSE, StructureState()) is None
    on = MaSlamExplorer(weights=trained / "model.zip", boundary_repair_m=0.0)
    dec = on.decide(g, POSE, StructureState())
    assert dec is not None and dec.info["direct_fallback"] and on.fallbacks == 1
    assert dec.look_at is not None and 4.0 < dec.look_at[0] < 5.2
    # with stand-ins (the default) the far point's stand-in, a frontier cell within
    # 2.5 m of it, is a candidate already: no fallback is needed
    dflt = MaSlamExplorer(weights=trained / "model.zip")
    dec = dflt.decide(g, POSE, StructureState())
    assert dec is not None and not dec.info["direct_fallback"] and dflt.fallbacks == 0
    assert dec.look_at is not None and 4.0 < dec.look_at[0] < 5.2


def test_squashed_actions_train_and_stay_inside_the_bound(tmp_path: Path) -> None:
    from maslam.decision.train import train

    cfg = SMOKE_CFG.model_copy(update={"squash_actions": True})
    res = train(64, tmp_path, seed=0, cfg=cfg, checkpoint_every=0, eval_every=0)
    assert res.timesteps == 64
    from sb3_contrib import RecurrentPPO

    model = RecurrentPPO.load(tmp_path / "model.zip", device="cpu")
    assert model.use_sde and model.policy.squash_output
    env = ExploreEnv(cfg, seed=3)
    obs, _ = env.reset(seed=3)
    acts = [model.predict(obs, deterministic=False)[0] for _ in range(20)]
    # squashed, not clipped: strictly inside (-1, 1)
    assert np.all(np.abs(np.asarray(acts)) < 1.0)


def test_keypoint_features_find_a_marked_cell() -> None:
    import torch

    from maslam.decision.policy import MapFeatures

    env = ExploreEnv(SMOKE_CFG)
    f = MapFeatures(env.observation_space, 128, keypoints=4)
    assert f.features_dim == 128 + 3 + 8
    with torch.no_grad():
        conv = f.cnn[0]
        conv.weight.zero_()
        conv.bias.zero_()
        conv.weight[0, 2, 1, 1] = 1.0  # h1 channel 0 = the M_p channel at stride 2
        f.kp_score.weight.zero_()
        f.kp_score.bias.zero_()
        f.kp_score.weight[0, 0, 0, 0] = 60.0  # keypoint 0 peaks where M_p is set
        m = torch.zeros(1, 3, 32, 64)
        m[0, 2, 24, 48] = 1.0  # row 24 of 32, column 48 of 64
        obs = {"map": m, "prev_action": torch.zeros(1, 2), "completeness": torch.zeros(1, 1)}
        kp = f(obs)[0, 128:136].reshape(4, 2)
    # h1 is 16 x 32; the marked cell lands at h1 (12, 24): x = -1 + 2 * 24 / 31
    assert kp[0, 0].item() == pytest.approx(-1 + 2 * 24 / 31, abs=0.02)
    assert kp[0, 1].item() == pytest.approx(-1 + 2 * 12 / 15, abs=0.02)
    assert np.allclose(kp[1:].numpy(), 0.0, atol=1e-6)  # flat scores: the centre


def test_geodesic_features_feed_the_path_distances_and_save_with_the_policy(
    tmp_path: Path,
) -> None:
    import torch

    from maslam.decision.masl import load_policy
    from maslam.decision.policy import MapFeatures, geodesic_channels, make_model

    env = ExploreEnv(SMOKE_CFG)
    f = MapFeatures(env.observation_space, 128, geodesic=True)
    assert f.cnn[0].in_channels == 6
    obs, _ = env.reset(seed=4)
    m = torch.as_tensor(obs["map"][None])
    x = f.map_input(m)
    assert torch.equal(x[:, :3], m) and torch.equal(x[:, 3:], geodesic_channels(m))
    # a precomputed batch is used when its size matches, ignored otherwise
    f.precomputed_geo = torch.zeros(1, 3, 32, 64)
    assert torch.equal(f.map_input(m)[:, 3:], torch.zeros(1, 3, 32, 64))
    assert torch.equal(f.map_input(m.repeat(2, 1, 1, 1))[:1, 3:], geodesic_channels(m))
    # the option travels with the weights file
    cfg = SMOKE_CFG.model_copy(update={"geodesic_features": True})
    from stable_baselines3.common.vec_env import DummyVecEnv

    model = make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0)
    model.save(tmp_path / "geo.zip")
    back = load_policy(tmp_path / "geo.zip", env.observation_space["map"].shape)
    assert back.policy.features_extractor.geodesic
    a1, _ = model.predict(obs, deterministic=True)
    a2, _ = back.predict(obs, deterministic=True)
    np.testing.assert_allclose(a1, a2, atol=1e-6)


def test_natural_stop_when_no_candidate_shows_the_minimum_view(trained: Path) -> None:
    """``stop_min_view_m2``: a seen room whose only boundary is a strip of unseen cells
    (0.12 m^2) is done; with 0 the explorer still drives to it (before session 55, the
    runs that went on for hundreds of metres after their map was complete)."""
    from maslam.structure.structured_map import StructuredMap

    d = np.zeros((40, 100), np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    d[20, 40:52] = -1  # a speckle strip the lidar missed
    g = OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))
    assert len(StructuredMap.from_grid(g, POSE, StructureParams(), None).boundary_points) >= 1
    done = MaSlamExplorer(weights=trained / "model.zip")
    assert done.stop_min_view_m2 == 1.0  # the default
    assert done.decide(g, POSE, StructureState()) is None and done.view_stops == 1
    keen = MaSlamExplorer(weights=trained / "model.zip", stop_min_view_m2=0.0)
    dec = keen.decide(g, POSE, StructureState())
    assert dec is not None and keen.view_stops == 0
    assert dec.look_at is not None and abs(dec.look_at[1] - 2.05) < 0.5  # at the strip
    # a real frontier shows far more than 1 m^2: no stop
    open_ = MaSlamExplorer(weights=trained / "model.zip")
    assert open_.decide(half_known_grid(50), POSE, StructureState()) is not None
    assert open_.view_stops == 0
    with pytest.raises(DecisionError, match="stop_min_view_m2"):
        MaSlamExplorer(weights=trained / "model.zip", stop_min_view_m2=-1.0)


def _two_pockets() -> OccupancyGrid:
    """A known 14 m x 4 m hall with two unseen pockets by its north wall, 2.5 m and
    9.5 m east of ``POSE``."""
    d = np.zeros((40, 140), np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    d[25:39, 35:50] = -1
    d[25:39, 110:125] = -1
    return OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))


def test_the_natural_stop_weighs_each_view_against_its_trip(trained: Path) -> None:
    """``stop_view_per_m``: a candidate is worth the trip when its view reaches
    ``stop_min_view_m2`` plus this much per metre of its path; when none is, a stop."""
    g = _two_pockets()
    assert MaSlamExplorer(weights=trained / "model.zip").stop_view_per_m == 0.1  # the default
    ex = MaSlamExplorer(weights=trained / "model.zip", stop_view_per_m=0.0)
    assert ex.decide(g, POSE, StructureState()) is not None
    c = ex.last_candidates
    assert c is not None and len(c) >= 2 and (c.view_m2 >= 1.0).all()
    best = float(np.max((c.view_m2 - 1.0) / c.path_m))  # m^2 per m the best one affords
    far = MaSlamExplorer(weights=trained / "model.zip", stop_view_per_m=best + 0.05)
    assert far.decide(g, POSE, StructureState()) is None and far.view_stops == 1
    near = MaSlamExplorer(weights=trained / "model.zip", stop_view_per_m=best - 0.05)
    assert near.decide(g, POSE, StructureState()) is not None and near.view_stops == 0
    with pytest.raises(DecisionError, match="stop_view_per_m"):
        MaSlamExplorer(weights=trained / "model.zip", stop_view_per_m=-0.1)


def test_endgame_nearest_takes_the_nearest_remnant_by_path(trained: Path) -> None:
    """``endgame_nearest_view_m2``: when no candidate shows that much unknown area, the
    nearest candidate by path (among those that show ``stop_min_view_m2``) is the
    target, whatever the policy chose; with the largest view above it, the policy's."""
    g = _two_pockets()
    ex = MaSlamExplorer(weights=trained / "model.zip", endgame_nearest_view_m2=1e4)
    dec = ex.decide(g, POSE, StructureState())
    assert dec is not None
    c = ex.last_candidates
    assert c is not None and len(c) >= 2
    ok = c.view_m2 >= ex.stop_min_view_m2 + ex.stop_view_per_m * c.path_m
    k = int(np.argmin(np.where(ok, c.path_m, np.inf)))
    assert np.allclose(dec.look_at, c.points[k])
    assert dec.look_at[0] < 7.0  # the near pocket, not the far one
    assert ex.nearest_firsts == int(dec.info["nearest_first"])
    # the largest view above the threshold: the policy's choice stands
    keep = MaSlamExplorer(weights=trained / "model.zip", endgame_nearest_view_m2=1e-3)
    dk = keep.decide(g, POSE, StructureState())
    assert dk is not None and not dk.info["nearest_first"] and keep.nearest_firsts == 0
    with pytest.raises(DecisionError, match="endgame_nearest_view_m2"):
        MaSlamExplorer(weights=trained / "model.zip", endgame_nearest_view_m2=-1.0)
