"""PPO on RLlib (its new API stack) over the ``usv_formation_v0`` task, one module shared by every vessel.

The ``rllib`` extra (``pip install -c constraints.txt -e ".[rllib]"``). Every vessel is an
agent of :class:`FleetMultiAgentEnv`, a thin RLlib ``MultiAgentEnv`` over the batched env
with a batch of one (the PettingZoo env's own core, its observations, actions and team
reward), and every agent maps to the one RLModule ``"shared"`` (parameter sharing, as the
SB3 recipes of :mod:`train.ppo`). Sampling runs on ``--num-env-runners`` Ray actors (0:
in the driver), each with one CPU; the learner runs in the driver.

Why our own env and not RLlib's ``ParallelPettingZooEnv`` around ``usv_formation_v0``: ours
draws the training episodes' seeds past the held-out evaluation seeds (the batched env's
``exclude_seeds``; the PettingZoo env has no such hook) and keeps the env runners' episodes
apart (:class:`FleetMultiAgentEnv`); it is not faster: the env alone ran 626-675 env-steps/s
against ``ParallelPettingZooEnv``'s 772-795 on a loaded machine, and RLlib's sampling
loop, not the env layer, sets the pace (docs/scale-out.md).

Action modes as :mod:`train.ppo`: ``velocity`` (from scratch) and ``residual`` (a
correction of NSB's command). In residual mode the policy head's mean layer starts at
zero (:class:`FleetPPOModule`), so the initial deterministic policy is NSB bit for bit,
and the state-independent log std starts at ``--log-std-init``. Observations are not
normalised (RLlib's filters would have to travel with the checkpoint); ``--policy-fields``
chooses what the networks see, as in :mod:`train.ppo`.

A run directory (default ``runs/rllib_{scenario}__{action_mode}__seed{seed}``) holds
``args.json`` and ``env_config.json`` (as :mod:`train.ppo`'s), ``checkpoints/iter_NNNNNN/``
(RLlib checkpoints, with ``progress.json``: the iteration, agent-steps and wall time;
``--resume`` continues from the newest), ``tb/`` (TensorBoard: every scalar of RLlib's
results, the episodes' metrics among them), ``evaluations.csv`` (deterministic held-out
evaluations with NSB on the same seeds, :data:`train.ppo.EVAL_COLUMNS`),
``throughput.json`` (``training_agent_steps_per_s`` and ``training_env_steps_per_s`` over
the training wall time, evaluations included, ``eval_seconds``, ``sampling_env_steps_per_s``
from RLlib's sampling timer, ``env``: the env alone) and, at the end, the checkpoint ``final/``, which
``usv-formation evaluate --policy rllib:RUN_DIR`` loads (:mod:`baselines.rllib`).

The episodes' metrics of our infos (collisions, collision episodes, formation and
barycenter errors, success, return) are logged through RLlib's metrics logger under
``env_runners/usv/`` (:class:`EpisodeMetrics`) and printed in the progress line of every
iteration. Budgets and frequencies count agent-steps (vessel decisions), as every recipe
of ``train/``.

Usage::

    python -m train.rllib --action-mode residual --scenario paper2006 --num-env-runners 2
    python -m train.rllib --action-mode residual --scenario paper2006 --resume        # after an interruption
    python -m train.rllib ... --address 127.0.0.1:6379                                 # a running cluster
    tensorboard --logdir runs
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

# Ray reads this when it is imported, not when a cluster starts: a local instance and the nodes this process starts
# bind to 127.0.0.1 unless the environment says otherwise (a multi-machine cluster needs 1: docs/scale-out.md).
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")

from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import DefaultPPOTorchRLModule
from ray.rllib.callbacks.callbacks import RLlibCallback
from ray.rllib.env.multi_agent_env import MultiAgentEnv

from train.ppo import (
    append_evaluations,
    field_selection,
    option,
    parse_args,
    parse_seeds,
    run_episodes,
    scenario_config,
    scenario_overrides,
    summarize,
    training_config,
    tuple_fields,
    write_run_files,
)

__all__ = ["MODULE_ID", "Args", "EpisodeMetrics", "FleetMultiAgentEnv", "FleetPPOModule", "build_config", "main", "train"]

MODULE_ID = "shared"
"""The one RLModule every vessel maps to."""

EPISODE_METRICS = ("return", "collisions", "formation_error_m", "barycenter_error_m", "success")
"""Metrics of the infos (``infos[agent]["metrics"]`` at an episode's last step) logged per episode."""

FINAL_CHECKPOINT = "final"
"""The run's last checkpoint, under the run directory."""


@dataclass
class Args:
    """Arguments of the RLlib recipe (each is a ``--flag``; ``python -m train.rllib --help``)."""

    MODE_DEFAULTS: ClassVar[dict[str, dict[str, Any]]] = {
        "policy_fields": {"residual": ("fleet",), "velocity": ("all",)},
        "log_std_init": {"residual": -1.5, "velocity": -0.5},
    }
    RUN_NAME: ClassVar[str] = "rllib_{scenario}__{action_mode}__seed{seed}"

    scenario: str = option("paper2006", "training scenario (a registered name, e.g. paper2006 or a ladder rung: funnel)")
    action_mode: str = option("residual", "velocity (from scratch) or residual (over NSB)")
    total_timesteps: int = option(2_000_000, "training budget in agent-steps (vessel decisions)")
    seed: int = option(0, "seed of the training episodes (env runner k starts at seed + k), the networks and the sampling")
    max_time: float | None = option(None, "override of the training missions' length, s (default: the scenario's)")
    eval_max_time: float | None = option(None, "override of the evaluation missions' length, s (default: the scenario's)")
    set: tuple[str, ...] = option((), "config overrides KEY=VALUE of the training and evaluation scenarios, as the CLI's --set")
    policy_fields: tuple[str, ...] = option(
        ("auto",), "observation fields the networks see: all, fleet or field names (auto: fleet in residual mode, else all)"
    )
    num_env_runners: int = option(1, "Ray actors that sample episodes, one CPU each (0: sample in the driver)")
    num_envs_per_env_runner: int = option(1, "episodes each env runner steps together (a vector of envs)")
    address: str | None = option(
        None, "address of a running Ray cluster to attach to, e.g. 127.0.0.1:6379 or auto (default: start a local one)"
    )
    train_batch_size: int = option(16_384, "agent-steps per training iteration (RLlib's train batch, counted in agent-steps)")
    minibatch_size: int = option(4_096, "agent-steps per gradient step")
    num_epochs: int = option(4, "passes over each training batch")
    learning_rate: float = option(1e-4)
    gamma: float = option(0.9, "discount per step (0.9: a 1 s horizon, as the SB3 residual recipe)")
    gae_lambda: float = option(1.0, "GAE lambda (1: Monte-Carlo advantages)")
    clip_range: float = option(0.1, "PPO's clip parameter")
    vf_clip: float = option(10.0, "clip of the value function's loss")
    ent_coef: float = option(0.0)
    max_grad_norm: float = option(0.5)
    net_arch: tuple[int, ...] = option((64, 64), "hidden layers of the actor and of the critic (separate networks)")
    log_std_init: float | None = option(None, "initial log std of the Gaussian (default: -1.5 residual, -0.5 velocity)")
    eval_scenarios: tuple[str, ...] = option(("paper2006",), "scenarios of the periodic evaluation")
    eval_seeds: str = option("100000-100199", "held-out episode seeds; training never uses them")
    eval_episodes: int = option(32, "episodes per scenario in each periodic evaluation (the first of --eval-seeds)")
    eval_freq: int = option(500_000, "agent-steps between periodic evaluations (0: only at the start and the end)")
    checkpoint_freq: int = option(500_000, "agent-steps between checkpoints")
    run_dir: str | None = option(None, "default: runs/rllib_{scenario}__{action_mode}__seed{seed}")
    resume: bool = option(False, "continue the run in --run-dir from its newest checkpoint")
    progress_bar: bool = option(True, "a progress line per training iteration on stderr")
    max_wall_time: float | None = option(
        None, "stop at the first iteration that ends past this training wall time, s (evaluations included; default: none)"
    )
    torch_threads: int = option(1, "torch intra-op threads of the driver (the learner; Ray gives each env runner one)")
    throughput_seconds: float = option(3.0, "how long to time the env alone before training (throughput.json; 0: not timed)")


# --------------------------------------------------------------------------- the env
class FleetMultiAgentEnv(MultiAgentEnv):
    """The ``usv_formation_v0`` task as an RLlib ``MultiAgentEnv``: agents ``usv_0`` ... ``usv_{n-1}``.

    Built from ``env_config`` (a mapping): ``scenario``, ``overrides`` (keyword overrides of
    ``make_config``, e.g. ``{"max_time": 400.0}``), ``settings`` (``KEY=VALUE`` config
    changes), ``action_mode``, ``exclude_seeds`` (episode seeds never to run) and
    ``fields`` (observation indices the agents see; None: all). It steps a
    :class:`~usv_formation_env.batched.BatchedFleetEnv` of one episode: the observations
    (float32, (len(fields),) per agent), the [-1, 1] actions (2,) per agent and the team
    reward of the PettingZoo env. Every agent receives the same reward and the same info
    ``{"metrics": {...}}`` (the env's running metrics); all end together
    (``"__all__"``). ``reset(seed=s)`` starts the episode of seed s; ``reset()`` the next
    seed of the generator seeded by the last seed, skipping ``exclude_seeds``.

    Built by RLlib (``env_config`` an ``EnvContext``), the env of env runner k offsets
    every seed by ``k * RUNNER_SEED_STRIDE``: RLlib seeds the i-th env of runner k with
    ``seed + k + i``, so runner k's env i + 1 and runner k + 1's env i would otherwise
    play the same episodes.
    """

    RUNNER_SEED_STRIDE: ClassVar[int] = 1_000_003

    def __init__(self, env_config: Mapping[str, Any] | None = None) -> None:
        import usv_formation_env as usv

        super().__init__()
        settings = dict(env_config or {})
        config = scenario_config(
            settings.get("scenario", "paper2006"), dict(settings.get("overrides", {})), settings.get("settings", ())
        )
        self.seed_offset = int(getattr(env_config, "worker_index", 0)) * self.RUNNER_SEED_STRIDE
        self.batch = usv.batched_env(
            config=config,
            num_envs=1,
            action_mode=settings.get("action_mode", "residual"),
            exclude_seeds=settings.get("exclude_seeds", ()),
            autoreset=False,
        )
        layout = self.batch.observation_layout
        fields = settings.get("fields")
        self.fields = np.arange(layout.size) if fields is None else np.asarray(fields, dtype=np.intp)
        self.possible_agents = [f"usv_{i}" for i in range(self.batch.n_vessels)]
        self.agents = list(self.possible_agents)
        low, high = layout.low[self.fields].astype(np.float32), layout.high[self.fields].astype(np.float32)
        self.observation_spaces = {a: spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for a in self.possible_agents}

    def _observations(self, observations: np.ndarray) -> dict[str, np.ndarray]:
        return dict(zip(self.possible_agents, observations[0][:, self.fields]))

    def _infos(self, infos: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
        info = {"metrics": {name: float(value[0]) for name, value in infos["metrics"].items()}}
        return dict.fromkeys(self.possible_agents, info)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        observations = self.batch.reset(seed=None if seed is None else seed + self.seed_offset)
        self.agents = list(self.possible_agents)
        return self._observations(observations), self._infos(self.batch.reset_infos)

    def step(self, action_dict: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        actions = np.stack([np.asarray(action_dict[a], dtype=np.float32) for a in self.possible_agents])[None]
        observations, reward, terminated, truncated, infos = self.batch.step(actions)
        done_terminated, done_truncated = bool(terminated[0]), bool(truncated[0])
        if done_terminated or done_truncated:
            self.agents = []
        rewards = dict.fromkeys(self.possible_agents, float(reward[0]))
        terminateds = dict.fromkeys(self.possible_agents, done_terminated) | {"__all__": done_terminated}
        truncateds = dict.fromkeys(self.possible_agents, done_truncated) | {"__all__": done_truncated}
        return self._observations(observations), rewards, terminateds, truncateds, self._infos(infos)


def env_config(args: Args, heldout: Sequence[int]) -> dict[str, Any]:
    """The ``env_config`` of the training episodes of ``args`` (:class:`FleetMultiAgentEnv`)."""
    return {
        "scenario": args.scenario,
        "overrides": scenario_overrides(args),
        "settings": list(args.set),
        "action_mode": args.action_mode,
        "exclude_seeds": sorted(heldout),
        "fields": observation_fields(args)[1],
    }


def measure_env_throughput(env: MultiAgentEnv, seconds: float) -> dict[str, float]:
    """Agent-steps/s and env-steps/s of a ``MultiAgentEnv`` alone, zero actions (NSB itself in residual mode), resets included."""
    zeros = {a: np.zeros(2, dtype=np.float32) for a in env.possible_agents}
    env.reset(seed=0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminateds, truncateds, _ = env.step(zeros)
        steps += 1
        if terminateds["__all__"] or truncateds["__all__"]:
            env.reset()
    elapsed = time.perf_counter() - start
    n = len(env.possible_agents)
    return {"agent_steps_per_s": steps * n / elapsed, "env_steps_per_s": steps / elapsed, "agents": n}


# --------------------------------------------------------------------------- the module and the metrics
class FleetPPOModule(DefaultPPOTorchRLModule):
    """RLlib's default PPO module (separate actor and critic MLPs, a state-independent log std) with our initialisation.

    ``model_config`` keys beyond RLlib's: ``log_std_init`` (the initial log std of every
    action dimension) and ``zero_mean`` (True: the last layer of the mean is zero, so the
    deterministic action is exactly 0 for every observation: in residual mode, NSB).
    """

    def setup(self) -> None:
        import torch

        super().setup()
        with torch.no_grad():
            self.pi.log_std.fill_(float(self.model_config.get("log_std_init", 0.0)))
            if self.model_config.get("zero_mean", False):
                last = [m for m in self.pi.net.modules() if isinstance(m, torch.nn.Linear)][-1]
                last.weight.zero_()
                last.bias.zero_()


class EpisodeMetrics(RLlibCallback):
    """Logs :data:`EPISODE_METRICS` of every finished episode (its last infos) through RLlib's metrics logger.

    Under ``env_runners/usv/<metric>``, and ``collision_episode`` (1 if the episode had a
    collision): in the results of an iteration, the means over the episodes that ended in
    it (NaN when none did; the progress line then prints ``-``).
    """

    def on_episode_end(self, *, episode: Any, metrics_logger: Any = None, **kwargs: Any) -> None:
        infos = episode.get_infos(-1)
        metrics = next(iter(infos.values()))["metrics"]
        for name in EPISODE_METRICS:
            metrics_logger.log_value(("usv", name), float(metrics[name]), reduce="mean")
        metrics_logger.log_value(("usv", "collision_episode"), float(metrics["collisions"] > 0), reduce="mean")


def _shared_module(agent_id: Any, episode: Any = None, **kwargs: Any) -> str:
    return MODULE_ID


def module_spec(args: Args) -> Any:
    """The ``RLModuleSpec`` of the shared module: :class:`FleetPPOModule` with ``--net-arch`` and ``--log-std-init``,
    the mean's last layer zero in residual mode."""
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    model_config = {
        "fcnet_hiddens": list(args.net_arch),
        "fcnet_activation": "tanh",
        "vf_share_layers": False,
        "free_log_std": True,
        "log_std_init": args.log_std_init,
        "zero_mean": args.action_mode == "residual",
    }
    return RLModuleSpec(module_class=FleetPPOModule, model_config=model_config)


def build_config(args: Args, heldout: Sequence[int]) -> Any:
    """The ``PPOConfig`` of ``args``: one shared module (:func:`module_spec`), :class:`EpisodeMetrics`, one CPU per env runner."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec

    return (
        PPOConfig()
        .environment(env=FleetMultiAgentEnv, env_config=env_config(args, heldout), disable_env_checking=True)
        .framework("torch", torch_compile_learner=False)
        .env_runners(
            num_env_runners=args.num_env_runners,
            num_envs_per_env_runner=args.num_envs_per_env_runner,
            num_cpus_per_env_runner=1,
            rollout_fragment_length="auto",
        )
        .learners(num_learners=0)
        .multi_agent(policies={MODULE_ID}, policy_mapping_fn=_shared_module, count_steps_by="agent_steps")
        .rl_module(rl_module_spec=MultiRLModuleSpec(rl_module_specs={MODULE_ID: module_spec(args)}))
        .training(
            lr=args.learning_rate,
            gamma=args.gamma,
            lambda_=args.gae_lambda,
            clip_param=args.clip_range,
            vf_clip_param=args.vf_clip,
            entropy_coeff=args.ent_coef,
            grad_clip=args.max_grad_norm,
            use_kl_loss=False,
            train_batch_size_per_learner=args.train_batch_size,
            minibatch_size=args.minibatch_size,
            num_epochs=args.num_epochs,
        )
        .callbacks(EpisodeMetrics)
        .debugging(seed=args.seed)
    )


# --------------------------------------------------------------------------- the training loop
def parse(argv: Sequence[str] | None = None) -> Args:
    """Parse ``--flag value`` pairs into :class:`Args` (as :func:`train.ppo.parse_args`)."""
    return parse_args(argv, prog="python -m train.rllib", args_type=Args)


def newest_checkpoint(run_dir: Path) -> Path | None:
    """The newest ``checkpoints/iter_NNNNNN`` of the run that has its ``progress.json``, or None."""
    found = [
        p
        for p in (run_dir / "checkpoints").glob("iter_*")
        if re.fullmatch(r"iter_\d+", p.name) and (p / "progress.json").is_file()
    ]
    return max(found, key=lambda p: int(p.name.removeprefix("iter_")), default=None)


RESUME_OVERRIDES = (
    "total_timesteps", "max_wall_time", "resume", "progress_bar", "eval_freq", "checkpoint_freq", "address", "num_env_runners",
    "run_dir",
)  # fmt: skip
"""Arguments a resumed run takes from its command line; all others come from the run's ``args.json`` (``run_dir``: a
run moved or copied elsewhere continues where it is, and its ``args.json`` says so)."""


def stored_args(run_dir: Path) -> Args:
    """The arguments of the run in ``run_dir`` (its ``args.json``)."""
    stored = json.loads((Path(run_dir) / "args.json").read_text())
    for name in tuple_fields(Args):
        stored[name] = tuple(stored[name])
    return Args(**stored)


def resumed_args(args: Args, run_dir: Path) -> Args:
    """The stored arguments of the run in ``run_dir`` with :data:`RESUME_OVERRIDES` from ``args``."""
    return dataclasses.replace(stored_args(run_dir), **{name: getattr(args, name) for name in RESUME_OVERRIDES})


def observation_fields(args: Args) -> tuple[int, list[int] | None]:
    """(the size of the env's observation, the indices of the fields the module sees or None for all) of a run."""
    from usv_formation_env.observation import observation_layout

    selection = field_selection(args)
    size = observation_layout(training_config(args).env, include_nsb=args.action_mode == "residual").size
    return size, selection["features_extractor_kwargs"]["indices"] if selection else None


def _flat_scalars(results: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    """The finite scalar entries of RLlib's nested results, keyed ``a/b/c``."""
    out: dict[str, float] = {}
    for key, value in results.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out |= _flat_scalars(value, name + "/")
        elif isinstance(value, int | float | np.number) and not isinstance(value, bool) and np.isfinite(value):
            out[name] = float(value)
    return out


def _start_ray(args: Args) -> None:
    import ray

    if args.address is not None:
        ray.init(address=args.address, log_to_driver=False)
        return
    # address="local": a local instance of our own even where RAY_ADDRESS names another (a parent's cluster)
    ray.init(address="local", num_cpus=max(args.num_env_runners, 1) + 1, include_dashboard=False, log_to_driver=False)


def evaluate_module(module: Any, args: Args, seeds: Sequence[int], fields: Sequence[int] | None) -> list[dict[str, Any]]:
    """Rows of ``evaluations.csv`` (without ``timesteps`` and ``wall_time_s``): the module's deterministic policy and NSB
    on ``seeds`` of every ``--eval-scenarios``, the episodes stepped as one batch (:func:`train.ppo.run_episodes`)."""
    from baselines.rllib import module_actions

    def act(observations: np.ndarray) -> np.ndarray:
        return module_actions(module, observations if fields is None else observations[..., fields])

    overrides = scenario_overrides(args, evaluation=True)
    rows = []
    for scenario in args.eval_scenarios:
        learned = run_episodes(act, scenario, args.action_mode, seeds, overrides, args.set)
        reference = run_episodes(None, scenario, args.action_mode, seeds, overrides, args.set)
        stats, nsb = summarize(learned), summarize(reference)
        rows.append(
            {"scenario": scenario, **stats, "nsb_mean_return": nsb["mean_return"], "nsb_mean_collisions": nsb["mean_collisions"]}
        )
        hits = [sum(e["collisions"] > 0 for e in episodes) for episodes in (learned, reference)]
        print(
            f"[eval] {scenario}, {len(seeds)} episodes: return {stats['mean_return']:.2f} (NSB {nsb['mean_return']:.2f}), "
            f"collisions {stats['mean_collisions']:.2f} (NSB {nsb['mean_collisions']:.2f}), episodes with a collision "
            f"{hits[0]} (NSB {hits[1]})",
            file=sys.stderr,
            flush=True,
        )
    return rows


def sampled_env_steps(runners: Mapping[str, Any], lifetime: float | None, batch_env_steps: int) -> int:
    """Env-steps sampled in an iteration, from RLlib's env-runner results.

    RLlib's per-iteration ``num_env_steps_sampled`` can come back NaN (seen in an iteration
    after the first episodes ended); then the growth of ``num_env_steps_sampled_lifetime``
    since the last iteration (``lifetime``) counts, and without either the train batch
    (``batch_env_steps``, what an iteration samples at least).
    """
    value = runners.get("num_env_steps_sampled", float("nan"))
    if np.isfinite(value):
        return int(value)
    now = runners.get("num_env_steps_sampled_lifetime", float("nan"))
    if lifetime is not None and np.isfinite(now) and np.isfinite(lifetime):
        return int(now - lifetime)
    return batch_env_steps


def progress_line(
    progress: Mapping[str, Any], agent_steps_per_s: float, sampling_env_steps_per_s: float, runners: Mapping[str, Any]
) -> str:
    """The line printed after a training iteration: steps, throughput and the episode metrics of :class:`EpisodeMetrics`."""
    usv = runners.get("usv", {})

    def value(name: str, digits: int = 2) -> str:
        return f"{usv[name]:.{digits}f}" if np.isfinite(usv.get(name, float("nan"))) else "-"

    return (
        f"[iter {progress['iteration']}] {progress['agent_steps']} agent-steps, {agent_steps_per_s:.0f} agent-steps/s "
        f"({sampling_env_steps_per_s:.0f} env-steps/s sampling); episodes: return {value('return')}, collisions "
        f"{value('collisions')} (episodes with one {value('collision_episode')}), formation error {value('formation_error_m')} m, "
        f"barycenter error {value('barycenter_error_m')} m, success {value('success')}"
    )


def train(args: Args) -> int:
    """Train (or resume) the run of ``args`` into ``args.run_dir``; see the module docstring."""
    import ray
    import torch
    from torch.utils.tensorboard import SummaryWriter

    torch.set_num_threads(args.torch_threads)
    run_dir = Path(args.run_dir).resolve()
    checkpoint = newest_checkpoint(run_dir) if args.resume else None
    if args.resume and checkpoint is None:
        print(f"--resume: no checkpoint in {run_dir / 'checkpoints'}; starting a new run", file=sys.stderr)
    if checkpoint is None and (run_dir / "evaluations.csv").exists():
        raise SystemExit(f"{run_dir} already holds a run: pass --resume to continue it or choose another --run-dir")
    progress = {"iteration": 0, "agent_steps": 0, "wall_time_s": 0.0}
    if checkpoint is not None:
        args = resumed_args(args, run_dir)
        progress = json.loads((checkpoint / "progress.json").read_text())
    seeds = parse_seeds(args.eval_seeds)
    eval_seeds = seeds[: args.eval_episodes]
    run_dir.mkdir(parents=True, exist_ok=True)
    write_run_files(args, run_dir)
    n_vessels = training_config(args).n_vessels
    config = build_config(args, seeds)
    fields = config.env_config["fields"]
    env_alone = None
    if args.throughput_seconds > 0:
        env_alone = measure_env_throughput(FleetMultiAgentEnv(config.env_config), args.throughput_seconds)

    _start_ray(args)
    writer = SummaryWriter(str(run_dir / "tb"))
    try:
        algo = config.build_algo()
        if checkpoint is not None:
            algo.restore_from_path(str(checkpoint))
            print(f"resuming {run_dir} from {checkpoint.name} ({progress['agent_steps']} agent-steps)", file=sys.stderr)
        eval_csv = run_dir / "evaluations.csv"
        start, trained, sampling, wall_offset = time.perf_counter(), 0, 0.0, progress["wall_time_s"]

        def wall() -> float:
            return wall_offset + time.perf_counter() - start

        last_eval = last_checkpoint = progress["agent_steps"]

        eval_seconds = 0.0

        def evaluate() -> None:
            nonlocal eval_seconds
            began = time.perf_counter()
            rows = evaluate_module(algo.get_module(MODULE_ID), args, eval_seeds, fields)
            eval_seconds += time.perf_counter() - began
            stamp = {"timesteps": progress["agent_steps"], "wall_time_s": round(wall(), 1)}
            append_evaluations(eval_csv, [stamp | row for row in rows])

        def save(path: Path) -> None:
            algo.save_to_path(str(path))
            (path / "progress.json").write_text(json.dumps(progress | {"wall_time_s": wall()}, indent=2) + "\n")

        lifetime = None
        if checkpoint is None:
            evaluate()
        while progress["agent_steps"] < args.total_timesteps and (args.max_wall_time is None or wall() < args.max_wall_time):
            results = algo.train()
            runners = results.get("env_runners", {})
            env_steps = sampled_env_steps(runners, lifetime, args.train_batch_size // n_vessels)
            lifetime = runners.get("num_env_steps_sampled_lifetime", lifetime)
            sampling += float(results.get("timers", {}).get("env_runner_sampling_timer", 0.0))
            progress["iteration"] += 1
            progress["agent_steps"] += env_steps * n_vessels
            trained += env_steps * n_vessels
            for name, value in _flat_scalars(results).items():
                writer.add_scalar(name, value, progress["agent_steps"])
            if args.progress_bar:
                print(
                    progress_line(
                        progress, trained / (time.perf_counter() - start), trained / n_vessels / max(sampling, 1e-9), runners
                    ),
                    file=sys.stderr,
                    flush=True,
                )
            if args.eval_freq > 0 and progress["agent_steps"] - last_eval >= args.eval_freq:
                evaluate()
                last_eval = progress["agent_steps"]
            if progress["agent_steps"] - last_checkpoint >= args.checkpoint_freq:
                save(run_dir / "checkpoints" / f"iter_{progress['iteration']:06d}")
                last_checkpoint = progress["agent_steps"]
        if last_eval != progress["agent_steps"]:
            evaluate()
        save(run_dir / FINAL_CHECKPOINT)
        elapsed = time.perf_counter() - start
        summary = {
            "env": env_alone,
            "training_agent_steps_per_s": trained / elapsed if elapsed > 0 else None,
            "training_env_steps_per_s": trained / n_vessels / elapsed if elapsed > 0 else None,
            "eval_seconds": eval_seconds,
            "sampling_seconds": sampling,
            "sampling_env_steps_per_s": trained / n_vessels / sampling if sampling > 0 else None,
            "num_timesteps": int(progress["agent_steps"]),
            "wall_time_s": wall(),
            "num_env_runners": args.num_env_runners,
            "num_envs_per_env_runner": args.num_envs_per_env_runner,
        }
        (run_dir / "throughput.json").write_text(json.dumps(summary, indent=2) + "\n")
        print(
            f"trained {trained} agent-steps in {elapsed:.0f} s ({summary['training_agent_steps_per_s'] or 0:.0f} agent-steps/s with "
            f"evaluation); checkpoint in {run_dir / FINAL_CHECKPOINT}",
            file=sys.stderr,
        )
        algo.stop()
    finally:
        writer.close()
        ray.shutdown()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Train PPO on RLlib (see the module docstring)."""
    return train(parse(argv))


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
