"""A hand-written policy almost linear in the observations: steer to the slot, follow the barycenter.

Each vessel reads only its own observation: the slot vector (its slot, centred on the
fleet's barycenter, minus its position), the barycenter error sigma_b,d - p_b and the
desired barycenter rate sigma_dot_b,d, all three in the heading frame. Its velocity
command is the sum of the three with unit gains,

    v = (slot + barycenter_error) + sigma_dot_b,d,

which is NSB's composition of the barycenter and formation tasks with Lambda_b =
Lambda_f = I where no obstacle task is active (eq. (6) with v = v_b + v_f, see the NSB
notes: with zero-mean offsets v_f,i = d_i - (p_i - p_b)), computed from what the vessel
observes instead of the simulation state. It ignores the neighbours and the obstacles,
so it is a reference for open water, not for the funnel. In the heading action frame the
action is this vector divided by ``velocity_scale``, a linear function of the
observation followed by the saturation of
:func:`usv_formation_env.actions.velocity_to_action`; in the NED frame the vector is first
rotated by R(psi) with the observed cos psi and sin psi.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from usv_formation_env.actions import velocity_to_action
from usv_formation_env.observation import Layout, ned_velocity

from .base import Policy

__all__ = ["SLOT_TRACKING_FIELDS", "SlotTrackingPolicy", "slot_tracking_action"]

SLOT_TRACKING_FIELDS = (
    "cos_psi",
    "sin_psi",
    "slot_x",
    "slot_y",
    "barycenter_error_x",
    "barycenter_error_y",
    "barycenter_rate_x",
    "barycenter_rate_y",
)
"""The observation fields :func:`slot_tracking_action` reads, in the order it unpacks them."""


def slot_tracking_action(observations: np.ndarray, layout: Layout, velocity_scale: float, action_frame: str) -> np.ndarray:
    """Velocity actions of the slot-tracking rule, float32 in [-1, 1], (..., 2).

    Args:
        observations: per-vessel observations, (..., D), in the order of ``layout``.
        layout: the env's observation layout (``env.observation_layout``).
        velocity_scale: m/s per unit of velocity action (``EnvConfig.velocity_scale``).
        action_frame: "ned" or "heading" (``EnvConfig.action_frame``).
    """
    obs = np.asarray(observations, dtype=float)
    c, s, slot_x, slot_y, error_x, error_y, rate_x, rate_y = (obs[..., layout.index(name)] for name in SLOT_TRACKING_FIELDS)
    x, y = slot_x + error_x + rate_x, slot_y + error_y + rate_y
    if action_frame == "ned":
        x, y = ned_velocity(c, s, x, y)
    return velocity_to_action(np.stack([x, y], axis=-1), velocity_scale)


class SlotTrackingPolicy(Policy):
    """The slot-tracking rule of :func:`slot_tracking_action` as a policy (see the module docstring).

    Not privileged: it reads only each vessel's observation. Needs the velocity action
    mode, in either action frame.
    """

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        if self.env.action_mode != "velocity":
            raise ValueError(
                f"SlotTrackingPolicy needs action_mode 'velocity', the env has {self.env.action_mode!r}: "
                "its action is the velocity command itself"
            )

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = self._check_observations(observations)
        settings = self.env.config.env
        actions = slot_tracking_action(
            np.stack([observations[a] for a in agents]),
            self.env.observation_layout,
            settings.velocity_scale,
            settings.action_frame,
        )
        return {a: actions[k] for k, a in enumerate(agents)}

    def act_batch(self, env: Any, observations: np.ndarray) -> np.ndarray:
        """The slot-tracking actions (B, n, 2) in every episode of the batched env ``env`` (see :mod:`baselines.base`)."""
        settings = env.config.env
        obs = self._check_batch(env, observations)
        return slot_tracking_action(obs, env.observation_layout, settings.velocity_scale, settings.action_frame)
