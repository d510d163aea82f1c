"""RL environment adapters of the simulation core (need the ``env`` extra: gymnasium, pettingzoo).

- :func:`parallel_env`: the PettingZoo parallel env ``usv_formation_v0``; its module
  :mod:`usv_formation_env.env.parallel` documents spaces, reward, termination and
  arguments.
- :func:`aec_env`: the same env through PettingZoo's ``parallel_to_aec``.
- :class:`CentralizedEnv`: a single-agent Gymnasium env with the joint observation and
  the joint action, registered as ``usv_formation_env/Centralized-v0`` when this
  package is imported.
"""

from __future__ import annotations

try:
    import gymnasium
    import pettingzoo  # noqa: F401
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError('the RL environments need gymnasium and pettingzoo: pip install "usv-formation[env]"') from exc

from .centralized import CENTRALIZED_ENV_ID, CentralizedEnv
from .parallel import ENV_NAME, UsvFormationEnv, parallel_env, resolve_config

__all__ = ["CENTRALIZED_ENV_ID", "ENV_NAME", "CentralizedEnv", "UsvFormationEnv", "aec_env", "parallel_env", "resolve_config"]


def aec_env(**kwargs):
    """``pettingzoo.utils.parallel_to_aec(parallel_env(**kwargs))``: the env with the AEC API."""
    from pettingzoo.utils import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))


if CENTRALIZED_ENV_ID not in gymnasium.registry:
    gymnasium.register(id=CENTRALIZED_ENV_ID, entry_point="usv_formation_env.env.centralized:CentralizedEnv")
