"""Paired held-out evaluation: the same starts for every policy, differences per start."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _decision_grids import small_training_config

from maslam.decision.errors import DecisionError
from maslam.decision.paired import DEMONSTRATOR, paired_entry, paired_held_out, paired_table


def _weights(tmp_path: Path, cfg) -> Path:
    pytest.importorskip("torch")
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import make_model

    path = tmp_path / "model.zip"
    make_model(DummyVecEnv([lambda: ExploreEnv(cfg)]), cfg, seed=0).save(str(path))
    return path


def test_a_policy_paired_with_itself_differs_by_nothing(tmp_path: Path) -> None:
    cfg = small_training_config(episode_length=4, demonstrator="boundary-gain")
    w = _weights(tmp_path, cfg)
    seen: list[tuple[str, int]] = []
    res = paired_held_out(
        [w, w, DEMONSTRATOR],
        cfg=cfg,
        episodes=2,
        first_seed=7,
        progress=lambda name, i: seen.append((name, i)),
    )
    a, b, rule = res["policies"]
    assert rule["policy"] == DEMONSTRATOR and len(rule["per_episode"]["path_m"]) == 2
    assert all(x > 0 for x in rule["per_episode"]["path_m"])  # the rule drove somewhere
    assert all(1 <= n <= 4 for n in a["per_episode"]["decisions"])
    # the same weights on the same starts repeat exactly (fast mode is deterministic)
    assert a["per_episode"] == b["per_episode"]
    same, other = res["paired"]
    assert same["baseline"] == str(w) and same["policy"] == str(w)
    assert same["path_diff_m"] == 0.0 and same["same"] == 2 and same["longer"] == 0
    # the rule against the untrained policy: the difference is the per-start mean
    d = np.subtract(rule["per_episode"]["path_m"], a["per_episode"]["path_m"])
    assert np.abs(d).max() > 0  # they do drive differently, so the pairing is tested
    assert other["path_diff_m"] == pytest.approx(float(d.mean()))
    assert other["shorter"] + other["same"] + other["longer"] == 2
    assert seen[:2] == [(str(w), 1), (str(w), 2)] and len(seen) == 6
    table = paired_table(res)
    assert "(baseline)" in table and "+0.0 ± 0.0" in table
    json.dumps(res)  # plain JSON types only


def test_agreement_with_the_demonstrator_is_measured_on_request(tmp_path: Path) -> None:
    base = {
        "episode_length": 4,
        "demonstrator": "boundary-gain",
        "action_head": "candidate",
        "action_frame": "robot",
        "observation_window": "robot",
        "max_candidates": 16,
        "candidate_scores": True,
        "endgame_min_view_m2": 2.0,
    }
    prior_cfg = small_training_config(**base, candidate_prior_m=1.0)  # untrained: the rule
    for sub in ("prior", "plain"):
        (tmp_path / sub).mkdir()
    prior = _weights(tmp_path / "prior", prior_cfg)
    plain = _weights(tmp_path / "plain", small_training_config(**base))
    res = paired_held_out([DEMONSTRATOR, prior], cfg=prior_cfg, episodes=2, agreement=True)
    rule, net = res["policies"]
    assert rule["agreement"] == 1.0 and net["agreement"] == 1.0
    assert res["paired"][0]["path_diff_m"] == 0.0  # the rule in the network drives the same
    res = paired_held_out([plain], cfg=small_training_config(**base), episodes=2, agreement=True)
    assert 0.0 <= res["policies"][0]["agreement"] < 1.0  # an untrained scorer is not the rule
    res = paired_held_out([plain], cfg=small_training_config(**base), episodes=1)
    assert res["policies"][0]["agreement"] is None  # not measured
    assert "agreement" in paired_table(res)
    json.dumps(res)


def test_paired_evaluation_errors(tmp_path: Path) -> None:
    cfg = small_training_config()
    with pytest.raises(DecisionError, match="no policy"):
        paired_held_out([], cfg=cfg)
    with pytest.raises(DecisionError, match="episodes"):
        paired_held_out([DEMONSTRATOR], cfg=cfg, episodes=0)
    with pytest.raises(DecisionError, match=r"missing\.zip"):
        paired_held_out([tmp_path / "missing.zip"], cfg=cfg, episodes=1)


def test_a_start_one_policy_stops_short_of_is_left_out_of_the_done_difference() -> None:
    # rows: path m, time s, decisions, completeness; the policy stops short on start 1
    base = np.array([[100.0, 300.0, 20, 0.93], [90.0, 280.0, 18, 0.95], [80.0, 250.0, 15, 0.94]])
    pol = np.array([[90.0, 270.0, 19, 0.94], [20.0, 60.0, 5, 0.40], [84.0, 262.0, 16, 0.93]])
    e = paired_entry("p", "b", pol, base, 0.93)
    # over all starts the short stop looks like a 70 m saving
    assert e["path_diff_m"] == pytest.approx((-10 - 70 + 4) / 3)
    assert (e["done"], e["baseline_done"], e["both_done"]) == (2, 3, 2)
    assert e["path_diff_done_m"] == pytest.approx((-10 + 4) / 2)
    assert e["path_diff_done_se_m"] == pytest.approx(np.std([-10, 4], ddof=1) / np.sqrt(2))
    assert e["time_diff_done_s"] == pytest.approx((-30 + 12) / 2)
    assert e["path_ratio_done"] == pytest.approx(174 / 180)
    # none finished by both: NaN, not a number from nothing
    none = paired_entry("p", "b", pol[1:2], base[1:2], 0.93)
    assert none["both_done"] == 0 and np.isnan(none["path_diff_done_m"])
    # without a done completeness there is nothing to restrict to
    assert "both_done" not in paired_entry("p", "b", pol, base, None)


def test_the_table_reports_the_starts_both_finished(tmp_path: Path) -> None:
    cfg = small_training_config(
        episode_length=4, demonstrator="boundary-gain", episode_done_completeness=0.3
    )
    res = paired_held_out([DEMONSTRATOR, DEMONSTRATOR], cfg=cfg, episodes=2, first_seed=7)
    d = res["paired"][0]
    done = [c >= 0.3 for c in res["policies"][0]["per_episode"]["completeness"]]
    assert sum(done) == 2  # the rule gets there in a decision, so both starts count
    assert d["both_done"] == d["done"] == d["baseline_done"] == 2
    assert d["path_diff_done_m"] == 0.0 and d["path_ratio_done"] == 1.0
    assert "on the 2 both finished" in paired_table(res)
