"""Uniform random actions: the floor every controller should beat."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .base import Policy

__all__ = ["RandomPolicy"]


class RandomPolicy(Policy):
    """Independent uniform actions in [-1, 1]^2 per agent, from the policy's own generator.

    Args:
        env: a ``usv_formation_v0`` env or a wrapper of one.
        seed: seed of the policy's ``np.random.Generator`` (None: fresh entropy). The env's
            action spaces are not touched, so seeding them elsewhere is unaffected.
    """

    def __init__(self, env: Any, seed: int | None = None) -> None:
        super().__init__(env)
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0):
            raise ValueError(f"seed={seed!r} is invalid: must be None or a non-negative integer")
        self.rng = np.random.default_rng(seed)

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = self._check_observations(observations)
        draws = self.rng.uniform(-1.0, 1.0, size=(len(agents), 2)).astype(np.float32)
        return {a: draws[k] for k, a in enumerate(agents)}
