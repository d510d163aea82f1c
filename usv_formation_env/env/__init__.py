"""RL environment adapters of the simulation core (need the ``env`` extra: gymnasium, pettingzoo).

- :func:`parallel_env`: the PettingZoo parallel env ``usv_formation_v0``; its module
  :mod:`usv_formation_env.env.parallel` documents spaces, reward, termination and
  arguments.
- :func:`aec_env`: the same env through PettingZoo's ``parallel_to_aec``.
- :class:`CentralizedEnv`: a single-agent Gymnasium env with the joint observation and
  the joint action, registered as ``usv_formation_env/Centralized-v0`` when this
  package is imported; ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``
  gives :class:`~usv_formation_env.env.vector.CentralizedVectorEnv`, B fleets in one batch.
- :func:`make_vec_env`: the stable-baselines3 ``VecEnv`` with one slot per (episode,
  vessel) (:mod:`usv_formation_env.env.sb3`, needs stable-baselines3).
"""

from __future__ import annotations

try:
    import gymnasium
    import pettingzoo  # noqa: F401
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError('the RL environments need gymnasium and pettingzoo: pip install "usv-formation[env]"') from exc

from .centralized import CENTRALIZED_ENV_ID, CentralizedEnv
from .parallel import ENV_NAME, UsvFormationEnv, parallel_env, resolve_config

__all__ = [
    "CENTRALIZED_ENV_ID",
    "ENV_NAME",
    "CentralizedEnv",
    "UsvFormationEnv",
    "aec_env",
    "make_vec_env",
    "parallel_env",
    "resolve_config",
]


def aec_env(**kwargs):
    """``pettingzoo.utils.parallel_to_aec(parallel_env(**kwargs))``: the env with the AEC API."""
    from pettingzoo.utils import parallel_to_aec

    return parallel_to_aec(parallel_env(**kwargs))


def make_vec_env(*args, **kwargs):
    """The stable-baselines3 ``VecEnv`` of the batched env (needs stable-baselines3); see :mod:`usv_formation_env.env.sb3`."""
    from .sb3 import make_vec_env as _make_vec_env

    return _make_vec_env(*args, **kwargs)


if CENTRALIZED_ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=CENTRALIZED_ENV_ID,
        entry_point="usv_formation_env.env.centralized:CentralizedEnv",
        vector_entry_point="usv_formation_env.env.vector:CentralizedVectorEnv",
    )
