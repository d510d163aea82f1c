"""SAC with parameter sharing on the batched ``usv_formation_v0`` env (stable-baselines3).

The off-policy counterpart of :mod:`train.ppo`, on the same machinery (arguments, run
directory, periodic held-out evaluation with NSB's line, checkpoints, ``--resume``,
``throughput.json``): one network drives every vessel, each (episode, vessel) pair is one
slot of ``usv_formation_env.make_vec_env``, and every slot's transitions go into one
replay buffer; SB3 counts timesteps in agent-steps (decisions, with ``--action-repeat``).

Defaults are those of the ladder's from-scratch recipe (:mod:`train.ppo_scratch`) where
the two algorithms share a setting: the velocity action in the heading frame
(``--set env.action_frame=heading``), decisions held for 5 guidance steps
(``--action-repeat 5``, ``--gamma 0.97`` per decision), the training-only per-vessel
distance and progress terms (``--vessel-distance 0.1 --shaping 1``), observations
normalised by VecNormalize (rewards only with ``--norm-reward``: the replay buffer keeps
the raw rewards, which SB3 then rescales by the statistics of the moment they are
sampled). SAC's own settings (buffer, batch, update ratio, warm-up, entropy) are reasoned
from the 512 slots, not yet measured (docs/learners.md says why and gives the measurement).

Action modes:

- ``velocity``: SAC from scratch; the first ``--learning-starts`` agent-steps act
  uniformly at random (SB3's warm-up), drawn from the seeded action space.
- ``residual``: SAC over NSB. The actor's mean layer starts at zero, so the squashed
  Gaussian's mean is ``tanh(0) = 0`` and the deterministic initial policy *is* NSB, bit
  for bit; its log-std layer starts with zero weights and the bias ``--log-std-init``
  (-1.5: a spread of 0.22 before squashing, 0.45 m/s at the ladder's residual scale of
  2 m/s... of the scenario's ``residual_scale``), the same for every observation. There
  is no warm-up (``--learning-starts 0``): SB3's uniform warm-up actions would be
  full-scale corrections of NSB.

A checkpoint keeps the replay buffer beside the model (only the newest buffer is kept: at
the default capacity it is about 80 MB), so ``--resume`` continues with the buffer
the run had; ``usv-formation evaluate --policy sac:RUN_DIR`` loads the model.

Usage::

    python -m train.sac --scenario open_water --eval-scenarios open_water --total-timesteps 1000000
    python -m train.sac --action-mode residual --scenario open_water --eval-scenarios open_water
    usv-formation evaluate --policy nsb --policy sac:runs/open_water__sac_velocity__seed0 --scenario open_water \\
        --set env.action_frame=heading
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from train import ppo
from train.ppo import RecipeArgs, option

__all__ = ["SAC_RECIPE", "SACArgs", "build_model", "main", "parse_args"]


@dataclass
class SACArgs(RecipeArgs):
    """Arguments of the SAC recipe (each is a ``--flag``; ``python -m train.sac --help``)."""

    MODE_DEFAULTS: ClassVar[dict[str, dict[str, Any]]] = {
        **RecipeArgs.MODE_DEFAULTS,
        "learning_starts": {"velocity": 20_000, "residual": 0},
        "log_std_init": {"velocity": None, "residual": -1.5},
    }
    RUN_NAME: ClassVar[str] = "{scenario}__sac_{action_mode}__seed{seed}"

    action_mode: str = option("velocity", "velocity (from scratch) or residual (over NSB)")
    set: tuple[str, ...] = option(
        ("env.action_frame=heading",),
        "config overrides KEY=VALUE of the training and evaluation scenarios, as the CLI's --set; repeatable, "
        "added to the default (the heading action frame)",
    )
    gamma: float = option(0.97, "discount per decision (with --action-repeat 5: a 16 s horizon)")
    learning_rate: float = option(3e-4, "of the actor, the critics and the entropy coefficient")
    policy_fields: tuple[str, ...] = option(
        ("all",), "observation fields the networks see: all, fleet (baselines.ppo_features.FLEET_FIELDS) or field names"
    )
    shaping: float = option(1.0, "weight of the training-only potential-based per-vessel progress term, 1/m")
    vessel_distance: float = option(0.1, "weight of the training-only per-vessel distance penalty, 1/m per step")
    action_repeat: int = option(5, "training only: guidance steps each action is held for, rewards summed")
    norm_reward: bool = option(False, "scale rewards by a running estimate of the return's std")
    eval_freq: int = option(200_000, "agent-steps between periodic evaluations (0: only at the start and the end)")
    checkpoint_freq: int = option(1_000_000, "agent-steps between checkpoints (each keeps the replay buffer)")
    run_dir: str | None = option(None, "default: runs/{scenario}__sac_{action_mode}__seed{seed}")
    buffer_size: int = option(300_000, "replay buffer capacity, transitions (agent-steps)")
    batch_size: int = option(1024, "transitions per gradient step")
    learning_starts: int | None = option(
        None, "agent-steps before the first update, acting uniformly at random (default: 20000 velocity, 0 residual)"
    )
    train_freq: int = option(1, "steps of the VecEnv (num_envs * n_vessels agent-steps each) between updates")
    gradient_steps: int = option(4, "gradient steps of each update")
    tau: float = option(0.005, "soft update coefficient of the target critics")
    ent_coef: str = option("auto", "entropy coefficient: auto (learnt, from 1), auto_X (learnt, from X) or a number")
    target_entropy: str = option("auto", "target entropy of the learnt coefficient: auto (-2, minus the action size) or a number")
    log_std_init: float | None = option(
        None,
        "initial log std before squashing: the bias of the actor's log-std layer, its weights zeroed "
        "(default: -1.5 in residual mode; SB3's initialisation in velocity mode)",
    )
    net_arch: tuple[int, ...] = option((256, 256), "hidden layers of the actor and of each critic")


def _number_or_text(text: str) -> float | str:
    try:
        return float(text)
    except ValueError:
        return text


def parse_args(argv: Sequence[str] | None = None, defaults: Mapping[str, Any] | None = None) -> SACArgs:
    """:func:`train.ppo.parse_args` for :class:`SACArgs`."""
    return ppo.parse_args(argv, defaults, prog="python -m train.sac", args_type=SACArgs)


def build_model(args: SACArgs, venv: Any) -> Any:
    """A new SB3 SAC model on ``venv``; in residual mode its initial deterministic action is exactly zero."""
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.utils import set_random_seed

    set_random_seed(args.seed)  # python, numpy (the replay buffer's sampling) and torch; the env seeds its episodes
    model = SAC(
        "MlpPolicy",
        venv,
        learning_rate=args.learning_rate,
        buffer_size=args.buffer_size,
        learning_starts=args.learning_starts,
        batch_size=args.batch_size,
        tau=args.tau,
        gamma=args.gamma,
        train_freq=(args.train_freq, "step"),
        gradient_steps=args.gradient_steps,
        ent_coef=_number_or_text(args.ent_coef),
        target_entropy=_number_or_text(args.target_entropy),
        policy_kwargs={"net_arch": list(args.net_arch)} | ppo.field_selection(args),
        tensorboard_log=str(Path(args.run_dir) / "tb"),
        device="cpu",
        verbose=args.verbose,
    )
    model.action_space.seed(args.seed)  # the warm-up's uniform actions
    actor = model.policy.actor
    with torch.no_grad():
        if args.log_std_init is not None:
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(args.log_std_init)
        if args.action_mode == "residual":
            actor.mu.weight.zero_()
            actor.mu.bias.zero_()
    return model


SAC_RECIPE = ppo.Recipe(algorithm="SAC", build_model=build_model, replay_buffer=True)
"""SAC with parameter sharing: one actor and one pair of critics for every vessel slot."""


def main(argv: Sequence[str] | None = None, defaults: Mapping[str, Any] | None = None) -> int:
    """Train SAC (see the module docstring)."""
    return ppo.train(parse_args(argv, defaults), SAC_RECIPE)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
