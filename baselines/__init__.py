"""Baseline policies for the ``usv_formation_v0`` environments.

A policy is an object built from an env and called as ``policy(observations) -> {agent: action}``
with the observation dict of the last ``reset`` or ``step``; every action lies in the
env's action space.

- :class:`NSBPolicy`: the paper's Null-Space-based Behavioral guidance (privileged: it
  reads the simulation state through ``env.fleet_state``).
- :class:`RandomPolicy`: uniform random actions from its own seeded generator.
"""

from .base import Policy, unwrap_env
from .nsb import NSBPolicy
from .random_policy import RandomPolicy

__all__ = ["NSBPolicy", "Policy", "RandomPolicy", "unwrap_env"]
