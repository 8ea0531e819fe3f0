"""The decision network: a spatial CNN over M' plus (a_{t-1}, A_{t-1}), then a 32-unit LSTM.

:class:`MapFeatures` is a stable-baselines3 features extractor for the env's Dict
observation (``map`` ``(3, F, G)``, ``prev_action`` ``(2,)``, ``completeness`` ``(1,)``):
three stride-2 3x3 convolutions (16, 32, 32 channels, ReLU) on the map, flattened and
projected to ``cnn_features`` units, concatenated with the previous action and the
completeness. sb3-contrib's ``RecurrentPPO`` (``MultiInputLstmPolicy``) puts the LSTM
(``lstm_hidden_size=32``, the paper's size) on top and the actor / critic heads after it.

Importing this module imports torch; the rest of the package imports it lazily.
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from maslam.decision.config import DecisionConfig
from maslam.decision.errors import DecisionError

MAP_KEY = "map"
EXTRA_KEYS = ("prev_action", "completeness")


class MapFeatures(BaseFeaturesExtractor):
    """CNN on ``obs["map"]`` + concat of ``prev_action`` and ``completeness``.

    Output size ``cnn_features + 3``. The map is read as is (float32 in [-1, 1]); no
    image normalisation.
    """

    def __init__(self, observation_space: spaces.Dict, cnn_features: int = 128) -> None:
        if not isinstance(observation_space, spaces.Dict) or (
            MAP_KEY not in observation_space.spaces
        ):
            raise DecisionError("MapFeatures needs a Dict observation space with a 'map' entry")
        extra = sum(int(observation_space[k].shape[0]) for k in EXTRA_KEYS)
        super().__init__(observation_space, features_dim=cnn_features + extra)
        c = int(observation_space[MAP_KEY].shape[0])
        self.cnn = nn.Sequential(
            nn.Conv2d(c, 16, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            sample = torch.as_tensor(observation_space[MAP_KEY].sample()[None]).float()
            n_flat = int(self.cnn(sample).shape[1])
        self.project = nn.Sequential(nn.Linear(n_flat, cnn_features), nn.ReLU())

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        z = self.project(self.cnn(obs[MAP_KEY].float()))
        return torch.cat([z, *(obs[k].float() for k in EXTRA_KEYS)], dim=1)


def policy_kwargs(cfg: DecisionConfig | None = None) -> dict[str, Any]:
    """``policy_kwargs`` for ``RecurrentPPO("MultiInputLstmPolicy", ...)``."""
    cfg = cfg if cfg is not None else DecisionConfig()
    return {
        "features_extractor_class": MapFeatures,
        "features_extractor_kwargs": {"cnn_features": cfg.cnn_features},
        "lstm_hidden_size": cfg.lstm_hidden,
        "n_lstm_layers": 1,
        "shared_lstm": False,
        "enable_critic_lstm": True,
        "net_arch": {"pi": [64], "vf": [64]},
        **({"squash_output": True} if cfg.squash_actions else {}),
    }


def ppo_kwargs(cfg: DecisionConfig | None = None) -> dict[str, Any]:
    """RecurrentPPO hyper-parameters from the config (the paper's batch 32, gamma 0.99,
    learning rate 2.5e-4; the rest sb3-contrib's defaults unless configured)."""
    cfg = cfg if cfg is not None else DecisionConfig()
    return {
        "learning_rate": cfg.learning_rate,
        "n_steps": cfg.n_steps,
        "batch_size": cfg.batch_size,
        "n_epochs": cfg.n_epochs,
        "gamma": cfg.gamma,
        "gae_lambda": cfg.gae_lambda,
        "clip_range": cfg.clip_range,
        "ent_coef": cfg.ent_coef,
        "use_sde": cfg.squash_actions,  # sb3 squashes only with gSDE
        "policy_kwargs": policy_kwargs(cfg),
    }


def make_model(env: Any, cfg: DecisionConfig | None = None, *, seed: int | None = 0) -> Any:
    """A fresh ``RecurrentPPO`` on ``env`` (CPU) with :func:`ppo_kwargs`."""
    from sb3_contrib import RecurrentPPO

    cfg = cfg if cfg is not None else DecisionConfig()
    torch.set_num_threads(cfg.torch_threads)
    return RecurrentPPO(
        "MultiInputLstmPolicy", env, seed=seed, device="cpu", verbose=0, **ppo_kwargs(cfg)
    )
