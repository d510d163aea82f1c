"""Motor Schema control (Arkin 1989) over NSB's task velocities, as a policy of the ``usv_formation_v0`` env.

The classic behavioural alternative that the NSB papers compare against: every behaviour
("schema") outputs a velocity and the command is their weighted sum,

    v_i = w_b v_b + w_f v_f,i + w_o sum_k v_o,i,k,

instead of NSB's composition by null-space projection (paper eq. 6). The task
velocities are the simulation core's own, from
:mod:`usv_formation_env.guidance.nsb`: ``barycenter_velocity`` (eq. 9),
``formation_velocity`` (eq. 12) and the avoidance velocities v_o = lambda_o (d - |p -
p_o|) r_hat (eq. 13) of the tasks that ``select_obstacle_tasks`` finds active (every
obstacle and other vessel closer than the safe distance d; with no limit on their number,
since a sum needs no priority order). Gains, the safe distance and the activation rule
are the env's ``config.guidance``; only the composition differs, so that comparing the
two isolates what NSB's priorities buy.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from usv_formation_env.actions import velocity_to_action
from usv_formation_env.guidance.nsb import barycenter_velocity, formation_velocity, select_obstacle_tasks

from .base import Policy

__all__ = ["MotorSchemaPolicy", "MotorSchemaWeights"]


@dataclass(frozen=True, kw_only=True)
class MotorSchemaWeights:
    """Weights of the summed schemas (dimensionless, >= 0).

    Attributes:
        barycenter: weight of the barycenter velocity v_b (move to the goal).
        formation: weight of the formation velocity v_f (keep the slots).
        obstacle: weight of each active avoidance velocity v_o (avoid obstacles and
            other vessels).

    Defaults: 1, 1 and 3. With unit weights the sum is v_b + v_f + sum v_o, NSB's own
    command whenever no avoidance task is active; the obstacle weight was chosen by a
    sweep over 1, 2, 3, 5 on ``paper2006`` seeds 0-4 (not the README's evaluation seeds)
    as the one with the highest mean return and the fewest collisions (README, Motor
    Schema baseline).
    """

    barycenter: float = 1.0
    formation: float = 1.0
    obstacle: float = 3.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0.0:
                raise ValueError(f"MotorSchemaWeights.{f.name}={value!r} is invalid: must be a finite number >= 0")


def _as_weights(weights: MotorSchemaWeights | Mapping[str, float] | None) -> MotorSchemaWeights:
    if weights is None:
        return MotorSchemaWeights()
    if isinstance(weights, MotorSchemaWeights):
        return weights
    if not isinstance(weights, Mapping):
        raise TypeError(f"weights={weights!r} must be a MotorSchemaWeights, a mapping or None")
    names = [f.name for f in dataclasses.fields(MotorSchemaWeights)]
    unknown = sorted(set(weights) - set(names), key=str)
    if unknown:
        raise ValueError(f"unknown motor schema weight(s) {unknown}; known: {names}")
    return MotorSchemaWeights(**weights)


class MotorSchemaPolicy(Policy):
    """Weighted sum of NSB's task velocities (Arkin's motor schemas), privileged like NSBPolicy.

    It reads the simulation state through the env's documented accessors
    (``env.fleet_state``, ``env.simulation``) and acts in the "velocity" action mode,
    encoding its command with :func:`usv_formation_env.actions.velocity_to_action`
    exactly as :class:`~baselines.NSBPolicy` does.

    Args:
        env: a ``usv_formation_v0`` env in the "velocity" action mode, or a wrapper of one.
        weights: :class:`MotorSchemaWeights` or a mapping of some of its fields
            (``{"obstacle": 5.0}``); default ``MotorSchemaWeights()``.

    Attributes:
        weights: the weights in use.
        saturated_steps: calls in which some command exceeded the velocity action's range
            and was shrunk along its direction.
    """

    def __init__(self, env: Any, weights: MotorSchemaWeights | Mapping[str, float] | None = None) -> None:
        super().__init__(env)
        if self.env.action_mode != "velocity":
            raise ValueError(
                f"MotorSchemaPolicy needs action_mode 'velocity', the env has {self.env.action_mode!r}: "
                "it commands velocities through the maneuvering controller"
            )
        self.weights = _as_weights(weights)
        self.saturated_steps = 0

    def velocity(self) -> np.ndarray:
        """The motor schema command of the current state, NED, m/s, (n, 2)."""
        return self.velocities(self.env)[0]

    def velocities(self, env: Any) -> np.ndarray:
        """The motor schema commands of every episode of ``env`` (this policy's env or a batched one), NED, m/s, (B, n, 2)."""
        state, sim = env.fleet_state, env.simulation
        guidance = env.config.guidance
        w = self.weights
        positions = state.positions
        sigma_bd, sigma_dot_bd = sim.barycenter_reference(state.time)
        v_b = barycenter_velocity(guidance, positions, sigma_bd, sigma_dot_bd)  # (B, 2)
        v_f = formation_velocity(guidance, positions, state.offsets)  # (B, n, 2)
        nominal = w.barycenter * v_b[:, None, :] + w.formation * v_f
        # Every active schema counts: lift the cap on the number of avoidance tasks.
        every_task = dataclasses.replace(guidance, max_obstacle_tasks=sim.world.obstacles.num_obstacles + env.config.n_vessels)
        tasks = select_obstacle_tasks(every_task, positions, sim.world.obstacles, nominal)
        gain = np.where(tasks.active, guidance.lambda_o * (guidance.safe_distance - tasks.distance), 0.0)  # eq. (13)
        v_o = np.einsum("bnk,bnkc->bnc", gain, tasks.r_hat)
        return nominal + w.obstacle * v_o

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = self._check_observations(observations)
        env = self.env
        index = {a: i for i, a in enumerate(env.possible_agents)}
        velocity = self.velocity()
        scale = env.config.env.velocity_scale
        if np.any(np.abs(velocity) > scale):
            self.saturated_steps += 1
        action = velocity_to_action(velocity, scale)
        return {a: action[index[a]] for a in agents}

    def act_batch(self, env: Any, observations: np.ndarray) -> np.ndarray:
        """The motor schema actions (B, n, 2) in every episode of the batched env ``env`` (see :mod:`baselines.base`).

        ``saturated_steps`` counts the episode-steps with a saturated command.
        """
        self._check_batch(env, observations)
        velocity = self.velocities(env)
        scale = env.config.env.velocity_scale
        self.saturated_steps += int(np.count_nonzero(np.abs(velocity).max(axis=(1, 2)) > scale))
        return velocity_to_action(velocity, scale)
