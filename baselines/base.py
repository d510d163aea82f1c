"""What every baseline policy shares: resolving the env and checking the observations it is given.

Batch act
---------
Beside ``policy(observations) -> {agent: action}`` in its PettingZoo env, a policy may act
for B episodes at once: ``policy.act_batch(env, observations) -> actions``, with ``env`` a
batched env (:class:`~usv_formation_env.batched.BatchedFleetEnv`, the core the PettingZoo
env is the batch of one of) built from the policy's own env's config, observations
(B, n, D) float32 of its last reset or step and actions (B, n, 2) float32 in [-1, 1].
Episode b's actions are those the policy would give in the PettingZoo env in episode b's
state, so that ``usv-formation evaluate --batched`` scores what the one-at-a-time path
scores (:mod:`usv_formation_env.evaluation`). A stochastic policy may also have
``reset_batch(seeds)``, called with the B episode seeds before the batch starts, the
batch's ``reset(seed)``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["Policy", "unwrap_env"]


def unwrap_env(env: Any) -> Any:
    """The :class:`~usv_formation_env.env.parallel.UsvFormationEnv` of ``env``.

    Accepts the parallel env itself, PettingZoo wrappers of it (e.g. ``parallel_to_aec``)
    and the centralised Gymnasium env (through its ``parallel_env``).
    """
    from usv_formation_env.env.parallel import UsvFormationEnv

    candidate = env
    for _ in range(8):  # follow .unwrapped / .parallel_env links through wrappers
        if isinstance(candidate, UsvFormationEnv):
            return candidate
        inner = getattr(candidate, "unwrapped", candidate)
        if inner is candidate:
            inner = getattr(candidate, "parallel_env", candidate)
        if inner is candidate:
            break
        candidate = inner
    raise TypeError(
        f"expected a usv_formation_v0 env (from usv_formation_env.parallel_env) or a wrapper of one, got {type(env).__name__}"
    )


class Policy:
    """Base of the baselines: holds the env and checks the observation dicts it is called with.

    Args:
        env: a ``usv_formation_v0`` env or a wrapper of one (see :func:`unwrap_env`).
    """

    def __init__(self, env: Any) -> None:
        self.env = unwrap_env(env)

    def _check_observations(self, observations: Any) -> list[str]:
        """The agents to act for, in env order; rejects anything but the live agents' observation dict."""
        env = self.env
        if not env.agents:
            raise RuntimeError("the env has no live agents: call env.reset() before asking the policy for actions")
        if not isinstance(observations, Mapping):
            raise TypeError(
                f"observations must be the dict agent -> observation returned by the env, got {type(observations).__name__}"
            )
        unknown = sorted((a for a in observations if a not in env.possible_agents), key=str)
        if unknown:
            raise ValueError(f"observations for unknown agent(s) {unknown}; agents are {env.possible_agents}")
        missing = [a for a in env.agents if a not in observations]
        if missing:
            raise ValueError(f"observations lack live agent(s) {missing}: pass the dict returned by the last reset() or step()")
        return [a for a in env.agents if a in observations]

    def _check_batch(self, env: Any, observations: Any) -> np.ndarray:
        """``observations`` of the batched env ``env`` as an array (B, n, D); rejects another shape or action mode."""
        if env.action_mode != self.env.action_mode:
            raise ValueError(
                f"the batched env is in action mode {env.action_mode!r}, the policy acts in {self.env.action_mode!r}: "
                "build the batched env from the policy's env's config (policy.env.config)"
            )
        obs = np.asarray(observations)
        expected = (env.num_envs, env.n_vessels, env.obs_dim)
        if obs.shape != expected:
            raise ValueError(
                f"observations must be the batched env's array (num_envs, n_vessels, obs_dim) = {expected}, got shape {obs.shape}"
            )
        return obs

    def __call__(self, observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        raise NotImplementedError
