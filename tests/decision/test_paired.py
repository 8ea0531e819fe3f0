"""Paired held-out evaluation: the same starts for every policy, differences per start."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from _decision_grids import small_training_config

from maslam.decision.errors import DecisionError
from maslam.decision.paired import DEMONSTRATOR, paired_held_out, paired_table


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


def test_paired_evaluation_errors(tmp_path: Path) -> None:
    cfg = small_training_config()
    with pytest.raises(DecisionError, match="no policy"):
        paired_held_out([], cfg=cfg)
    with pytest.raises(DecisionError, match="episodes"):
        paired_held_out([DEMONSTRATOR], cfg=cfg, episodes=0)
    with pytest.raises(DecisionError, match=r"missing\.zip"):
        paired_held_out([tmp_path / "missing.zip"], cfg=cfg, episodes=1)
