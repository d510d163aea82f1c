"""A training-only, per-vessel, potential-based shaping of the team reward (Ng, Harada & Russell 1999).

Every vessel of an episode receives the same team reward (:mod:`usv_formation_env.reward`),
so a vessel's own contribution to it is hidden among the others' (the credit-assignment
problem of a shared reward). :class:`SlotProgressShaping` adds to slot k's reward the
potential difference

    F_k = gamma * Phi(o_k') - Phi(o_k),   Phi(o) = -weight * |slot + barycenter_error|,

where ``slot + barycenter_error`` (m) is the vector from the vessel to its own target
(its slot around the desired barycenter), read from the heading-frame observation. A
potential-based term leaves the optimal policies of the discounted problem unchanged;
it only tells each vessel, every step, whether it came nearer to its target. It is for
training only: the monitor below it records the team return, and every evaluation
scores the team reward alone.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from usv_formation_env.observation import Layout

__all__ = ["TARGET_FIELDS", "SlotProgressShaping", "target_distance"]

TARGET_FIELDS = ("slot_x", "slot_y", "barycenter_error_x", "barycenter_error_y")
"""The observation fields of a vessel's target vector, in the order :func:`target_distance` reads them."""


def target_distance(observations: np.ndarray, layout: Layout) -> np.ndarray:
    """|slot + barycenter_error|, m, (...), of observations (..., D) in the order of ``layout``."""
    slot_x, slot_y, error_x, error_y = (observations[..., layout.index(name)].astype(float) for name in TARGET_FIELDS)
    return np.hypot(slot_x + error_x, slot_y + error_y)


class SlotProgressShaping(VecEnvWrapper):
    """Adds ``gamma * Phi(o') - Phi(o)`` to each slot's reward (see the module docstring).

    Args:
        venv: the vessel-slot VecEnv (raw observations, before any normalisation).
        layout: its observation layout (``venv.batch.observation_layout``).
        weight: reward per metre of distance to the target, 1/m (0 adds nothing).
        gamma: the learner's discount.
    """

    def __init__(self, venv: VecEnv, layout: Layout, weight: float, gamma: float) -> None:
        super().__init__(venv)
        if not weight >= 0.0:
            raise ValueError(f"shaping weight={weight!r} is invalid: must be >= 0 (reward per metre to the slot)")
        self.layout, self.weight, self.gamma = layout, float(weight), float(gamma)
        self._potential = np.zeros(self.num_envs)

    def _phi(self, observations: np.ndarray) -> np.ndarray:
        return -self.weight * target_distance(observations, self.layout)

    def reset(self) -> VecEnvObs:
        observations = self.venv.reset()
        self._potential = self._phi(observations)
        return observations

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        after = self._phi(observations)
        for k in np.flatnonzero(dones):
            after[k] = self._phi(infos[k]["terminal_observation"])
        shaped = rewards + (self.gamma * after - self._potential).astype(np.float32)
        self._potential = self._phi(observations)
        return observations, shaped, dones, infos
