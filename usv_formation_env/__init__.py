"""usv-formation: formation control of underactuated surface vessels with NSB guidance.

The simulation core (this package without its ``env`` adapters) depends on numpy and
scipy only.

Every env constructor, :func:`parallel_env`, :func:`batched_env`, :func:`make_vec_env`
and the Gymnasium id ``usv_formation_env/Centralized-v0``, takes the same scenario
arguments with the same default (``scenario=None``: ``"paper2006"``), and a config from
:func:`make_config` carries its scenario's world sampler, so a procedural scenario
draws the same worlds whether the env is built from its name or from its config.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from .batched import BatchedFleetEnv, batched_env
from .config import ConfigError, FleetConfig
from .scenarios import SCENARIOS, make_config, register_scenario
from .simulation import FleetSimulation, FleetState

if TYPE_CHECKING:
    from .env.parallel import UsvFormationEnv
    from .env.sb3 import VesselSlotVecEnv
    from .world import WorldSampler

__all__ = [
    "SCENARIOS",
    "BatchedFleetEnv",
    "ConfigError",
    "FleetConfig",
    "FleetSimulation",
    "FleetState",
    "batched_env",
    "make_config",
    "make_vec_env",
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


def make_vec_env(
    scenario: str | None = None,
    num_envs: int = 1,
    action_mode: str | None = None,
    seed: int | None = None,
    **kwargs: Any,
) -> VesselSlotVecEnv:
    """The stable-baselines3 ``VecEnv`` of ``num_envs`` batched episodes, one slot per (episode, vessel).

    See :mod:`usv_formation_env.env.sb3`; needs stable-baselines3 (``pip install -e ".[train]"``).
    Other keyword arguments are those of :func:`batched_env`.
    """
    try:
        from .env.sb3 import make_vec_env as _make_vec_env
    except ImportError as exc:
        if exc.name not in ("stable_baselines3", "torch"):
            raise
        raise ImportError('make_vec_env needs stable-baselines3: pip install -c constraints.txt -e ".[train]"') from exc

    return _make_vec_env(scenario=scenario, num_envs=num_envs, action_mode=action_mode, seed=seed, **kwargs)


__version__ = "0.1.0"
