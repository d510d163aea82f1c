"""The learners a comparison can train, each a recipe module of ``train/`` with the conventions of :mod:`train.ppo`.

A recipe is run as ``python -m MODULE *flags --scenario S --seed K --total-timesteps N
--run-dir DIR --eval-scenarios S --eval-seeds SEEDS --eval-episodes E --no-progress-bar``
and leaves in ``DIR`` what :mod:`train.ppo` leaves: ``final_model.zip`` (:mod:`train.rllib`:
the checkpoint ``final/``, and ``checkpoints/iter_N/`` for the SB3 recipes' ``checkpoints/*.zip``), ``evaluations.csv``
(columns :data:`train.ppo.EVAL_COLUMNS`, agent-steps in the first), ``throughput.json``
(with ``env_seconds`` and ``env_share``, :func:`train.ppo.train`), ``args.json`` and
``env_config.json``; ``usv-formation evaluate --policy POLICY:DIR`` scores the model.
Every recipe counts its budget in agent-steps (vessel decisions), the centralised one too
(n per step of a fleet), so one ``--total-timesteps`` is the same experience for all. The
scripted references (:data:`SCRIPTED`) are the policies of ``usv-formation evaluate`` by
those names, scored beside the learners.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["EXTRA_LEARNERS", "LEARNERS", "SCRIPTED", "Learner", "get_learner"]


@dataclass(frozen=True, kw_only=True)
class Learner:
    """How to train one learner and how to load what it trained."""

    name: str  # its name in tables and in leaderboard.json
    module: str  # the recipe, run as ``python -m MODULE``
    flags: tuple[str, ...] = ()  # recipe flags that make this learner (before the cell's own)
    policy: str  # the ``usv-formation evaluate`` policy kind that loads a run directory: ``POLICY:DIR``
    description: str
    extra: str | None = None  # the pip extra the recipe needs beyond ``train`` (:data:`EXTRA_LEARNERS`)


_RESIDUAL_LADDER = (
    "--action-mode", "residual", "--set", "env.action_frame=heading", "--policy-fields", "all",
    "--gamma", "0.97", "--gae-lambda", "0.95", "--action-repeat", "5", "--vessel-distance", "0.1",
    "--net-arch", "128", "128", "--num-envs", "32", "--n-steps", "32", "--batch-size", "2048",
    "--n-epochs", "10", "--learning-rate", "3e-4", "--clip-range", "0.2", "--log-std-init", "-1.0",
    "--stagger-starts",
)  # fmt: skip
"""Residual PPO over the speed-limited NSB of the ladder: the from-scratch recipe's horizon, frame and
observation fields, with the residual's zero-initialised output, a smaller step size and staggered
first episodes (the recipe of ``train/models/residual_dead_end``, docs/training.md)."""

_SCRATCH_FAST = (
    "--stagger-starts", "--num-envs", "64", "--batch-size", "4096", "--n-epochs", "5", "--net-arch", "64", "64",
    "--final-learning-rate", "1e-4",
)  # fmt: skip
"""PPO from scratch, the ladder's recipe made faster: staggered first episodes, 64 x 64 networks, 5 epochs of
minibatches of 4,096 over rollouts of 64 episodes, the step size annealed from 1e-3 to 1e-4 (the recipe of
``train/models/ppo_scratch_transit``, docs/training.md "A faster recipe")."""

_RLLIB_RESIDUAL = (
    "--action-mode", "residual", "--set", "env.action_frame=heading", "--policy-fields", "all",
    "--num-env-runners", "1", "--num-envs-per-env-runner", "8",
)  # fmt: skip
"""Residual PPO on RLlib (``train.rllib``): the residual_ppo learner's action frame and observation fields, the
RLlib recipe's own optimisation settings (those of its paper2006 acceptance run, docs/scale-out.md) and that run's
sampling, one env runner of 8 episodes beside the learner."""

LEARNERS: dict[str, Learner] = {
    learner.name: learner
    for learner in (
        Learner(
            name="ppo",
            module="train.ppo_scratch",
            flags=_SCRATCH_FAST,
            policy="ppo",
            description="PPO from scratch, velocity actions, one network shared by every vessel",
        ),
        Learner(
            name="residual_ppo",
            module="train.ppo",
            flags=_RESIDUAL_LADDER,
            policy="ppo",
            description="PPO over NSB: a bounded correction added to NSB's command, one shared network",
        ),
        Learner(
            name="sac",
            module="train.sac",
            policy="sac",
            description="SAC from scratch, velocity actions, one actor and one pair of critics shared by every vessel",
        ),
        Learner(
            name="residual_sac",
            module="train.sac",
            flags=("--action-mode", "residual"),
            policy="sac",
            description="SAC over NSB: a bounded correction added to NSB's command, one shared network",
        ),
        Learner(
            name="ppo_centralized",
            module="train.ppo_centralized",
            policy="ppo_centralized",
            description="centralised PPO from scratch: one network sees the fleet's joint observation and commands every vessel",
        ),
    )
}
"""The learners of the ``train`` extra (SB3 recipes) by name: a grid's learners unless it names others."""

EXTRA_LEARNERS: dict[str, Learner] = {
    learner.name: learner
    for learner in (
        Learner(
            name="rllib_residual_ppo",
            module="train.rllib",
            flags=_RLLIB_RESIDUAL,
            policy="rllib",
            description="PPO over NSB on RLlib (its new API stack): a bounded correction added to NSB's command, one shared module",
            extra="rllib",
        ),
    )
}
"""The learners whose recipes need another extra (``Learner.extra``) by name; a grid holds them when it names them."""

SCRIPTED = ("nsb", "motor_schema", "random")
"""The scripted references scored beside the learners (``usv-formation evaluate`` policy names)."""


def get_learner(name: str) -> Learner:
    """The learner ``name``; ValueError listing the known ones otherwise."""
    known = {**LEARNERS, **EXTRA_LEARNERS}
    try:
        return known[name]
    except KeyError:
        raise ValueError(f"unknown learner {name!r}; known: {', '.join(known)}") from None
