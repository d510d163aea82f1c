"""Centralised single-agent Gymnasium env ``usv_formation_env/Centralized-v0``.

One agent controls the whole fleet of :mod:`usv_formation_env.env.parallel`, for
single-agent libraries:

- observation: the n per-vessel observations concatenated in agent order,
  ``Box(float32, (n * D,))``; vessel i's block is ``obs[i * D:(i + 1) * D]``, laid out as
  in the parallel env's table;
- action: the n per-vessel actions concatenated, ``Box(-1, 1, (2 n,), float32)``, in
  the parallel env's action mode; rejected (not clipped) when outside the box, like
  there;
- reward: the team reward; terminated / truncated: those of the fleet; info: the
  ``reward_terms``, ``cost`` and ``metrics`` of the parallel env.

Under a vessel loss (:mod:`usv_formation_env.faults`) the blocks stay fixed: a lost
vessel's observation block is zero and its action block is ignored; the episode ends
when the fleet's does.

Arguments and defaults are those of :func:`usv_formation_env.env.parallel_env` (scenario
``paper2006``; ``config=make_config(name)`` of a procedural scenario draws the worlds
``scenario=name`` draws)::

    import gymnasium, usv_formation_env.env
    env = gymnasium.make("usv_formation_env/Centralized-v0", scenario="paper2006", action_mode="residual")
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from .parallel import RENDER_MODES, parallel_env

__all__ = ["CENTRALIZED_ENV_ID", "CentralizedEnv"]

CENTRALIZED_ENV_ID = "usv_formation_env/Centralized-v0"


class CentralizedEnv(gymnasium.Env):
    """The fleet as one agent (see the module docstring). The wrapped parallel env is ``parallel_env``."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        self.parallel_env = parallel_env(render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": self.parallel_env.metadata["render_fps"]}
        agents = self.parallel_env.possible_agents
        self.agent_order = agents
        obs_spaces = [self.parallel_env.observation_space(a) for a in agents]
        self.observation_space = spaces.Box(
            np.concatenate([s.low for s in obs_spaces]), np.concatenate([s.high for s in obs_spaces]), dtype=np.float32
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2 * len(agents),), dtype=np.float32)
        self._lost_block = np.zeros(obs_spaces[0].shape, dtype=np.float32)

    def _join(self, observations: dict[str, np.ndarray]) -> np.ndarray:
        """The blocks in agent order; a lost vessel's (no longer an agent) is zero."""
        return np.concatenate([observations[a] if a in observations else self._lost_block for a in self.agent_order])

    def split_action(self, action: Any) -> dict[str, Any]:
        """The per-agent actions of a joint action (checks the joint shape only)."""
        arr = np.asarray(action)
        if arr.shape != self.action_space.shape:
            raise ValueError(
                f"joint action has shape {arr.shape}: expected {self.action_space.shape}, "
                f"the {len(self.agent_order)} vessels' [a0, a1] concatenated in agent order"
            )
        live = set(self.parallel_env.agents) if self.parallel_env.agents else set(self.agent_order)
        return {a: arr[2 * i : 2 * i + 2] for i, a in enumerate(self.agent_order) if a in live}

    def join_actions(self, actions: dict[str, Any]) -> np.ndarray:
        """The joint action of per-agent actions (e.g. of a baseline policy), float32 (2 n,)."""
        return np.concatenate([np.asarray(actions[a], dtype=np.float32) for a in self.agent_order])

    @staticmethod
    def _info(infos: dict[str, dict[str, Any]]) -> dict[str, Any]:
        first = next(iter(infos.values()))
        return {key: (dict(value) if isinstance(value, dict) else value) for key, value in first.items()}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        observations, infos = self.parallel_env.reset(seed=seed, options=options)
        return self._join(observations), self._info(infos)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        observations, rewards, terminations, truncations, infos = self.parallel_env.step(self.split_action(action))
        over = not self.parallel_env.agents  # the fleet's episode ended (a lost vessel's agent ends alone)
        terminated = over and all(terminations.values())
        truncated = over and any(truncations.values())
        return self._join(observations), next(iter(rewards.values())), terminated, truncated, self._info(infos)

    def render(self) -> np.ndarray | None:
        return self.parallel_env.render()

    def close(self) -> None:
        self.parallel_env.close()
