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

    Attributes:
        rng: the generator of :meth:`__call__`, and of :meth:`act_batch` while ``batch_rngs`` is None.
        batch_rngs: None, or one generator per episode of a batch (B of them), which
            :meth:`act_batch` then draws episode b's actions from.
    """

    def __init__(self, env: Any, seed: int | None = None) -> None:
        super().__init__(env)
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0):
            raise ValueError(f"seed={seed!r} is invalid: must be None or a non-negative integer")
        self.rng = np.random.default_rng(seed)
        self.batch_rngs: list[np.random.Generator] | None = None

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = self._check_observations(observations)
        draws = self.rng.uniform(-1.0, 1.0, size=(len(agents), 2)).astype(np.float32)
        return {a: draws[k] for k, a in enumerate(agents)}

    def act_batch(self, env: Any, observations: np.ndarray) -> np.ndarray:
        """Uniform actions (B, n, 2) in every episode of the batched env ``env`` (see :mod:`baselines.base`).

        Episode b draws from ``batch_rngs[b]``, or, while that is None, every episode in
        turn from ``rng``. An episode draws for its live vessels only, in vessel order, as
        :meth:`__call__` draws for the live agents, so a generator gives the same actions in
        either env; a lost vessel's row is 0 (the env ignores it).
        """
        obs = self._check_batch(env, observations)
        rngs = [self.rng] * len(obs) if self.batch_rngs is None else self.batch_rngs
        if len(rngs) != len(obs):
            raise ValueError(f"batch_rngs holds {len(rngs)} generators for a batch of {len(obs)} episodes: one per episode")
        alive = env.alive()
        actions = np.zeros((*obs.shape[:2], 2), dtype=np.float32)
        # One stream per episode, so a loop over the B generators (a draw of (n, 2) each).
        for b, rng in enumerate(rngs):
            actions[b, alive[b]] = rng.uniform(-1.0, 1.0, size=(int(alive[b].sum()), 2)).astype(np.float32)
        return actions
