"""The point head: geodesic channels, the cell-choosing actor, its cloning and reload."""

from __future__ import annotations

from collections import deque
from pathlib import Path

import numpy as np
import pytest
from _decision_grids import replay_actions, small_training_config

from maslam.decision.config import DecisionConfig

torch = pytest.importorskip("torch")

CFG = small_training_config(action_head="point")


def _bfs(md: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Reference 8-connected BFS over free cells (and the start cells), in steps."""
    h, w = md.shape
    d = np.full((h, w), np.inf)
    q: deque[tuple[int, int]] = deque()
    for r, c in zip(*np.nonzero(start), strict=True):
        d[r, c] = 0
        q.append((int(r), int(c)))
    while q:
        r, c = q.popleft()
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and np.isinf(d[rr, cc]):
                    if md[rr, cc] == 0 or start[rr, cc]:
                        d[rr, cc] = d[r, c] + 1
                        q.append((rr, cc))
    return d


def test_geodesic_channels_go_around_walls_and_mark_frontiers() -> None:
    from maslam.decision.policy import geodesic_channels

    h, w = 12, 20
    md = np.zeros((h, w), dtype=np.float32)
    md[:, 10] = 1.0  # a wall with one gap at the top
    md[0, 10] = 0.0
    md[:, 17:] = -1.0  # unknown on the right
    md[6:9, 3:6] = 1.0  # a block
    mp = np.zeros((h, w), dtype=np.float32)
    mp[10, 2] = 1.0
    m = torch.as_tensor(np.stack([md, np.zeros_like(md), mp])[None])
    reach, dist, frontier = (c.numpy() for c in geodesic_channels(m)[0])
    ref = _bfs(md, mp > 0)
    ok = np.isfinite(ref)
    np.testing.assert_array_equal(reach > 0.5, ok)
    np.testing.assert_allclose(dist[ok] * (h + w), ref[ok])
    np.testing.assert_array_equal(dist[~ok], 1.0)
    # across the wall straight is 1 cell; around it through the gap is far more
    assert dist[10, 11] * (h + w) == pytest.approx(ref[10, 11]) and ref[10, 11] > 15
    # frontier: the free column next to the unknown band, nothing else
    expect = np.zeros((h, w), dtype=bool)
    expect[:, 16] = True
    np.testing.assert_array_equal(frontier > 0.5, expect)


def test_point_policy_acts_on_cells_and_reloads(tmp_path: Path) -> None:
    from sb3_contrib import RecurrentPPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.policy import PointLstmPolicy, make_model

    env = DummyVecEnv([lambda: ExploreEnv(CFG)])
    model = make_model(env, CFG, seed=0)
    assert isinstance(model.policy, PointLstmPolicy)
    obs = env.reset()
    det, _ = model.predict(obs, deterministic=True)
    rows, cols = 32, 64
    # a deterministic action is a cell centre of the observation window
    col = (det[0, 0] + 1) / 2 * cols - 0.5
    row = (det[0, 1] + 1) / 2 * rows - 0.5
    assert col == pytest.approx(round(col), abs=1e-4) and row == pytest.approx(round(row), abs=1e-4)
    sto = np.array([model.predict(obs, deterministic=False)[0][0] for _ in range(5)])
    assert np.ptp(sto, axis=0).max() > 1e-3  # the Gaussian noise is on
    model.learn(32)
    path = tmp_path / "p.zip"
    model.save(str(path))
    again = RecurrentPPO.load(str(path), device="cpu")
    assert isinstance(again.policy, PointLstmPolicy)
    np.testing.assert_array_equal(
        again.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )


def test_point_cloning_picks_the_demonstrated_cells() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    from maslam.decision.env import ExploreEnv
    from maslam.decision.imitation import behaviour_clone, collect_demonstrations
    from maslam.decision.policy import make_model

    demos = collect_demonstrations(CFG, 4, seed=1)
    model = make_model(DummyVecEnv([lambda: ExploreEnv(CFG)]), CFG, seed=0)
    hist = behaviour_clone(model, demos, epochs=60, batch_episodes=4, learning_rate=3e-3)
    assert hist[-1]["cell_cross_entropy"] < 0.3 * hist[0]["cell_cross_entropy"]
    # through predict (the LSTM state carried step by step): the demonstrated cell
    got, want = replay_actions(model, demos)
    cells = np.floor((np.stack([got, want]) + 1) / 2 * [64, 32])
    assert (cells[0] == cells[1]).all(axis=1).mean() >= 0.8


def test_point_head_needs_the_map_frame() -> None:
    with pytest.raises(ValueError, match="action_frame 'map'"):
        DecisionConfig(action_head="point", action_frame="robot")
