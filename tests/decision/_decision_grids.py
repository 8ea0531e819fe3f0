"""Synthetic grids and a small config of the decision tests."""

from __future__ import annotations

from typing import Any

import numpy as np

from maslam.decision.config import DecisionConfig
from maslam.slam.grid import OccupancyGrid


def half_known_grid(frontier_col: int = 50) -> OccupancyGrid:
    """10 m x 4 m at 0.1 m, origin (0, 0): columns < ``frontier_col`` known free (walled
    on three sides), the rest unknown."""
    d = np.full((40, 100), -1, dtype=np.int8)
    d[:, :frontier_col] = 0
    d[[0, -1], :frontier_col] = 100
    d[:, 0] = 100
    return OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))


def small_training_config(**overrides: object) -> DecisionConfig:
    """A decision config for quick tests: small generated offices, 8-decision episodes,
    32-step rollouts, one optimisation epoch."""
    base = {
        "n_steps": 32,
        "n_epochs": 1,
        "generated_worlds": 2,
        "generated_area_m2": 120.0,
        "env1_probability": 0.0,
        "episode_length": 8,
        "eval_worlds": 1,
    }
    return DecisionConfig(**{**base, **overrides})


def replay_actions(model: Any, demos: Any) -> tuple[np.ndarray, np.ndarray]:
    """The deterministic actions of ``model`` on every demonstrated state, the LSTM state
    carried step by step through each episode (sb3's inference path), and the
    demonstrated actions: two ``(N, 2)`` arrays."""
    got, want = [], []
    for e in demos.episodes:
        state = None
        for t in range(len(e["actions"])):
            obs = {k: v[t] for k, v in e["obs"].items()}
            a, state = model.predict(
                obs, state=state, episode_start=np.array([t == 0]), deterministic=True
            )
            got.append(np.asarray(a, dtype=np.float64).reshape(2))
            want.append(np.asarray(e["actions"][t], dtype=np.float64))
    return np.array(got), np.array(want)
