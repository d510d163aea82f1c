"""A model trained on the whole fleet's joint observation (``train/ppo_centralized.py``) as a PettingZoo policy.

The model acts as one agent of ``usv_formation_env/Centralized-v0``: it sees the vessels'
observations concatenated in agent order and returns their actions concatenated, two
per vessel. :class:`CentralizedPPOPolicy` builds that joint observation from the
PettingZoo env's observation dict the way :class:`~usv_formation_env.env.CentralizedEnv`
does (``possible_agents`` order) and splits the joint action back, so the same model
gives the same episode in either env.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .ppo import ModelPolicy, SavedModel, SavedPPO

__all__ = ["CentralizedPPOPolicy"]


class CentralizedPPOPolicy(ModelPolicy):
    """A centralised PPO model as a policy: ``policy(observations) -> {agent: action}`` for the whole fleet.

    Args:
        env: a ``usv_formation_v0`` env or a wrapper of one, in the model's action mode.
        path: a run directory of ``train/ppo_centralized.py`` or a model zip, or a loaded :class:`SavedPPO`.
    """

    SAVED: ClassVar[type[SavedModel]] = SavedPPO

    def __init__(self, env: Any, path: str | Path | SavedModel) -> None:
        super().__init__(env, path)
        agents = self.env.possible_agents
        per_vessel = self.env.observation_space(agents[0]).shape[0]
        if self.saved.obs_dim != len(agents) * per_vessel:
            raise ValueError(
                f"the model at {self.saved.model_path} sees {self.saved.obs_dim} observation fields, the joint observation "
                f"of this env has {len(agents)} vessels x {per_vessel} = {len(agents) * per_vessel}: load a model of "
                "train/ppo_centralized.py trained on a fleet of this size (a per-vessel model is ppo:PATH)"
            )

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        live = self._check_observations(observations)
        agents = self.env.possible_agents
        if live != list(agents):
            raise ValueError(f"a centralised policy acts for the whole fleet {agents}; live agents: {live}")
        joint = self.saved.act(np.concatenate([observations[a] for a in agents]))
        return {a: joint[2 * k : 2 * k + 2] for k, a in enumerate(agents)}

    def act_batch(self, env: Any, observations: np.ndarray) -> np.ndarray:
        """The fleet's actions (B, n, 2) in every episode of the batched env ``env`` (see :mod:`baselines.base`).

        Episode b's joint observation is its row (n, D) flattened in vessel order, the
        ``possible_agents`` order of :meth:`__call__`, one forward pass per episode as there
        (see :meth:`baselines.ppo.ModelPolicy.act_batch` for why); ValueError once a vessel
        is lost, as there.
        """
        obs = self._check_batch(env, observations)
        lost = ~env.alive()
        if lost.any():
            raise ValueError(
                f"a centralised policy acts for the whole fleet; lost vessels (episode, vessel): {np.argwhere(lost).tolist()}"
            )
        return np.stack([self.saved.act(row.reshape(-1)).reshape(-1, 2) for row in obs])
