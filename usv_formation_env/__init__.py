"""usv-formation: formation control of underactuated surface vessels with NSB guidance.

The simulation core (this package without its ``env`` adapters) depends on numpy and
scipy only.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from .config import ConfigError, FleetConfig
from .scenarios import SCENARIOS, make_config, register_scenario
from .simulation import FleetSimulation, FleetState

if TYPE_CHECKING:
    from .env.parallel import UsvFormationEnv, WorldSampler

__all__ = [
    "SCENARIOS",
    "ConfigError",
    "FleetConfig",
    "FleetSimulation",
    "FleetState",
    "make_config",
    "parallel_env",
    "register_scenario",
]


def parallel_env(
    scenario: str | None = None,
    action_mode: str | None = None,
    render_mode: str | None = None,
    config: FleetConfig | Mapping[str, Any] | None = None,
    world_sampler: WorldSampler | None = None,
    **overrides: Any,
) -> UsvFormationEnv:
    """The PettingZoo parallel env ``usv_formation_v0``; see :mod:`usv_formation_env.env.parallel`.

    Imports the ``env`` subpackage (gymnasium, pettingzoo) on the first call only, so
    that importing the simulation core never does.
    """
    from .env import parallel_env as _parallel_env

    return _parallel_env(
        scenario=scenario,
        action_mode=action_mode,
        render_mode=render_mode,
        config=config,
        world_sampler=world_sampler,
        **overrides,
    )


__version__ = "0.1.0"
