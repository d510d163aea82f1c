"""The paper's NSB guidance as a policy of the ``usv_formation_v0`` env."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from .base import Policy

__all__ = ["NSBPolicy"]


class NSBPolicy(Policy):
    """Null-Space-based Behavioral guidance (Arrichiello, Chiaverini, Fossen 2006) as a policy.

    Privileged: it ignores the observations' content and reads the full simulation state
    through the env's documented accessor ``env.nsb_guidance()``, which is
    ``env.simulation.guidance(env.fleet_state)`` (cached per state): the very guidance
    code of the simulation core, which the residual action mode also adds to. In the "velocity" mode it sends the NSB command encoded by
    :func:`usv_formation_env.actions.velocity_to_action` (the function the residual mode
    encodes with); in the "residual" mode it sends zero residuals, which reproduce that
    command exactly. The "thrust" mode bypasses the maneuvering controller that NSB
    needs, so it is refused.

    Attributes:
        saturated_steps: calls in which some NSB command exceeded the velocity action's
            range and was shrunk along its direction (see ``EnvConfig.velocity_scale``).
    """

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        mode = self.env.action_mode
        if mode not in ("velocity", "residual"):
            raise ValueError(
                f"NSBPolicy needs action_mode 'velocity' or 'residual', the env has {mode!r}: "
                "in 'thrust' mode the maneuvering controller that turns NSB velocities into forces is bypassed"
            )
        self.saturated_steps = 0
        self._index = {a: i for i, a in enumerate(self.env.possible_agents)}

    def velocity(self) -> np.ndarray:
        """The NSB velocity command of the current state, NED, m/s, (n, 2)."""
        return self.env.nsb_guidance().velocity[0]

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = self._check_observations(observations)
        env = self.env
        if env.action_mode == "residual":
            return {a: np.zeros(2, dtype=np.float32) for a in agents}
        velocity = self.velocity()
        scale = env.config.env.velocity_scale
        if np.abs(velocity).max() > scale:
            self.saturated_steps += 1
        # env.nsb_action() is velocity_to_action(velocity, scale), cached per state.
        action = env.nsb_action()
        return {a: action[self._index[a]] for a in agents}

    def act_batch(self, env: Any, observations: np.ndarray) -> np.ndarray:
        """NSB's actions (B, n, 2) in every episode of the batched env ``env`` (see :mod:`baselines.base`).

        The batched env's ``nsb_action()``, the array the PettingZoo env's is the row of
        (zeros in the "residual" mode); ``saturated_steps`` counts the episode-steps with a
        saturated command.
        """
        obs = self._check_batch(env, observations)
        if env.action_mode == "residual":
            return np.zeros((*obs.shape[:2], 2), dtype=np.float32)
        velocity = env.nsb_guidance().velocity
        self.saturated_steps += int(np.count_nonzero(np.abs(velocity).max(axis=(1, 2)) > env.config.env.velocity_scale))
        return env.nsb_action()
