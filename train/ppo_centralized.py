"""Centralised PPO: one policy sees the whole fleet's joint observation and commands every vessel.

The MAPPO-like end of the spectrum from :mod:`train.ppo`'s parameter sharing: each of the
``--num-envs`` episodes is one slot whose observation is the vector form of
``usv_formation_env/Centralized-v0`` (the n vessels' observations concatenated in agent
order, ``(n * D,)``) and whose action is the n vessels' actions concatenated, ``(2 n,)``.
:class:`FleetSlots` builds these slots from the vessel slots of the training VecEnv (a
test holds them equal to :class:`~usv_formation_env.env.vector.CentralizedVectorEnv`'s
observations, rewards and episode ends), so the shaping, action repeat, normalisation,
evaluation, checkpoints and ``--resume`` of :mod:`train.ppo` serve unchanged.

Agent-steps: one step of a fleet slot is n agent-steps (vessel decisions), and the
budget (``--total-timesteps``), ``--eval-freq``, ``--checkpoint-freq``, the checkpoints'
names, ``evaluations.csv`` and ``throughput.json`` all count agent-steps, as the other
recipes do, so that the same budget means the same experience of the fleet; SB3's own
logs (TensorBoard ``time/total_timesteps``) count fleet steps.

Rewards: the team reward; with the training-only per-vessel terms of
:mod:`train.shaping` (``--vessel-distance``, ``--shaping``) the fleet's reward is the team
reward plus their mean over the vessels (what an average vessel slot of :mod:`train.ppo`
receives).

Defaults: those of the from-scratch recipe (:mod:`train.ppo_scratch`), with 64 fleets,
minibatches of 512 fleet steps and 256x256 networks (the joint observation is n times
wider); the observation fields are all of them (``--policy-fields`` selects per-vessel
fields and does not apply here). ``usv-formation evaluate --policy
ppo_centralized:RUN_DIR`` loads the model (:class:`baselines.centralized.CentralizedPPOPolicy`).

Usage::

    python -m train.ppo_centralized --scenario open_water --eval-scenarios open_water --total-timesteps 2000000
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from train import ppo
from train.ppo import Args, option
from train.ppo_scratch import SCRATCH_DEFAULTS

__all__ = ["CENTRALIZED_DEFAULTS", "CENTRALIZED_RECIPE", "CentralizedArgs", "FleetSlots", "build_model", "main", "parse_args"]


class FleetSlots(VecEnvWrapper):
    """The n vessel slots of each episode as one slot: the joint observation and action of ``Centralized-v0``.

    Slot b sees the observations of vessel slots ``b * n ... b * n + n - 1`` concatenated
    (``(n * D,)``), acts with their actions concatenated (``(2 n,)``, vessel i's at
    ``2 i : 2 i + 2``) and receives the reward of its first vessel slot plus the mean over
    its vessels of their differences to it (exactly the team reward when the vessel slots
    all receive it); its episode ends with theirs, and its info is the first vessel slot's
    with the joint ``terminal_observation``.

    Args:
        venv: a VecEnv of vessel slots (``usv_formation_env.make_vec_env`` or a wrapper of one).
        n_vessels: vessels per episode.
    """

    def __init__(self, venv: VecEnv, n_vessels: int) -> None:
        if n_vessels < 1 or venv.num_envs % n_vessels:
            raise ValueError(f"n_vessels={n_vessels} must divide the {venv.num_envs} vessel slots of the VecEnv")
        self.n_vessels = n = int(n_vessels)
        per_vessel, action = venv.observation_space, venv.action_space
        observation_space = spaces.Box(np.tile(per_vessel.low, n), np.tile(per_vessel.high, n), dtype=np.float32)
        action_space = spaces.Box(np.tile(action.low, n), np.tile(action.high, n), dtype=np.float32)
        super().__init__(venv, observation_space, action_space)
        # VecEnvWrapper sized the per-slot bookkeeping for the vessel slots: one entry per fleet instead
        self.num_envs = venv.num_envs // n
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._seeds = [None] * self.num_envs
        self._options = [{} for _ in range(self.num_envs)]

    def reset(self) -> VecEnvObs:
        return self.venv.reset().reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(np.asarray(actions).reshape(self.venv.num_envs, -1))

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        n = self.n_vessels
        by_fleet = rewards.reshape(self.num_envs, n)
        first = by_fleet[:, 0]
        joint_rewards = first + (by_fleet - first[:, None]).mean(axis=1, dtype=np.float32)
        joint_infos = []
        for b in range(self.num_envs):
            info = dict(infos[b * n])
            if "terminal_observation" in info:
                info["terminal_observation"] = np.concatenate([infos[b * n + i]["terminal_observation"] for i in range(n)])
            joint_infos.append(info)
        return observations.reshape(self.num_envs, -1), joint_rewards, dones[::n].copy(), joint_infos

    # ------------------------------------------------------------ per-slot calls go to each fleet's first vessel slot
    def _vessel_slots(self, indices: VecEnvIndices) -> list[int]:
        return [k * self.n_vessels for k in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self.venv.get_attr(attr_name, self._vessel_slots(indices))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self.venv.set_attr(attr_name, value, self._vessel_slots(indices))

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        return self.venv.env_method(method_name, *method_args, indices=self._vessel_slots(indices), **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return self.venv.env_is_wrapped(wrapper_class, self._vessel_slots(indices))


@dataclass
class CentralizedArgs(Args):
    """Arguments of the centralised PPO recipe: those of :class:`train.ppo.Args` (``python -m train.ppo_centralized --help``)."""

    RUN_NAME: ClassVar[str] = "{scenario}__centralized_{action_mode}__seed{seed}"

    num_envs: int = option(64, "parallel episodes, one slot (the whole fleet) each")
    n_steps: int = option(32, "steps per fleet slot per rollout")
    batch_size: int = option(512, "fleet steps per minibatch")
    policy_fields: tuple[str, ...] = option(("all",), "all: the joint observation has every field of every vessel")
    run_dir: str | None = option(None, "default: runs/{scenario}__centralized_{action_mode}__seed{seed}")


CENTRALIZED_DEFAULTS = {
    name: value for name, value in SCRATCH_DEFAULTS.items() if name not in ("num_envs", "batch_size", "policy_fields")
} | {"net_arch": (256, 256)}
"""The recipe's defaults over :class:`CentralizedArgs`' own: :data:`train.ppo_scratch.SCRATCH_DEFAULTS` and wider networks."""


def parse_args(argv: Sequence[str] | None = None, defaults: Mapping[str, Any] | None = None) -> CentralizedArgs:
    """:func:`train.ppo.parse_args` for :class:`CentralizedArgs` with :data:`CENTRALIZED_DEFAULTS` (then ``defaults``)."""
    merged = CENTRALIZED_DEFAULTS | dict(defaults or {})
    return ppo.parse_args(argv, merged, prog="python -m train.ppo_centralized", args_type=CentralizedArgs)


def build_model(args: CentralizedArgs, venv: Any) -> Any:
    """A new PPO model on the fleet slots (:func:`train.ppo.build_model`); every observation field is shown to it."""
    if tuple(args.policy_fields) != ("all",):
        raise ValueError(
            f"--policy-fields {' '.join(args.policy_fields)} is invalid for the centralised recipe: its observation is the "
            "joint one of every vessel; only all applies"
        )
    return ppo.build_model(args, venv)


CENTRALIZED_RECIPE = ppo.Recipe(algorithm="PPO", build_model=build_model, fleet_slots=FleetSlots)
"""Centralised PPO: one network for the whole fleet, one slot per episode."""


def main(argv: Sequence[str] | None = None, defaults: Mapping[str, Any] | None = None) -> int:
    """Train centralised PPO (see the module docstring)."""
    return ppo.train(parse_args(argv, defaults), CENTRALIZED_RECIPE)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
