"""A stable-baselines3 features extractor that shows the policy a chosen subset of the observation fields.

Imported by ``train/ppo.py`` when training with ``--policy-fields`` and by SB3 when it
loads such a model (the class is referenced by name in the saved model), so it lives
with the policy loader in :mod:`baselines`. Needs torch and stable-baselines3.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

__all__ = ["FLEET_FIELDS", "FieldSelector"]

FLEET_FIELDS = (
    "u",
    "v",
    "r",
    "cos_psi",
    "sin_psi",
    "barycenter_error_x",
    "barycenter_error_y",
    "barycenter_rate_x",
    "barycenter_rate_y",
    "nsb_x",
    "nsb_y",
)
"""The vessel's own motion, the fleet-level barycenter task and the NSB command (residual mode).

Without the slot, neighbour and obstacle fields, vessels at station (same heading, same
barycenter error) see nearly the same input, so a residual learnt from them moves the
fleet together instead of pulling vessels off their slots; the NSB command underneath
keeps the formation and the clearance.
"""


class FieldSelector(BaseFeaturesExtractor):
    """Features = ``observation[..., indices]`` (after SB3's VecNormalize, if any).

    Args:
        observation_space: the env's per-vessel observation space.
        indices: positions of the fields to keep (``env.observation_layout.index(name)``).
    """

    def __init__(self, observation_space: spaces.Box, indices: Sequence[int]) -> None:
        indices = [int(i) for i in indices]
        size = observation_space.shape[0]
        if not indices or min(indices) < 0 or max(indices) >= size:
            raise ValueError(f"indices {indices} must be non-empty positions of an observation of {size} fields")
        super().__init__(observation_space, features_dim=len(indices))
        self.register_buffer("indices", torch.as_tensor(indices, dtype=torch.long))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return observations.index_select(-1, self.indices)
