"""stable-baselines3 ``VecEnv`` of the batched env: one slot per (episode, vessel), for parameter sharing.

:func:`make_vec_env` runs B episodes of n vessels in one
:class:`~usv_formation_env.batched.BatchedFleetEnv` and shows them to SB3 as
``B * n`` slots: slot ``b * n + i`` is vessel i of episode b, with vessel i's
observation ``Box(float32, (D,))``, its action ``Box(-1, 1, (2,), float32)`` and the
team reward of episode b. One policy then drives every vessel (the standard
multi-agent route for SB3, as SuperSuit's ``pettingzoo_env_to_vec_env_v1`` +
``concat_vec_envs_v1`` builds from the PettingZoo env, slot for slot).

Episodes restart in the step that ends them; the ``infos`` of the n slots of a finished
episode then hold ``"terminal_observation"`` (the vessel's last observation),
``"TimeLimit.truncated"``, ``"episode_seed"``, ``"reward_terms"``, ``"cost"`` and
``"metrics"`` (the PettingZoo env's, of the last step); other slots' infos are empty
(the per-step metrics of every episode are in ``venv.batch_infos``, arrays over
episodes). The slots stay fixed under faults: the slot of a lost vessel (see
:mod:`usv_formation_env.faults`) keeps stepping until its episode ends, with a zero
observation, a reward of 0 and its action ignored, and its infos hold ``"dead": True``
(a trainer may drop those transitions); the team reward of the others scores the
survivors. ``seed(s)`` (or ``make_vec_env(seed=s)``) starts episode b from seed
``s + b`` at the next reset, as ``parallel_env().reset(seed=s + b)`` does.

Rendering is not supported (``render_mode`` None): render a PettingZoo env instead.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from ..batched import BatchedFleetEnv, batched_env
from ..config import FleetConfig
from ..reward import REWARD_TERMS
from ..world import WorldSampler

__all__ = ["VesselSlotVecEnv", "make_vec_env"]


def make_vec_env(
    scenario: str | None = None,
    num_envs: int = 1,
    action_mode: str | None = None,
    seed: int | None = None,
    config: FleetConfig | Mapping[str, Any] | None = None,
    world_sampler: WorldSampler | None = None,
    exclude_seeds: Iterable[int] | None = None,
    **overrides: Any,
) -> VesselSlotVecEnv:
    """SB3 ``VecEnv`` of ``num_envs`` episodes, ``num_envs * n_vessels`` slots (see the module docstring).

    Arguments and defaults as :func:`usv_formation_env.batched_env` (scenario None:
    ``paper2006``; a config carries its world sampler); ``seed`` seeds the first reset.
    """
    batch = batched_env(
        scenario=scenario,
        num_envs=num_envs,
        action_mode=action_mode,
        config=config,
        world_sampler=world_sampler,
        exclude_seeds=exclude_seeds,
        autoreset=True,
        **overrides,
    )
    venv = VesselSlotVecEnv(batch)
    if seed is not None:
        venv.seed(seed)
    return venv


class VesselSlotVecEnv(VecEnv):
    """The (episode, vessel) slots of a :class:`BatchedFleetEnv` with automatic reset.

    Attributes:
        batch: the batched env (shared by every slot).
        batch_infos: the batched env's infos of the last step (dict of arrays over episodes).
    """

    render_mode = None

    def __init__(self, batch: BatchedFleetEnv) -> None:
        if not batch.autoreset:
            raise ValueError("VesselSlotVecEnv needs a BatchedFleetEnv with autoreset=True (SB3 expects automatic resets)")
        self.batch = batch
        self.n_vessels = batch.n_vessels
        layout = batch.observation_layout
        observation_space = spaces.Box(layout.low.astype(np.float32), layout.high.astype(np.float32), dtype=np.float32)
        action_space = spaces.Box(-1.0, 1.0, shape=(batch.action_dim,), dtype=np.float32)
        super().__init__(batch.num_envs * batch.n_vessels, observation_space, action_space)
        self._actions: np.ndarray | None = None
        self.batch_infos: dict[str, Any] = {}

    # ------------------------------------------------------------ seeding and reset
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next reset: episode b (slots b * n ... b * n + n - 1) starts from ``seed + b``."""
        if seed is None:
            seed = int(np.random.default_rng().integers(2**31 - 1 - self.batch.num_envs))
        self._seeds = [int(seed) + b for b in range(self.batch.num_envs) for _ in range(self.n_vessels)]
        return self._seeds

    def reset(self) -> VecEnvObs:
        n = self.n_vessels
        seeds = [self._seeds[b * n] for b in range(self.batch.num_envs)]
        obs = self.batch.reset(seed=None if all(s is None for s in seeds) else seeds)
        self._reset_seeds()
        self._reset_options()
        self.batch_infos = self.batch.reset_infos
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs.reshape(self.num_envs, -1)

    # ------------------------------------------------------------ step
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(actions)")
        batch, n = self.batch, self.n_vessels
        try:
            actions = np.asarray(self._actions).reshape(batch.num_envs, n, batch.action_dim)
        except ValueError:
            raise ValueError(
                f"actions have shape {np.shape(self._actions)}: expected (num_envs * n_vessels, 2) = ({self.num_envs}, 2)"
            ) from None
        self._actions = None
        obs, rewards, terminated, truncated, infos = batch.step(actions)
        self.batch_infos = infos
        done = terminated | truncated
        dead = infos["dead"].reshape(-1) if "dead" in infos else np.zeros(self.num_envs, dtype=bool)
        slot_infos: list[dict[str, Any]] = [{"dead": True} if gone else {} for gone in dead]
        if done.any():
            final = infos["final_observation"]
            for b in np.flatnonzero(done):
                terms = {name: float(infos["reward_terms"][name][b]) for name in REWARD_TERMS}
                metrics = {name: value[b].item() for name, value in infos["metrics"].items()}
                for i in range(n):
                    slot_infos[b * n + i] |= {
                        "terminal_observation": final[b, i],
                        "TimeLimit.truncated": bool(truncated[b] and not terminated[b]),
                        "episode_seed": int(infos["episode_seed"][b]),
                        "reward_terms": dict(terms),
                        "cost": float(infos["cost"][b]),
                        "metrics": dict(metrics),
                    }
        return (
            obs.reshape(self.num_envs, -1),
            np.where(dead, np.float32(0.0), np.repeat(rewards.astype(np.float32), n)),
            np.repeat(done, n),
            slot_infos,
        )

    # ------------------------------------------------------------ VecEnv plumbing (one shared batched env)
    def close(self) -> None:
        pass

    def _count(self, indices: VecEnvIndices) -> int:
        return len(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of the shared batched env (``render_mode``: None), once per slot."""
        value = None if attr_name == "render_mode" else getattr(self.batch, attr_name)
        return [value] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Sets the attribute of the shared batched env (every slot sees it)."""
        setattr(self.batch, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        """Calls the shared batched env's method once; its result is repeated per slot."""
        result = getattr(self.batch, method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * self._count(indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.batch.num_envs} episodes x {self.n_vessels} vessels = {self.num_envs} slots>"
