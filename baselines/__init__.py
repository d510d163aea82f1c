"""Baseline policies for the ``usv_formation_v0`` environments.

A policy is an object built from an env and called as ``policy(observations) -> {agent: action}``
with the observation dict of the last ``reset`` or ``step``; every action lies in the
env's action space.

- :class:`NSBPolicy`: the paper's Null-Space-based Behavioral guidance (privileged: it
  reads the simulation state through ``env.fleet_state``).
- :class:`RandomPolicy`: uniform random actions from its own seeded generator.
- :class:`MotorSchemaPolicy`: Arkin's motor schemas, NSB's task velocities summed with
  weights instead of composed by null-space projection (privileged, like NSB).
"""

from .base import Policy, unwrap_env
from .motor_schema import MotorSchemaPolicy, MotorSchemaWeights
from .nsb import NSBPolicy
from .random_policy import RandomPolicy

__all__ = ["MotorSchemaPolicy", "MotorSchemaWeights", "NSBPolicy", "Policy", "RandomPolicy", "unwrap_env"]
