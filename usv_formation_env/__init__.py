"""usv-formation: formation control of underactuated surface vessels with NSB guidance.

The simulation core (this package without its ``env`` adapters) depends on numpy and
scipy only.
"""

from .config import ConfigError, FleetConfig
from .scenarios import SCENARIOS, make_config, register_scenario
from .simulation import FleetSimulation, FleetState

__all__ = ["SCENARIOS", "ConfigError", "FleetConfig", "FleetSimulation", "FleetState", "make_config", "register_scenario"]
__version__ = "0.1.0"
