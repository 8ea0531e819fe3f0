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

    Output size ``cnn_features + 3`` (+ ``2 * keypoints``). The map is read as is
    (float32 in [-1, 1]); no image normalisation.

    ``keypoints > 0`` adds a spatial-softmax branch (Levine et al. 2016) on the first
    convolution's output: ``keypoints`` 1x1-conv score maps, each turned into the
    expected (column, row) position under its softmax, in [-1, 1] like the map-frame
    action. A waypoint policy has to output positions; flattening the coarse last
    convolution keeps them only implicitly.
    """

    def __init__(
        self, observation_space: spaces.Dict, cnn_features: int = 128, keypoints: int = 0
    ) -> None:
        if not isinstance(observation_space, spaces.Dict) or (
            MAP_KEY not in observation_space.spaces
        ):
            raise DecisionError("MapFeatures needs a Dict observation space with a 'map' entry")
        extra = sum(int(observation_space[k].shape[0]) for k in EXTRA_KEYS)
        super().__init__(observation_space, features_dim=cnn_features + extra + 2 * keypoints)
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
        self.keypoints = int(keypoints)
        if self.keypoints > 0:
            self.kp_score = nn.Conv2d(16, self.keypoints, kernel_size=1)
            h, w = (int(v) for v in self.cnn[1](self.cnn[0](sample)).shape[2:])
            ys, xs = torch.meshgrid(
                torch.linspace(-1.0, 1.0, h), torch.linspace(-1.0, 1.0, w), indexing="ij"
            )
            self.register_buffer("kp_xy", torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=1))

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        x = obs[MAP_KEY].float()
        h1 = self.cnn[1](self.cnn[0](x))
        z = self.project(self.cnn[2:](h1))
        parts = [z]
        if self.keypoints > 0:
            score = self.kp_score(h1).flatten(start_dim=2)  # (B, K, H*W)
            parts.append((torch.softmax(score, dim=2) @ self.kp_xy).flatten(start_dim=1))
        return torch.cat([*parts, *(obs[k].float() for k in EXTRA_KEYS)], dim=1)


def policy_kwargs(cfg: DecisionConfig | None = None) -> dict[str, Any]:
    """``policy_kwargs`` for ``RecurrentPPO("MultiInputLstmPolicy", ...)``."""
    cfg = cfg if cfg is not None else DecisionConfig()
    return {
        "features_extractor_class": MapFeatures,
        "features_extractor_kwargs": {
            "cnn_features": cfg.cnn_features,
            # only when used, so that policies saved before the option still load
            **({"keypoints": cfg.keypoints} if cfg.keypoints > 0 else {}),
        },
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
