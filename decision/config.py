"""Parameters of the learned explorer and its training (paper's table as defaults)."""

from __future__ import annotations

from pydantic import Field

from maslam.slam.config import StrictModel


class DecisionConfig(StrictModel):
    method: str = Field("frontier", description="explorer in the registry")
    coverage_scale: float = Field(0.02, ge=0, description="mu: weight of the coverage gain")
    episode_length: int = Field(40, ge=1, description="decisions per training episode")
    batch_size: int = Field(32, ge=1)
    gamma: float = Field(0.99, gt=0, le=1)
    learning_rate: float = Field(2.5e-4, gt=0)
    lstm_hidden: int = Field(32, ge=1)
    aou: bool = Field(True, description="apply the Action Optimization Unit")
