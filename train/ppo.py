"""PPO with parameter sharing on the batched ``usv_formation_v0`` env (stable-baselines3).

One network drives every vessel: each (episode, vessel) pair is one slot of an SB3
``VecEnv`` (``usv_formation_env.make_vec_env``), so a rollout of ``n_steps`` collects
``n_steps * num_envs * n_vessels`` agent-steps and SB3 counts timesteps in agent-steps.
Every vessel receives the shared team reward of :mod:`usv_formation_env.reward`, the
same function that scores NSB; nothing here changes it.

Action modes:

- ``velocity``: PPO from scratch, the action is the desired velocity over ground.
- ``residual``: PPO over NSB, the action is a correction of up to ``residual_scale``
  (2 m/s) added to NSB's command. The actor's last layer starts at zero, so the initial
  mean action is exactly zero and the deterministic initial policy *is* NSB, bit for bit;
  the exploration spread starts at ``exp(log_std_init)`` = 0.22 (0.45 m/s).

What the residual recipe is built for (see the README): NSB's barycenter task is a pure
proportional law and the surge loop has no integral action, so under the sea current the
fleet settles 0.79 m downstream of its reference and pays the barycenter term at every
step of station keeping, while the funnel passage is chaotic (tiny command changes move
an episode's return by tens of points either way). Hence the defaults: ``gamma=0.9``
(a 1 s horizon) and Monte-Carlo advantages (``gae_lambda=1``) keep the passage's noise
and a partial-state critic's bias out of the advantages; ``policy_fields=fleet`` shows
the networks only the fields that every vessel at station sees alike (own motion,
heading, barycenter error and rate, the NSB command), so what they learn moves the
fleet together rather than pulling vessels off their slots; training missions of 400 s
(``--max-time 400``) give each episode more station keeping.

A run directory (default ``runs/{scenario}__{mode}__seed{seed}``) holds ``args.json``,
TensorBoard logs (``tb/``), ``evaluations.csv`` (periodic deterministic evaluation on
held-out seeds, with NSB's return on the same seeds; it steps the episodes as one batch
of the same env core, which gives the env's returns and metrics many times faster than
``usv-formation evaluate``'s one-episode-at-a-time loop), ``checkpoints/`` (model and
VecNormalize statistics), ``throughput.json`` (agent-steps/s of training and of the env
alone, and the env's share of the training time: :func:`train`) and, at the end,
``final_model.zip`` + ``final_vecnormalize.pkl``, which ``usv-formation evaluate --policy
ppo:RUN_DIR`` loads. ``--resume`` continues from the last checkpoint in the same
TensorBoard run and evaluation log.

The machinery is shared by the other recipes of ``train/`` (:mod:`train.sac`,
:mod:`train.ppo_centralized`; docs/learners.md): :class:`RecipeArgs` holds the arguments
every recipe has and a subclass per algorithm adds its own (:class:`Args` here),
:func:`parse_args` reads any of them, and :func:`train` runs a :class:`Recipe` (the SB3
class, how to build a new model, vessel or fleet slots, a replay buffer or not).

Usage::

    python -m train.ppo --action-mode residual --scenario random_current --max-time 400
    python -m train.ppo --action-mode residual --scenario random_current --resume   # after an interruption
    tensorboard --logdir runs
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

EVAL_COLUMNS = (
    "timesteps",
    "wall_time_s",
    "scenario",
    "episodes",
    "mean_return",
    "std_return",
    "nsb_mean_return",
    "mean_collisions",
    "nsb_mean_collisions",
    "success_rate",
    "mean_last_formation_error_m",
    "mean_last_barycenter_error_m",
)
"""Columns of ``evaluations.csv``; ``mean_last_*``: mean over the episodes of the error after their last step, m."""

RENAMED_EVAL_COLUMNS = {
    "mean_final_formation_error_m": "mean_last_formation_error_m",
    "mean_final_barycenter_error_m": "mean_last_barycenter_error_m",
}
"""Old names of :data:`EVAL_COLUMNS` in ``evaluations.csv`` files of earlier versions: the
last step's errors, not the final-window means that ``final_*`` names elsewhere."""


def option(default: Any, help: str = "") -> Any:
    """A field of an argument class (:class:`RecipeArgs` and its subclasses): its default and its ``--help`` text."""
    return dataclasses.field(default=default, metadata={"help": help})


@dataclass
class RecipeArgs:
    """Arguments every recipe of this machinery shares (each is a ``--flag``); a recipe's class adds its algorithm's.

    ``MODE_DEFAULTS`` gives, per field, the value a ``None`` (or ``("auto",)``) takes in each
    action mode; ``RUN_NAME`` the default ``--run-dir`` under ``runs/``.
    """

    MODE_DEFAULTS: ClassVar[dict[str, dict[str, Any]]] = {"policy_fields": {"residual": ("fleet",), "velocity": ("all",)}}
    RUN_NAME: ClassVar[str] = "{scenario}__{action_mode}__seed{seed}"

    scenario: str = option("paper2006", "training scenario (a registered name, e.g. paper2006 or a procedural one)")
    curriculum: tuple[str, ...] = option(
        (),
        "train through these stages in order, each SCENARIO:AGENT_STEPS (the steps of that stage) and the last one "
        "SCENARIO alone (the rest of --total-timesteps), e.g. open_water:3000000 transit; one model and one "
        "normalisation carried across the stages; --scenario becomes the last stage's",
    )
    action_mode: str = option("residual", "velocity (from scratch) or residual (over NSB)")
    total_timesteps: int = option(2_000_000, "training budget in agent-steps (vessel-steps), as SB3 counts them")
    num_envs: int = option(64, "parallel episodes; the VecEnv has num_envs * n_vessels slots")
    seed: int = option(0, "seed of the training episodes, the network initialisation and the sampling")
    max_time: float | None = option(
        None,
        "override of the training missions' length, s (default: the scenario's); longer missions mean more "
        "station keeping per episode, short ones are for smoke tests",
    )
    eval_max_time: float | None = option(None, "override of the evaluation missions' length, s (default: the scenario's)")
    set: tuple[str, ...] = option(
        (),
        "config overrides KEY=VALUE of the training and evaluation scenarios, as the CLI's --set "
        "(usv_formation_env.config.apply_overrides), e.g. obstacles=[] env.velocity_scale=6.0; repeatable, "
        "applied after a sibling recipe's",
    )
    train_reward: tuple[str, ...] = option(
        (),
        "reward weights of the training episodes only, FIELD=VALUE of RewardConfig (e.g. collision=100): a training "
        "signal, logged as the training returns; the periodic and final evaluations score the scenario's own reward",
    )
    learning_rate: float = option(1e-4)
    gamma: float = option(
        0.9, "discount: 0.9 (a 1 s horizon) keeps the chaotic consequences of the funnel passage out of the advantages"
    )
    policy_fields: tuple[str, ...] = option(
        ("auto",),
        "observation fields the networks see: all, fleet (baselines.ppo_features.FLEET_FIELDS) or field names; "
        "auto: fleet in residual mode, all in velocity mode",
    )
    shaping: float = option(
        0.0,
        "weight of the training-only potential-based per-vessel progress term, 1/m of distance to the slot "
        "(train/shaping.py; 0: the team reward alone); evaluations always score the team reward",
    )
    vessel_distance: float = option(
        0.0,
        "weight of the training-only per-vessel penalty on the distance to its own target, 1/m per step "
        "(train/shaping.py; not potential-based: a local reward for credit assignment)",
    )
    vessel_clearance: float = option(
        0.0,
        "weight of the training-only per-vessel penalty on its own clearance shortfall below the safe distance, "
        "reward per step at zero clearance (train/shaping.py VesselClearancePenalty; 0: none)",
    )
    action_repeat: int = option(
        1,
        "training only: guidance steps each action is held for, rewards summed (train/shaping.py ActionRepeat); "
        "--gamma is then per decision; evaluations act every step",
    )
    stagger_starts: bool = option(
        False,
        "training only: end each episode's first run at a random step (train/shaping.py StaggeredStarts), so that "
        "the episodes of a rollout spread over the mission's phases instead of all sitting at the same one",
    )
    norm_obs: bool = option(True, "normalise observations with running statistics (saved with the model)")
    norm_reward: bool = option(True, "scale rewards by a running estimate of the return's std (training only)")
    eval_scenarios: tuple[str, ...] = option(("paper2006",), "scenarios of the periodic evaluation")
    eval_seeds: str = option("100000-100199", "held-out episode seeds, e.g. 100000-100199 or 5,6,7; training never uses them")
    eval_episodes: int = option(32, "episodes per scenario in each periodic evaluation (the first of --eval-seeds)")
    eval_freq: int = option(500_000, "agent-steps between periodic evaluations (0: only at the start and the end)")
    checkpoint_freq: int = option(500_000, "agent-steps between checkpoints")
    run_dir: str | None = option(None, "default: runs/{scenario}__{action_mode}__seed{seed}")
    resume: bool = option(False, "continue the run in --run-dir from its last checkpoint")
    max_wall_time: float | None = option(
        None,
        "stop training once this many seconds of wall time have passed since the run started (a resumed run: its "
        "earlier part included), cleanly: the final evaluation runs and the model is saved; None: the whole budget",
    )
    progress_bar: bool = option(True)
    torch_threads: int = option(1, "torch intra-op threads (the env steps on the main thread too)")
    throughput_seconds: float = option(3.0, "how long to time the env alone before training (throughput.json)")
    verbose: int = option(0)


@dataclass
class Args(RecipeArgs):
    """Arguments of the PPO recipe (each is a ``--flag``; ``python -m train.ppo --help``)."""

    MODE_DEFAULTS: ClassVar[dict[str, dict[str, Any]]] = {
        **RecipeArgs.MODE_DEFAULTS,
        "log_std_init": {"residual": -1.5, "velocity": -0.5},
    }

    final_learning_rate: float | None = option(
        None,
        "anneal the step size linearly from --learning-rate to this over --total-timesteps (SB3's LinearSchedule of "
        "the run's progress; a run stopped early by --max-wall-time stops partway); None: a constant step size",
    )
    n_steps: int = option(64, "steps per slot per rollout")
    batch_size: int = option(8192)
    n_epochs: int = option(4)
    gae_lambda: float = option(1.0, "1.0: Monte-Carlo advantages, unbiased by a critic that sees only part of the state")
    clip_range: float = option(0.1)
    ent_coef: float = option(0.0)
    vf_coef: float = option(0.5)
    max_grad_norm: float = option(0.5)
    target_kl: float | None = option(None)
    log_std_init: float | None = option(
        None,
        "initial log std of the Gaussian policy (default: -1.5 in residual mode, a 0.45 m/s spread, and -0.5 in velocity mode)",
    )
    net_arch: tuple[int, ...] = option((64, 64), "hidden layers of the actor and of the critic")
    use_sde: bool = option(
        False,
        "generalised state-dependent exploration (SB3 gSDE): noise that is a function of the state, redrawn every "
        "--sde-sample-freq steps, instead of white noise every step",
    )
    sde_sample_freq: int = option(-1, "steps between redraws of the gSDE noise (-1: once per rollout)")


TUPLE_DEFAULTS = {"set": (), "curriculum": (), "train_reward": ()}
"""Values of the arguments that take several values for an ``args.json`` of an earlier version that lacks them
(else ``("all",)``, the ``policy_fields`` of those versions)."""


def tuple_fields(args_type: type[RecipeArgs]) -> tuple[str, ...]:
    """The arguments of ``args_type`` that take several values (typed ``tuple[...]``)."""
    return tuple(f.name for f in dataclasses.fields(args_type) if str(f.type).startswith("tuple"))


# --------------------------------------------------------------------------- arguments
def _parse_value(kind: str) -> Callable[[str], Any]:
    if "float" in kind:
        return float
    if "int" in kind:
        return int
    return str


def parse_args(
    argv: Sequence[str] | None = None,
    defaults: Mapping[str, Any] | None = None,
    prog: str = "python -m train.ppo",
    args_type: type[RecipeArgs] = Args,
) -> Any:
    """Parse ``--flag value`` pairs into an ``args_type`` (default :class:`Args`; names with dashes).

    ``defaults``: values that replace the fields' defaults (a sibling recipe's, e.g.
    :mod:`train.ppo_scratch`); unknown names raise ValueError. Fields left None (or
    ``("auto",)``) take the action mode's value of ``args_type.MODE_DEFAULTS``.
    """
    fields = dataclasses.fields(args_type)
    defaults = dict(defaults or {})
    unknown = sorted(set(defaults) - {f.name for f in fields})
    if unknown:
        raise ValueError(f"unknown default(s) {unknown}: the names must be fields of {args_type.__module__}.{args_type.__name__}")
    parser = argparse.ArgumentParser(prog=prog, description=sys.modules[args_type.__module__].__doc__.split("\n\n")[0])
    for f in fields:
        flag = "--" + f.name.replace("_", "-")
        kind = str(f.type)
        default = defaults.get(f.name, f.default)
        text = f"{f.metadata['help']} (default: {default})".strip()
        if kind == "bool":
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=text)
        elif f.name == "set":  # repeatable, and added to the defaults' overrides
            parser.add_argument(flag, nargs="+", action="extend", default=list(default), help=text)
        elif kind.startswith("tuple"):
            item = int if "int" in kind else str
            parser.add_argument(flag, nargs="+", type=item, default=default, help=text)
        else:
            parser.add_argument(flag, type=_parse_value(kind), default=default, help=text)
    ns = parser.parse_args(argv)
    values = {f.name: getattr(ns, f.name) for f in fields}
    for name in tuple_fields(args_type):
        values[name] = tuple(values[name])
    args = args_type(**values)
    if args.action_mode not in ("velocity", "residual"):
        parser.error(f"--action-mode={args.action_mode!r} is invalid: must be velocity or residual")
    try:
        training_reward(args)
    except ValueError as error:
        parser.error(str(error))
    if getattr(args, "final_learning_rate", None) is not None and not args.final_learning_rate > 0:
        parser.error(f"--final-learning-rate={args.final_learning_rate} is invalid: must be a positive step size")
    if getattr(args, "max_wall_time", None) is not None and not args.max_wall_time > 0:
        parser.error(f"--max-wall-time={args.max_wall_time} is invalid: must be a positive number of seconds")
    for name in ("shaping", "vessel_distance", "vessel_clearance"):  # the training-only per-vessel terms' weights
        value = getattr(args, name, None)
        if value is not None and not 0 <= value < math.inf:
            flag = "--" + name.replace("_", "-")
            parser.error(f"{flag}={value} is invalid: must be a finite weight >= 0 (0 leaves the term out)")
    for name, by_mode in args_type.MODE_DEFAULTS.items():
        if getattr(args, name) in (None, ("auto",)):
            setattr(args, name, by_mode[args.action_mode])
    if getattr(args, "curriculum", ()):  # a recipe without stages (train/rllib.py) has no such field
        try:
            args.scenario = curriculum_stages(args)[-1][0]
        except ValueError as error:
            parser.error(str(error))
    if args.run_dir is None:
        args.run_dir = "runs/" + args_type.RUN_NAME.format(scenario=args.scenario, action_mode=args.action_mode, seed=args.seed)
    return args


def parse_seeds(text: str) -> list[int]:
    """``"100-149"`` or ``"5,6,9"`` (or a mix, ``"1-3,7"``) as a list of seeds."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            lo, hi = (int(x) for x in part.split("-", 1))
            seeds.extend(range(lo, hi + 1))
        elif part:
            seeds.append(int(part))
    if not seeds or min(seeds) < 0:
        raise ValueError(f"--eval-seeds={text!r} must list non-negative seeds, e.g. 100000-100049")
    return seeds


def curriculum_stages(args: RecipeArgs) -> list[tuple[str, int]]:
    """The training stages as (scenario, agent-step count at which the stage ends), in order.

    Without ``--curriculum``: one stage, ``--scenario`` up to ``--total-timesteps``. A stage
    ``SCENARIO:STEPS`` lasts STEPS agent-steps; the last stage is ``SCENARIO`` alone and lasts
    up to ``--total-timesteps``. ValueError says what is wrong with a bad stage list.
    """
    from usv_formation_env.scenarios import SCENARIOS

    if not args.curriculum:
        return [(args.scenario, args.total_timesteps)]
    stages, end = [], 0
    for position, text in enumerate(args.curriculum):
        name, _, count = text.partition(":")
        last = position == len(args.curriculum) - 1
        if name not in SCENARIOS:
            raise ValueError(f"--curriculum stage {text!r}: unknown scenario {name!r}; registered: {', '.join(SCENARIOS)}")
        if last and count:
            raise ValueError(f"--curriculum: the last stage {text!r} takes the rest of --total-timesteps; give it no count")
        if not last and (not count.isdigit() or int(count) <= 0):
            raise ValueError(f"--curriculum stage {text!r} must be SCENARIO:AGENT_STEPS with a positive count")
        end = args.total_timesteps if last else end + int(count)
        stages.append((name, end))
    before_last = stages[-2][1] if len(stages) > 1 else 0
    if stages[-1][1] <= before_last:
        raise ValueError(
            f"--curriculum: the earlier stages take {before_last} agent-steps, which leaves none of"
            f" --total-timesteps={args.total_timesteps} to the last stage"
        )
    return stages


# --------------------------------------------------------------------------- environments
def scenario_overrides(args: RecipeArgs, evaluation: bool = False) -> dict[str, Any]:
    max_time = args.eval_max_time if evaluation else args.max_time
    return {} if max_time is None else {"max_time": max_time}


def scenario_config(scenario: str, overrides: dict[str, Any], settings: Sequence[str] = ()):
    """The config of ``scenario`` with keyword ``overrides`` (``make_config``), then the ``KEY=VALUE`` ``settings``."""
    import usv_formation_env as usv
    from usv_formation_env.config import apply_overrides

    return apply_overrides(usv.make_config(scenario, **overrides), list(settings))


def training_config(args: RecipeArgs):
    """The config of the training episodes: ``--scenario`` with ``--max-time`` and ``--set``."""
    return scenario_config(args.scenario, scenario_overrides(args), [*args.set, *training_reward(args)])


def training_reward(args: RecipeArgs) -> list[str]:
    """The ``--train-reward`` weights as ``reward.FIELD=VALUE`` overrides; a malformed one raises ValueError."""
    from usv_formation_env.config import RewardConfig

    fields = [f.name for f in dataclasses.fields(RewardConfig)]
    settings = []
    for item in getattr(args, "train_reward", ()):
        name, equals, value = item.partition("=")
        if not equals or name not in fields:
            raise ValueError(f"--train-reward {item!r} is invalid: must be FIELD=VALUE with FIELD one of {', '.join(fields)}")
        settings.append(f"reward.{name}={value}")
    return settings


def make_training_env(args: RecipeArgs, heldout: set[int], seed_offset: int = 0):
    """The SB3 VecEnv of the training scenario: ``num_envs * n_vessels`` slots of the batched env.

    Episode seeds never come from ``heldout`` (the evaluation seeds).
    """
    import usv_formation_env as usv

    return usv.make_vec_env(
        config=training_config(args),
        num_envs=args.num_envs,
        action_mode=args.action_mode,
        seed=args.seed * 1_000_003 + seed_offset,
        exclude_seeds=heldout,
    )


def wrap_training_env(
    args: RecipeArgs,
    scenario: str,
    heldout: set[int],
    seed_offset: int,
    normalization: Any,
    fleet_slots: Callable[[Any, int], Any] | None = None,
):
    """(the wrapped training VecEnv of ``scenario``, the raw one below the wrappers).

    The wrappers, innermost first: the staggered first episodes (``--stagger-starts``),
    VecMonitor (the logged returns are the team reward's), the training-only shaping and
    per-vessel distance and clearance terms, ``fleet_slots`` (if given: ``fleet_slots(venv, n_vessels)``
    regroups the vessel slots, e.g. one slot per fleet), the action repeat, VecNormalize,
    and outermost an :class:`EnvTimer` (the time spent stepping all of them,
    :mod:`train.env_timer`). ``normalization``: None (new statistics, if
    ``--norm-obs``/``--norm-reward``), the path of saved statistics (a resumed run), or the
    VecNormalize of the previous curriculum stage, whose statistics carry over.
    """
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    raw = make_training_env(dataclasses.replace(args, scenario=scenario), heldout, seed_offset)
    venv = raw
    if args.stagger_starts:
        from train.shaping import StaggeredStarts

        venv = StaggeredStarts(venv, seed=args.seed * 1_000_003 + seed_offset)
    venv = VecMonitor(venv)
    if args.shaping > 0 or args.vessel_distance > 0:
        from train.shaping import SlotProgressShaping

        layout = raw.batch.observation_layout
        step_gamma = args.gamma ** (1.0 / args.action_repeat)  # the discount of one guidance step
        venv = SlotProgressShaping(venv, layout, args.shaping, step_gamma, distance_weight=args.vessel_distance)
    if args.vessel_clearance > 0:
        from train.shaping import VesselClearancePenalty

        safe = raw.batch.config.guidance.safe_distance
        venv = VesselClearancePenalty(venv, raw.batch.observation_layout, args.vessel_clearance, safe)
    if fleet_slots is not None:
        venv = fleet_slots(venv, raw.n_vessels)
    if args.action_repeat > 1:
        from train.shaping import ActionRepeat

        venv = ActionRepeat(venv, args.action_repeat)
    if isinstance(normalization, str):
        venv = VecNormalize.load(normalization, venv)
        venv.training = True
    elif isinstance(normalization, VecNormalize):
        statistics = normalization
        venv = VecNormalize(
            venv, norm_obs=statistics.norm_obs, norm_reward=statistics.norm_reward, gamma=args.gamma, clip_obs=10.0
        )
        venv.obs_rms, venv.ret_rms = statistics.obs_rms.copy(), statistics.ret_rms.copy()
    elif args.norm_obs or args.norm_reward:
        venv = VecNormalize(venv, norm_obs=args.norm_obs, norm_reward=args.norm_reward, gamma=args.gamma, clip_obs=10.0)
    from train.env_timer import EnvTimer

    return EnvTimer(venv), raw


def measure_env_throughput(venv, seconds: float = 3.0) -> dict[str, float]:
    """Agent-steps/s of the training VecEnv alone, zero actions (NSB itself in residual mode).

    Stepped by :func:`usv_formation_env.episodes.drive`, the loop the benchmark times.
    """
    from usv_formation_env.episodes import drive

    actions = np.zeros((venv.num_envs, *venv.action_space.shape), dtype=np.float32)

    def policy(_: np.ndarray) -> np.ndarray:
        return actions

    observations, _ = drive(venv, policy, 3, venv.reset())  # compile numba's kernels (cached on disk) before timing
    start = time.perf_counter()
    _, steps = drive(venv, policy, sys.maxsize, observations, on_step=lambda *_: time.perf_counter() - start >= seconds)
    elapsed = time.perf_counter() - start
    return {"agent_steps_per_s": steps * venv.num_envs / elapsed, "vec_steps_per_s": steps / elapsed, "slots": venv.num_envs}


# --------------------------------------------------------------------------- evaluation
def run_episodes(
    act: Callable[[np.ndarray], np.ndarray] | None,
    scenario: str,
    action_mode: str,
    seeds: Sequence[int],
    overrides: dict[str, Any],
    settings: Sequence[str] = (),
) -> list[dict[str, Any]]:
    """Summaries of one episode per seed, all stepped as one batch (:func:`usv_formation_env.episodes.run_batch`).

    ``act`` maps observations (B, n, obs_dim) to actions (B, n, 2); None is NSB (zero
    residuals, which reproduce NSB's episodes bit for bit in either action mode). The
    episodes are those of ``scenario`` with the keyword ``overrides`` of ``make_config``
    and then the ``KEY=VALUE`` ``settings`` (:func:`scenario_config`). Each
    summary holds the metrics of ``usv-formation evaluate`` and the last step's errors
    (:data:`usv_formation_env.episodes.LAST_STEP_METRICS`), and the seed.
    """
    import usv_formation_env as usv
    from usv_formation_env.episodes import run_batch

    mode = "residual" if act is None else action_mode
    config = scenario_config(scenario, overrides, settings)
    batch = usv.batched_env(config=config, num_envs=len(seeds), action_mode=mode, autoreset=True)
    zeros = np.zeros((len(seeds), batch.n_vessels, 2), dtype=np.float32)

    def policy(obs: np.ndarray) -> np.ndarray:
        return zeros if act is None else np.asarray(act(obs), dtype=np.float32)

    return [dict(summary, seed=int(s)) for summary, s in zip(run_batch(batch, policy, seeds), seeds)]


def summarize(episodes: list[dict[str, Any]]) -> dict[str, float]:
    """Means over the episodes of :func:`run_episodes`, under the names of :data:`EVAL_COLUMNS`."""
    returns = np.array([e["return"] for e in episodes])
    return {
        "episodes": len(episodes),
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std()),
        "mean_collisions": float(np.mean([e["collisions"] for e in episodes])),
        "success_rate": float(np.mean([e["success"] for e in episodes])),
        "mean_last_formation_error_m": float(np.mean([e["last_formation_error_m"] for e in episodes])),
        "mean_last_barycenter_error_m": float(np.mean([e["last_barycenter_error_m"] for e in episodes])),
    }


def read_evaluations(path: Path) -> list[dict[str, str]]:
    """The rows of an ``evaluations.csv``, columns of earlier versions under their :data:`EVAL_COLUMNS` names."""
    with open(path, newline="") as f:
        return [{RENAMED_EVAL_COLUMNS.get(k, k): v for k, v in row.items()} for row in csv.DictReader(f)]


def append_evaluations(path: Path, rows: list[dict[str, Any]]) -> None:
    """Append rows (keyed by :data:`EVAL_COLUMNS`) to ``path``, in the columns of its header if it exists.

    A file of an earlier version keeps its header and gets the renamed columns under their old names.
    """
    if path.exists():
        with open(path, newline="") as f:
            header = next(csv.reader(f))
        new_names = {old: new for old, new in RENAMED_EVAL_COLUMNS.items() if old in header}
        rows = [{old: row.get(new) for old, new in new_names.items()} | row for row in rows]
        with open(path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=header, extrasaction="ignore").writerows(rows)
        return
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=EVAL_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def make_callbacks(
    args: RecipeArgs,
    run_dir: Path,
    seeds: list[int],
    start_wall: float,
    wall_offset: float,
    agents_per_slot: int = 1,
    replay_buffer: bool = False,
):
    """(the callbacks of a training run, its :class:`PeriodicEvaluation`): checkpoints and held-out evaluations.

    ``agents_per_slot``: agent-steps per SB3 timestep (1 for vessel slots, n for one slot
    per fleet): evaluations, checkpoints and their names count agent-steps.
    ``replay_buffer``: checkpoints keep the model's replay buffer (only the newest one).
    """
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

    overrides = scenario_overrides(args, evaluation=True)
    eval_csv = run_dir / "evaluations.csv"
    nsb_cache: dict[str, dict[str, float]] = {}

    class PeriodicEvaluation(BaseCallback):
        """Evaluates the deterministic policy on the held-out seeds every ``eval_freq`` agent-steps.

        ``seconds``: the wall time spent evaluating, s.
        """

        def __init__(self) -> None:
            super().__init__()
            self.last_eval = -1
            self.seconds = 0.0

        @property
        def agent_steps(self) -> int:
            return self.num_timesteps * agents_per_slot

        def _act(self, obs: np.ndarray) -> np.ndarray:
            # (B, n, D) as the model's slots: (B * n, D) per vessel, or (B, n * D) per fleet in agent order
            flat = obs.reshape(-1, self.model.observation_space.shape[0]).astype(np.float32)
            normalizer = self.model.get_vec_normalize_env()
            if normalizer is not None and args.norm_obs:
                flat = normalizer.normalize_obs(flat).astype(np.float32)
            actions, _ = self.model.predict(flat, deterministic=True)
            return np.clip(actions, -1.0, 1.0).reshape(*obs.shape[:-1], -1)

        def evaluate(self) -> None:
            start = time.perf_counter()
            self.last_eval = self.agent_steps
            rows = []
            for scenario in args.eval_scenarios:
                if scenario not in nsb_cache:
                    nsb_cache[scenario] = summarize(run_episodes(None, scenario, args.action_mode, seeds, overrides, args.set))
                stats = summarize(run_episodes(self._act, scenario, args.action_mode, seeds, overrides, args.set))
                nsb = nsb_cache[scenario]
                for key, value in stats.items():
                    self.logger.record(f"eval/{scenario}/{key}", value)
                self.logger.record(f"eval/{scenario}/return_minus_nsb", stats["mean_return"] - nsb["mean_return"])
                rows.append(
                    {
                        "timesteps": self.agent_steps,
                        "wall_time_s": round(wall_offset + time.perf_counter() - start_wall, 1),
                        "scenario": scenario,
                        **stats,
                        "nsb_mean_return": nsb["mean_return"],
                        "nsb_mean_collisions": nsb["mean_collisions"],
                    }
                )
                print(
                    f"[eval] {self.agent_steps:>10} agent-steps {scenario}: return {stats['mean_return']:.2f} "
                    f"(NSB {nsb['mean_return']:.2f}), collisions {stats['mean_collisions']:.2f}",
                    file=sys.stderr,
                    flush=True,
                )
            self.logger.dump(self.num_timesteps)
            append_evaluations(eval_csv, rows)
            self.seconds += time.perf_counter() - start

        def _on_training_start(self) -> None:
            if self.num_timesteps == 0 or not eval_csv.exists():
                self.evaluate()
            else:  # a resumed run: the next evaluation is eval_freq after the checkpoint
                self.last_eval = self.agent_steps

        @property
        def out_of_time(self) -> bool:
            """Whether ``--max-wall-time`` has passed (then ``learn`` stops at this step)."""
            return args.max_wall_time is not None and wall_offset + time.perf_counter() - start_wall >= args.max_wall_time

        def _on_step(self) -> bool:
            if args.eval_freq > 0 and self.agent_steps - max(self.last_eval, 0) >= args.eval_freq:
                self.evaluate()
            return not self.out_of_time

        def _on_training_end(self) -> None:
            if self.last_eval != self.agent_steps:
                self.evaluate()

    class Checkpoints(CheckpointCallback):
        """SB3's checkpoints, named by agent-steps; of the replay buffers (large) only the newest is kept."""

        def _checkpoint_path(self, checkpoint_type: str = "", extension: str = "") -> str:
            steps = self.num_timesteps * agents_per_slot
            return os.path.join(self.save_path, f"{self.name_prefix}_{checkpoint_type}{steps}_steps.{extension}")

        def _on_step(self) -> bool:
            super()._on_step()
            if self.save_replay_buffer and self.n_calls % self.save_freq == 0:
                newest = Path(self._checkpoint_path("replay_buffer_", extension="pkl"))
                for older in newest.parent.glob("ckpt_replay_buffer_*_steps.pkl"):
                    if older != newest:
                        older.unlink()
            return True

    per_call = args.num_envs * _n_vessels(args)  # agent-steps per step of the VecEnv, whatever its slots
    checkpoints = Checkpoints(
        save_freq=max(args.checkpoint_freq // per_call, 1),
        save_path=str(run_dir / "checkpoints"),
        name_prefix="ckpt",
        save_replay_buffer=replay_buffer,
        save_vecnormalize=True,
    )
    evaluation = PeriodicEvaluation()
    return CallbackList([checkpoints, evaluation]), evaluation


def _n_vessels(args: RecipeArgs) -> int:
    return training_config(args).n_vessels


def last_checkpoint(run_dir: Path) -> tuple[Path, Path | None, int] | None:
    """The newest ``ckpt_<steps>_steps.zip`` of the run, its VecNormalize file and its agent-step count."""
    found = []
    for path in (run_dir / "checkpoints").glob("ckpt_*_steps.zip"):
        match = re.fullmatch(r"ckpt_(\d+)_steps", path.stem)
        if match:
            found.append((int(match.group(1)), path))
    if not found:
        return None
    steps, path = max(found)
    stats = path.with_name(f"ckpt_vecnormalize_{steps}_steps.pkl")
    return path, stats if stats.exists() else None, steps


RESUME_OVERRIDES = (
    "total_timesteps",
    "progress_bar",
    "verbose",
    "eval_freq",
    "checkpoint_freq",
    "torch_threads",
    "resume",
    "max_wall_time",
    "run_dir",
)
"""Arguments a resumed run takes from its command line; all others come from the run's args.json (``run_dir``: a run
moved or copied elsewhere continues where it is, and its args.json says so)."""


def resumed_args(args: RecipeArgs, run_dir: Path) -> Any:
    """The stored arguments of the run in ``run_dir`` (of ``args``' class) with :data:`RESUME_OVERRIDES` from ``args``."""
    stored = json.loads((run_dir / "args.json").read_text())
    for name in tuple_fields(type(args)):
        stored[name] = tuple(stored.get(name, TUPLE_DEFAULTS.get(name, ("all",))))
    stored.update({name: getattr(args, name) for name in RESUME_OVERRIDES})
    return type(args)(**stored)


def write_run_files(args: RecipeArgs, run_dir: Path) -> None:
    """``args.json`` (the arguments) and ``env_config.json`` (the training episodes' ``EnvConfig``) of a run."""
    from baselines.ppo import ENV_CONFIG_FILE

    (run_dir / "args.json").write_text(json.dumps(dataclasses.asdict(args), indent=2) + "\n")
    env = dataclasses.asdict(training_config(args).env)
    (run_dir / ENV_CONFIG_FILE).write_text(json.dumps(env, indent=2) + "\n")


def _wall_time_at(eval_csv: Path, steps: int) -> float:
    """Training wall time of the run when it reached ``steps`` agent-steps (from its evaluation log)."""
    if not eval_csv.exists():
        return 0.0
    times = [float(r["wall_time_s"]) for r in read_evaluations(eval_csv) if int(r["timesteps"]) <= steps]
    return max(times, default=0.0)


# --------------------------------------------------------------------------- the training loop
@dataclass(frozen=True, kw_only=True)
class Recipe:
    """What a recipe trains with this module's machinery (run directory, evaluations, checkpoints, resume).

    Attributes:
        algorithm: the stable-baselines3 class that loads the model, e.g. ``"PPO"``; also the
            TensorBoard run's name (``tb/PPO_1``).
        build_model: ``build_model(args, venv)``, a new model on ``venv``, seeded by ``args.seed``.
        fleet_slots: None (one slot per (episode, vessel)) or ``fleet_slots(venv, n_vessels)``,
            the VecEnv of one slot per fleet (:func:`wrap_training_env`); SB3 then counts fleet
            steps, and the run counts ``n_vessels`` agent-steps for each.
        replay_buffer: the model has a replay buffer (off-policy): checkpoints keep it and a
            resumed run reloads it.
    """

    algorithm: str
    build_model: Callable[[Any, Any], Any]
    fleet_slots: Callable[[Any, int], Any] | None = None
    replay_buffer: bool = False


def main(argv: Sequence[str] | None = None, defaults: Mapping[str, Any] | None = None, prog: str = "python -m train.ppo") -> int:
    """Train PPO (see the module docstring); ``defaults`` and ``prog`` as :func:`parse_args`."""
    return train(parse_args(argv, defaults, prog), PPO_RECIPE)


def train(args: RecipeArgs, recipe: Recipe) -> int:
    """Train ``recipe`` with ``args`` into ``args.run_dir`` (or resume it there); see the module docstring.

    ``throughput.json`` gets, besides the agent-steps/s of training and of the env alone
    (measured before training), ``env_seconds`` (the wall time spent inside the training
    VecEnv's step and reset during ``learn``, :mod:`train.env_timer`), ``eval_seconds``
    (the periodic evaluations) and ``env_share`` = env_seconds / (training wall time -
    eval_seconds), the env's share of the time that is neither evaluation nor the env
    measurement (checkpoints included), all of this invocation (a resumed run: its own part).
    """
    run_dir = Path(args.run_dir)
    resume = last_checkpoint(run_dir) if args.resume else None
    if args.resume and resume is None:
        print(f"--resume: no checkpoint in {run_dir / 'checkpoints'}; starting a new run", file=sys.stderr)
    if resume is None and (run_dir / "evaluations.csv").exists():
        raise SystemExit(f"{run_dir} already holds a run: pass --resume to continue it or choose another --run-dir")
    import stable_baselines3  # after the checks above: a refused run is refused in a second, not after torch's import
    import torch

    torch.set_num_threads(args.torch_threads)
    wall_offset = 0.0
    if resume is not None:
        args = resumed_args(args, run_dir)
        wall_offset = _wall_time_at(run_dir / "evaluations.csv", resume[2])
    seeds = parse_seeds(args.eval_seeds)
    eval_seeds = seeds[: args.eval_episodes]
    run_dir.mkdir(parents=True, exist_ok=True)
    state_path = run_dir / "throughput.json"
    write_run_files(args, run_dir)
    per_slot = _n_vessels(args) if recipe.fleet_slots is not None else 1

    stages = curriculum_stages(args)
    start_steps = 0 if resume is None else resume[2]
    todo = [(name, end) for name, end in stages if end > start_steps] or stages[-1:]
    normalization = None if resume is None or resume[1] is None else str(resume[1])
    venv, _ = wrap_training_env(args, todo[0][0], set(seeds), start_steps, normalization, recipe.fleet_slots)
    # timed on an env of its own: the episodes it steps depend on the wall time, the training episodes must not
    timed = make_training_env(dataclasses.replace(args, scenario=todo[0][0]), set(seeds), start_steps)
    env_throughput = measure_env_throughput(timed, args.throughput_seconds)
    if resume is not None:
        model = getattr(stable_baselines3, recipe.algorithm).load(
            str(resume[0]), env=venv, device="cpu", tensorboard_log=str(run_dir / "tb")
        )
        buffer = resume[0].with_name(f"ckpt_replay_buffer_{resume[2]}_steps.pkl")
        if recipe.replay_buffer and buffer.is_file():
            model.load_replay_buffer(str(buffer))
        elif recipe.replay_buffer:
            print(f"--resume: no replay buffer {buffer.name}; the resumed run starts with an empty one", file=sys.stderr)
        print(f"resuming {run_dir} from {resume[0].name} ({start_steps} agent-steps)", file=sys.stderr)
    else:
        model = recipe.build_model(args, venv)

    callbacks, evaluation = make_callbacks(
        args, run_dir, eval_seeds, time.perf_counter(), wall_offset, per_slot, recipe.replay_buffer
    )
    env_seconds = 0.0
    start = time.perf_counter()
    for position, (scenario, stage_end) in enumerate(todo):
        if evaluation.out_of_time:
            print(f"--max-wall-time {args.max_wall_time:g} s reached: stopping before the stage {scenario}", file=sys.stderr)
            break
        if position > 0:  # the next stage: its episodes, the normalisation statistics carried over
            previous = venv
            env_seconds += previous.seconds
            venv, _ = wrap_training_env(
                args, scenario, set(seeds), model.num_timesteps * per_slot, model.get_vec_normalize_env(), recipe.fleet_slots
            )
            previous.close()
            model.set_env(venv)
        if len(stages) > 1:
            print(
                f"[curriculum] {scenario} up to {stage_end} agent-steps (from {model.num_timesteps * per_slot})", file=sys.stderr
            )
        remaining = stage_end - model.num_timesteps * per_slot
        if remaining > 0:
            model.learn(
                total_timesteps=-(-remaining // per_slot),
                callback=callbacks,
                progress_bar=args.progress_bar,
                reset_num_timesteps=resume is None and position == 0,
                tb_log_name=recipe.algorithm,
            )
    elapsed = time.perf_counter() - start
    if evaluation.out_of_time:
        print(f"--max-wall-time {args.max_wall_time:g} s reached: training stopped early", file=sys.stderr)
    env_seconds += venv.seconds
    model.save(str(run_dir / "final_model.zip"))
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        normalizer.save(str(run_dir / "final_vecnormalize.pkl"))
    agent_steps = model.num_timesteps * per_slot
    trained = agent_steps - start_steps
    learning = elapsed - evaluation.seconds
    summary = {
        "env": env_throughput,
        "training_agent_steps_per_s": trained / elapsed if elapsed > 0 else None,
        "num_timesteps": int(agent_steps),
        "wall_time_s": wall_offset + elapsed,
        "slots": venv.num_envs,
        "env_seconds": env_seconds,
        "eval_seconds": evaluation.seconds,
        "env_share": env_seconds / learning if learning > 0 else None,
    }
    state_path.write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"trained {trained} agent-steps in {elapsed:.0f} s ({summary['training_agent_steps_per_s'] or 0:.0f} agent-steps/s with "
        f"evaluation; env alone {env_throughput['agent_steps_per_s']:.0f}; {100 * (summary['env_share'] or 0):.0f} % of the "
        f"time outside evaluations in the env); model in {run_dir / 'final_model.zip'}",
        file=sys.stderr,
    )
    venv.close()
    return 0


def policy_kwargs(args: Args) -> dict[str, Any]:
    """SB3 ``policy_kwargs``: network sizes, initial log std and the observation fields shown to the networks."""
    kwargs: dict[str, Any] = {
        "net_arch": {"pi": list(args.net_arch), "vf": list(args.net_arch)},
        "log_std_init": args.log_std_init,
    }
    return kwargs | field_selection(args)


def field_selection(args: RecipeArgs) -> dict[str, Any]:
    """The ``policy_kwargs`` that show the networks only ``--policy-fields`` (none for ``all``)."""
    fields = tuple(args.policy_fields)
    if fields == ("auto",):
        fields = ("fleet",) if args.action_mode == "residual" else ("all",)
    if fields == ("all",):
        return {}
    from baselines.ppo_features import FLEET_FIELDS, FieldSelector
    from usv_formation_env.observation import observation_layout

    names = FLEET_FIELDS if fields == ("fleet",) else fields
    config = training_config(args)
    layout = observation_layout(config.env, include_nsb=args.action_mode == "residual")
    names = tuple(n for n in names if n in layout.names or not n.startswith("nsb_"))  # nsb_* only in residual mode
    return {"features_extractor_class": FieldSelector, "features_extractor_kwargs": {"indices": [layout.index(n) for n in names]}}


def build_model(args: Args, venv: Any) -> Any:
    """A new SB3 PPO model on ``venv``; in residual mode its initial mean action is exactly zero."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.utils import LinearSchedule, set_random_seed

    # Seed python, numpy and torch (the network and the action sampling) here; the training
    # episodes are seeded by the env (PPO(seed=...) would also reseed the VecEnv).
    set_random_seed(args.seed)
    model = PPO(
        "MlpPolicy",
        venv,
        learning_rate=args.learning_rate
        if args.final_learning_rate is None
        else LinearSchedule(args.learning_rate, args.final_learning_rate, 1.0),
        n_steps=args.n_steps,
        batch_size=args.batch_size,
        n_epochs=args.n_epochs,
        gamma=args.gamma,
        gae_lambda=args.gae_lambda,
        clip_range=args.clip_range,
        ent_coef=args.ent_coef,
        vf_coef=args.vf_coef,
        max_grad_norm=args.max_grad_norm,
        target_kl=args.target_kl,
        use_sde=args.use_sde,
        sde_sample_freq=args.sde_sample_freq,
        policy_kwargs=policy_kwargs(args),
        tensorboard_log=str(Path(args.run_dir) / "tb"),
        device="cpu",
        verbose=args.verbose,
    )
    if args.action_mode == "residual":
        zero_residual_init(model)
    return model


def zero_residual_init(model: Any) -> None:
    """Zero the actor's output layer: the mean action is exactly 0 (NSB) for every observation."""
    import torch

    with torch.no_grad():
        model.policy.action_net.weight.zero_()
        model.policy.action_net.bias.zero_()


PPO_RECIPE = Recipe(algorithm="PPO", build_model=build_model)
"""PPO with parameter sharing: one network for every vessel slot."""


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
