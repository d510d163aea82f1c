"""A leaderboard of learners beside the scripted references: a grid of scenarios x learners x training seeds.

Every cell of the grid, a (scenario, learner, training seed), trains the learner's recipe
(:data:`train.learners.LEARNERS`: ``python -m MODULE *flags ...``) in a subprocess into
``OUT/cells/<scenario>__<learner>__seed<k>/``, with the same budget of agent-steps for every
learner, and its saved model is then scored by :func:`usv_formation_env.evaluation.evaluate`
(the code of ``usv-formation evaluate --batched``: one episode per seed, all the seeds
stepped as one batch of the env core, with the metrics of the one-at-a-time path) on
held-out episode seeds that no training episode uses. The scripted references
(:data:`train.learners.SCRIPTED`: NSB, Motor Schema, random) are scored on the same seeds of
every scenario. A learned policy is scored in the env settings it was trained with (its
run's ``--set``, e.g. ``env.action_frame=heading``, which changes how its actions are read,
not the mission); the scripted ones in the scenario's own.

The grid is resumable: a cell whose ``cell.json`` exists is reused (its evaluation, model
and logs are kept); a cell interrupted in training resumes from its last checkpoint (the
recipe's ``--resume``); a cell interrupted before its first checkpoint starts again.
``--cells PATTERN ...`` computes only the matching cells, so a grid is computed over several
sittings; every run writes the report over all the cells of the grid finished so far and
lists the missing ones (``--no-train`` only reports).

Scores
------
The normalised score of a return R on scenario s is ``(R - R_random) / (R_nsb - R_random)``
with R_random and R_nsb the random policy's and NSB's mean returns over the held-out seeds of
s: 0 is the random policy, 1 is NSB, on every scenario, so scenarios can be aggregated. A
cell's score is that of its mean return over the held-out episodes. Per policy, over the
grid's scenarios x training seeds (:mod:`train.stats`): the interquartile mean (IQM) and the
mean of the cells' scores with 95 % stratified bootstrap intervals (rliable), over the
training seeds that have finished every scenario; a scripted policy has one run per scenario.
Beside them, over the same episodes: ``collision_rate`` (the fraction of episodes with at
least one collision), ``success_rate``, ``final_formation_error_m`` and
``final_barycenter_error_m`` (each episode's mean over its last 10 s, then the mean over the
episodes, m). Per cell: agent-steps, training wall time, training agent-steps/s, and the
share of the training time spent in the env (``env_share`` of the recipe's
``throughput.json``, "-" where a recipe does not measure it).

Outputs in ``OUT``
------------------
- ``cells/NAME/``: the recipe's run directory (model, ``evaluations.csv``, ``throughput.json``,
  TensorBoard logs, checkpoints), ``train.log`` (the recipe's output) and ``cell.json`` (the
  cell's evaluation, per episode, its learning curve and its training figures: the report
  reads only these and ``scripted/``);
- ``scripted/SCENARIO.json``: the scripted references' episodes on the held-out seeds;
- ``leaderboard.json``: ``{"policies": {NAME: {"normalized_score": {"iqm", "mean", "ci95":
  {"iqm": [lo, hi], "mean": [lo, hi]}}, "collision_rate", ...}}, "scenarios": {...},
  "cells": {...}, "grid": {...}, "machine": {...}}``;
- ``leaderboard.md``: the tables and the command that rebuilds them;
- ``learning_curves.png`` (normalised held-out score against agent-steps from each cell's
  periodic evaluations, mean and range over the training seeds, NSB at 1) and
  ``performance_profile.png`` (rliable's score distributions).

Usage::

    python -m train.leaderboard --quick --out runs/leaderboard_quick        # a tiny grid, a couple of minutes
    python -m train.leaderboard --scenarios open_water transit funnel paper2006 --seeds 0 1 2 \\
        --budget 1000000 --out runs/leaderboard
    python -m train.leaderboard ... --cells 'open_water__*' '*__seed2'         # a part of the grid
    python -m train.leaderboard ... -- --num-envs 16                          # flags after -- go to every recipe
    python -m train.leaderboard ... --ray [--address HOST:PORT]                # the cells as Ray Tune trials (rllib extra)

With ``--ray`` (:func:`run_grid_ray`, docs/scale-out.md) the cells to compute run as Ray Tune
trials, one per cell with ``--cpus-per-trial`` CPUs, on a local Ray instance or the cluster
at ``--address``; a failed trial is retried ``--max-failures`` times and the report is the
same. Without it nothing imports Ray.
"""

from __future__ import annotations

import argparse
import dataclasses
import fnmatch
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from train.learners import LEARNERS, SCRIPTED, get_learner
from train.ppo import option
from train.stats import interval_estimates, normalized_score, performance_profiles

REPO = Path(__file__).resolve().parents[1]
"""The checkout whose recipes the cells run (``python -m MODULE`` from here)."""

DEFAULT_SCENARIOS = ("open_water", "transit", "funnel", "paper2006")
"""Three rungs of the learning ladder and the paper's case study."""

CELL_FILE = "cell.json"
"""A finished cell's evaluation, curve and training figures, in its directory."""


@dataclass(frozen=True, kw_only=True)
class Args:
    """Arguments of the leaderboard (each is a ``--flag``; ``python -m train.leaderboard --help``)."""

    scenarios: tuple[str, ...] = option(DEFAULT_SCENARIOS, "scenarios of the grid (registered names)")
    learners: tuple[str, ...] = option(
        tuple(LEARNERS),
        "learners of the grid (names in train/learners.py; EXTRA_LEARNERS' rllib_residual_ppo needs the rllib extra)",
    )
    seeds: tuple[int, ...] = option((0, 1, 2), "training seeds of every scenario and learner (at least 3 for a published grid)")
    budget: int = option(
        1_000_000, "training agent-steps of every cell (the recipes' --total-timesteps), the same for every learner"
    )
    eval_episodes: int = option(32, "held-out episodes per scenario and policy")
    eval_seed: int = option(200_000, "first held-out episode seed (consecutive); no training episode uses them")
    eval_points: int = option(10, "periodic held-out evaluations per training run, the points of the learning curves")
    max_time: float | None = option(
        None, "mission length of training and evaluation, s (default: each scenario's); short missions are for --quick"
    )
    torch_threads: int = option(
        1, "torch threads of every training run, and torch and numba threads of the evaluations (limit_threads)"
    )
    throughput_seconds: float = option(
        0.0,
        "the recipes' --throughput-seconds (timing the env alone before training); 0: not timed, because the "
        "recipes time it on the training env itself for a wall-clock number of steps, which changes the training "
        "episodes that follow, so a retrained cell would not reproduce",
    )
    cells: tuple[str, ...] = option(
        (), "compute only the cells whose names match one of these patterns (fnmatch, e.g. 'open_water__*' '*__seed2')"
    )
    train: bool = option(True, "train the selected cells; --no-train reports the finished cells and trains none")
    bootstrap_reps: int = option(2_000, "replicates of the stratified bootstrap (intervals and performance-profile bands)")
    bootstrap_seed: int = option(0, "seed of the bootstrap's draws")
    out: str = option("runs/leaderboard", "output directory")
    quick: bool = option(
        False, "a tiny grid for CI (QUICK's values as defaults): 1 scenario, 2 learners, 2 seeds, seconds per cell"
    )
    ray: bool = option(
        False,
        "run the cells to compute as Ray Tune trials, one per cell, on a local Ray cluster or the one at --address "
        "(rllib extra); the report is the same",
    )
    address: str | None = option(None, "with --ray: the address of a running Ray cluster (default: start a local one)")
    cpus_per_trial: float = option(
        1.0, "with --ray: CPUs each trial reserves (a recipe's training with --torch-threads 1 and its evaluation use one)"
    )
    max_failures: int = option(1, "with --ray: times a failed trial is retried (it resumes from its last checkpoint)")
    recipe_flags: tuple[str, ...] = option((), "the flags after --, added to every recipe's command line")


QUICK = {
    "scenarios": ("open_water",),
    "learners": ("ppo", "residual_ppo"),
    "seeds": (0, 1),
    "budget": 512,
    "eval_episodes": 4,
    "eval_points": 2,
    "max_time": 5.0,
    "bootstrap_reps": 500,
    "recipe_flags": ("--num-envs", "1", "--n-steps", "32", "--batch-size", "128", "--n-epochs", "1"),
}
"""The defaults of ``--quick``: 512 agent-steps (two rollouts of one 8-vessel episode) per cell, 5 s missions."""


# --------------------------------------------------------------------------- arguments
def parse_args(argv: Sequence[str] | None = None) -> Args:
    """Parse ``--flag value`` pairs into :class:`Args`; the arguments after ``--`` become ``recipe_flags``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    own, recipe = (argv[: argv.index("--")], argv[argv.index("--") + 1 :]) if "--" in argv else (argv, [])
    defaults = {f.name: f.default for f in dataclasses.fields(Args)}
    if "--quick" in own:
        defaults.update(QUICK)
    parser = argparse.ArgumentParser(
        prog="python -m train.leaderboard",
        description=__doc__.split("\n\n")[0],
        epilog="Flags after -- go to every recipe, e.g. -- --num-envs 16.",
    )
    for f in dataclasses.fields(Args):
        if f.name == "recipe_flags":
            continue
        flag, kind, default = "--" + f.name.replace("_", "-"), str(f.type), defaults[f.name]
        text = f"{f.metadata['help']} (default: {default})"
        if kind == "bool":
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=text)
        elif kind.startswith("tuple"):
            parser.add_argument(flag, nargs="+", type=int if "int" in kind else str, default=default, help=text)
        else:
            parser.add_argument(
                flag, type=float if "float" in kind else int if "int" in kind else str, default=default, help=text
            )
    values = vars(parser.parse_args(own))
    values = {name: tuple(v) if isinstance(v, list) else v for name, v in values.items()}
    args = Args(**values, recipe_flags=tuple(recipe) or defaults["recipe_flags"])
    try:
        check_args(args)
    except ValueError as error:
        parser.error(str(error))
    return args


def check_args(args: Args) -> None:
    """ValueError naming the first bad argument of ``args`` and what is allowed."""
    from usv_formation_env.scenarios import SCENARIOS

    for name in args.scenarios:
        if name not in SCENARIOS:
            raise ValueError(f"--scenarios: unknown scenario {name!r}; registered: {', '.join(SCENARIOS)}")
    for name in args.learners:
        get_learner(name)
    for flag, values in (("--scenarios", args.scenarios), ("--learners", args.learners), ("--seeds", args.seeds)):
        if not values or len(set(values)) != len(values):
            raise ValueError(f"{flag}={list(values)} must name at least one value, none twice")
    if min(args.seeds) < 0:
        raise ValueError(f"--seeds={list(args.seeds)} must be non-negative")
    for flag, value in (("--budget", args.budget), ("--eval-episodes", args.eval_episodes), ("--eval-points", args.eval_points)):
        if value < 1:
            raise ValueError(f"{flag}={value} is invalid: must be >= 1")
    if args.eval_seed < 0:
        raise ValueError(f"--eval-seed={args.eval_seed} is invalid: must be >= 0")
    if args.max_time is not None and args.max_time <= 0:
        raise ValueError(f"--max-time={args.max_time} is invalid: must be > 0 s")
    if args.cpus_per_trial <= 0 or args.max_failures < 0:
        raise ValueError(f"--cpus-per-trial={args.cpus_per_trial:g} must be > 0 and --max-failures={args.max_failures} >= 0")
    if args.address is not None and not args.ray:
        raise ValueError(f"--address={args.address!r} needs --ray (the local path runs no Ray)")


def eval_seeds(args: Args) -> list[int]:
    """The held-out episode seeds, the same for every scenario and policy."""
    return list(range(args.eval_seed, args.eval_seed + args.eval_episodes))


def rebuild_command(args: Args) -> str:
    """The command line that computes (or reports) the whole grid of ``args``."""
    parts = [
        "python -m train.leaderboard",
        "--scenarios", *args.scenarios,
        "--learners", *args.learners,
        "--seeds", *map(str, args.seeds),
        "--budget", str(args.budget),
        "--eval-episodes", str(args.eval_episodes),
        "--eval-seed", str(args.eval_seed),
        "--eval-points", str(args.eval_points),
        "--torch-threads", str(args.torch_threads),
        "--throughput-seconds", f"{args.throughput_seconds:g}",
        "--out", args.out,
    ]  # fmt: skip
    if args.max_time is not None:
        parts += ["--max-time", f"{args.max_time:g}"]
    if args.recipe_flags:
        parts += ["--", *args.recipe_flags]
    return " ".join(parts)


# --------------------------------------------------------------------------- cells
@dataclass(frozen=True, kw_only=True)
class Cell:
    """One cell of the grid: a learner trained with one seed on one scenario."""

    scenario: str
    learner: str
    seed: int

    @property
    def name(self) -> str:
        """``<scenario>__<learner>__seed<k>``, the cell's directory under ``OUT/cells``."""
        return f"{self.scenario}__{self.learner}__seed{self.seed}"


def grid_cells(args: Args) -> list[Cell]:
    """Every cell of the grid, scenario-major, then learner, then seed."""
    return [Cell(scenario=s, learner=name, seed=k) for s in args.scenarios for name in args.learners for k in args.seeds]


def select_cells(cells: Sequence[Cell], patterns: Sequence[str]) -> list[Cell]:
    """The cells whose names match one of ``patterns`` (all cells if none); ValueError for a pattern that matches none."""
    if not patterns:
        return list(cells)
    for pattern in patterns:
        if not any(fnmatch.fnmatchcase(c.name, pattern) for c in cells):
            raise ValueError(
                f"--cells {pattern!r} matches no cell of the grid; cell names look like {cells[0].name} "
                "(<scenario>__<learner>__seed<k>)"
            )
    return [c for c in cells if any(fnmatch.fnmatchcase(c.name, p) for p in patterns)]


def cell_key(args: Args, cell: Cell) -> dict[str, Any]:
    """What a cell's result depends on: a finished cell is reused only if its stored key is equal."""
    learner = get_learner(cell.learner)
    return {
        "module": learner.module,
        "flags": [*learner.flags, *args.recipe_flags],
        "budget": args.budget,
        "eval_seeds": eval_seeds(args),
        "eval_points": args.eval_points,
        "max_time": args.max_time,
        "throughput_seconds": args.throughput_seconds,
    }


def recipe_command(args: Args, cell: Cell, directory: Path, resume: bool) -> list[str]:
    """The recipe's command line that trains ``cell`` into ``directory`` (see :mod:`train.learners`)."""
    learner = get_learner(cell.learner)
    seeds = eval_seeds(args)
    every = max(args.budget // args.eval_points, 1)
    command = [
        sys.executable, "-m", learner.module, *learner.flags,
        "--scenario", cell.scenario,
        "--seed", str(cell.seed),
        "--total-timesteps", str(args.budget),
        "--run-dir", str(directory),
        "--eval-scenarios", cell.scenario,
        "--eval-seeds", f"{seeds[0]}-{seeds[-1]}",
        "--eval-episodes", str(len(seeds)),
        "--eval-freq", str(every),
        "--checkpoint-freq", str(every),
        "--torch-threads", str(args.torch_threads),
        "--throughput-seconds", str(args.throughput_seconds),
        "--no-progress-bar",
    ]  # fmt: skip
    if args.max_time is not None:
        command += ["--max-time", str(args.max_time), "--eval-max-time", str(args.max_time)]
    command += list(args.recipe_flags)
    return [*command, "--resume"] if resume else command


def cell_state(directory: Path) -> str:
    """Where a cell stands: ``evaluated`` (``cell.json``), ``trained`` (final model and throughput),
    ``interrupted`` (checkpoints, no final model), ``new`` (nothing to resume from).

    The final model is an SB3 recipe's ``final_model.zip`` or :mod:`train.rllib`'s checkpoint
    ``final/``; a checkpoint, an SB3 ``checkpoints/*.zip`` or an RLlib ``checkpoints/iter_N/``
    with its ``progress.json`` (what ``--resume`` restores).
    """
    from baselines.ppo import MODEL_FILE
    from baselines.rllib import MODULE_PATH

    if (directory / CELL_FILE).is_file():
        return "evaluated"
    final = (directory / MODEL_FILE).is_file() or (directory / "final" / MODULE_PATH).is_dir()
    if final and (directory / "throughput.json").is_file():
        return "trained"
    checkpoints = directory / "checkpoints"
    if any(checkpoints.glob("*.zip")) or any(checkpoints.glob("iter_*/progress.json")):
        return "interrupted"
    return "new"


def train_cell(args: Args, cell: Cell, directory: Path) -> float:
    """Run the cell's recipe (resuming an interrupted run), its output into ``train.log``: the wall time, s.

    The periodic evaluation lines (``[eval] ...``) are echoed to stderr. RuntimeError with
    the log's tail if the recipe fails.
    """
    resume = cell_state(directory) == "interrupted"
    if not resume and directory.exists():
        shutil.rmtree(directory)  # a run stopped before its first checkpoint: nothing to resume from
    directory.mkdir(parents=True, exist_ok=True)
    command = recipe_command(args, cell, directory, resume)
    start = time.perf_counter()
    with (directory / "train.log").open("a") as log:
        log.write(f"$ {' '.join(command)}\n")
        log.flush()
        process = subprocess.Popen(
            command,
            cwd=REPO,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        assert process.stdout is not None
        for line in process.stdout:
            log.write(line)
            if line.startswith("[eval]"):
                print(f"  {cell.name} {line.rstrip()}", file=sys.stderr, flush=True)
        code = process.wait()
    if code != 0:
        tail = "".join((directory / "train.log").read_text().splitlines(keepends=True)[-30:])
        raise RuntimeError(f"training {cell.name} failed (exit {code}); the end of {directory / 'train.log'}:\n{tail}")
    return time.perf_counter() - start


def _learning_curve(directory: Path, scenario: str) -> list[dict[str, float]]:
    from train.ppo import read_evaluations

    path = directory / "evaluations.csv"
    rows = read_evaluations(path) if path.is_file() else []
    return [
        {
            "timesteps": int(r["timesteps"]),
            "wall_time_s": float(r["wall_time_s"]),
            "mean_return": float(r["mean_return"]),
            "nsb_mean_return": float(r["nsb_mean_return"]),
        }
        for r in rows
        if r["scenario"] == scenario
    ]


def _episodes(result: Any, scenario: str, policy: str) -> list[dict[str, float]]:
    return [{"seed": seed, **run} for seed, run in zip(result.seeds, result.episodes[scenario][policy])]


def _resumptions(directory: Path) -> int:
    """How many times the cell's training was resumed (the ``--resume`` commands in its ``train.log``)."""
    log = directory / "train.log"
    lines = log.read_text().splitlines() if log.is_file() else []
    return sum(line.startswith("$ ") and line.endswith(" --resume") for line in lines)


def evaluate_cell(args: Args, cell: Cell, directory: Path, train_seconds: float | None) -> dict[str, Any]:
    """Score the cell's model on the held-out seeds and write its ``cell.json``; the cell's record."""
    from usv_formation_env.benchmark import machine_info
    from usv_formation_env.evaluation import evaluate

    learner = get_learner(cell.learner)
    run_args = json.loads((directory / "args.json").read_text())
    throughput = json.loads((directory / "throughput.json").read_text())
    overrides = list(run_args.get("set", ()))
    timed = float(run_args.get("throughput_seconds", 0.0)) > 0  # else the recipe timed a step or two
    start = time.perf_counter()
    spec = f"{learner.policy}:{directory}"
    result = evaluate([spec], [cell.scenario], eval_seeds(args), max_time=args.max_time, overrides=overrides, batched=True)
    record = {
        "cell": cell.name,
        "scenario": cell.scenario,
        "learner": cell.learner,
        "seed": cell.seed,
        "key": cell_key(args, cell),
        "policy": learner.policy,
        "overrides": overrides,
        "episodes": _episodes(result, cell.scenario, spec),
        "curve": _learning_curve(directory, cell.scenario),
        "training": {
            "agent_steps": int(throughput["num_timesteps"]),
            "action_repeat": int(run_args.get("action_repeat", 1)),
            "wall_time_s": float(throughput["wall_time_s"]),
            "agent_steps_per_s": throughput.get("training_agent_steps_per_s"),
            "env_alone_agent_steps_per_s": throughput.get("env", {}).get("agent_steps_per_s") if timed else None,
            "env_seconds": throughput.get("env_seconds"),
            "env_share": throughput.get("env_share"),
            "torch_threads": int(run_args.get("torch_threads", args.torch_threads)),
            "subprocess_wall_time_s": train_seconds,
            "resumed": _resumptions(directory),
        },
        "evaluation_wall_time_s": time.perf_counter() - start,
        "evaluation_batched": result.batched[(cell.scenario, spec)],
        "machine": machine_info(),
    }
    _write_json(directory / CELL_FILE, record)
    return json.loads((directory / CELL_FILE).read_text())  # as a later run reads it (non-finite numbers as null)


def load_cell(args: Args, cell: Cell, directory: Path) -> dict[str, Any]:
    """The stored record of an evaluated cell; ValueError if it was computed with other settings."""
    record = json.loads((directory / CELL_FILE).read_text())
    expected = cell_key(args, cell)
    stored = record.get("key", {})
    changed = [f"{k}: stored {stored.get(k)!r}, this grid {v!r}" for k, v in expected.items() if stored.get(k) != v]
    if changed:
        raise ValueError(
            f"cell {cell.name} in {directory} was computed with other settings ({'; '.join(changed)}): "
            "choose another --out, or delete the cell to recompute it"
        )
    return record


def scripted_results(args: Args, scenario: str, out: Path) -> dict[str, list[dict[str, float]]]:
    """The scripted references' episodes on the held-out seeds of ``scenario`` (computed once, kept in ``OUT/scripted``)."""
    from usv_formation_env.evaluation import evaluate

    path = out / "scripted" / f"{scenario}.json"
    key = {"eval_seeds": eval_seeds(args), "max_time": args.max_time, "policies": list(SCRIPTED)}
    if path.is_file():
        stored = json.loads(path.read_text())
        if stored.get("key") == key:
            return stored["episodes"]
    start = time.perf_counter()
    result = evaluate(list(SCRIPTED), [scenario], eval_seeds(args), max_time=args.max_time, batched=True)
    episodes = {policy: _episodes(result, scenario, policy) for policy in SCRIPTED}
    _write_json(path, {"scenario": scenario, "key": key, "episodes": episodes})
    print(f"scored {', '.join(SCRIPTED)} on {scenario} in {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
    return json.loads(path.read_text())["episodes"]


def _write_json(path: Path, payload: Any) -> None:
    from usv_formation_env.config import json_safe

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_safe(payload), indent=2, allow_nan=False) + "\n")


# --------------------------------------------------------------------------- the report
def _episode_means(episodes: Sequence[Mapping[str, float]]) -> dict[str, float]:
    """Means over episodes: return, collision-episode rate, success rate, final errors."""
    return {
        "mean_return": float(np.mean([e["return"] for e in episodes])),
        "collision_rate": float(np.mean([e["collisions"] > 0 for e in episodes])),
        "success_rate": float(np.mean([e["success"] for e in episodes])),
        "final_formation_error_m": float(np.mean([e["final_formation_error_m"] for e in episodes])),
        "final_barycenter_error_m": float(np.mean([e["final_barycenter_error_m"] for e in episodes])),
    }


def _mean_or_none(values: Sequence[float | None]) -> float | None:
    known = [float(v) for v in values if v is not None]
    return float(np.mean(known)) if known else None


Run = dict[str, Any]
"""One scored run: ``episodes``, their ``means`` (:func:`_episode_means`), the normalised ``score``, and
for a learned cell its ``record`` (``cell.json``)."""


def _scored_runs(
    args: Args,
    records: Mapping[str, Mapping[str, Any]],
    scripted: Mapping[str, Mapping[str, list[dict[str, float]]]],
    references: Mapping[str, tuple[float, float]],
) -> dict[str, dict[str, dict[int | None, Run]]]:
    """policy -> scenario -> training seed -> :data:`Run`; a scripted policy has one run per scenario, under seed None."""

    def scored(episodes: list[dict[str, float]], scenario: str, record: Mapping[str, Any] | None) -> Run:
        means = _episode_means(episodes)
        score = float(normalized_score(means["mean_return"], *references[scenario]))
        return {"episodes": episodes, "means": means, "score": score, "record": record}

    runs: dict[str, dict[str, dict[int | None, Run]]] = {}
    for cell in grid_cells(args):
        if cell.name in records:
            record = records[cell.name]
            runs.setdefault(cell.learner, {}).setdefault(cell.scenario, {})[cell.seed] = scored(
                record["episodes"], cell.scenario, record
            )
    for scenario in args.scenarios:
        for policy in SCRIPTED:
            runs.setdefault(policy, {}).setdefault(scenario, {})[None] = scored(scripted[scenario][policy], scenario, None)
    return runs


def _cell_summary(run: Run, references: tuple[float, float]) -> dict[str, Any]:
    """A learned cell's line of ``leaderboard.json``: score, episode means, training figures and its learning curve."""
    record = run["record"]
    return {
        "scenario": record["scenario"],
        "learner": record["learner"],
        "seed": record["seed"],
        "normalized_score": run["score"],
        **run["means"],
        **record["training"],
        "evaluation_wall_time_s": record.get("evaluation_wall_time_s"),
        "curve": [
            {"timesteps": p["timesteps"], "normalized_score": float(normalized_score(p["mean_return"], *references))}
            for p in record.get("curve", [])
        ],
    }


def _policy_entry(
    args: Args, policy: str, by_scenario: Mapping[str, Mapping[int | None, Run]]
) -> tuple[dict[str, Any], np.ndarray | None]:
    """A policy's aggregate line of ``leaderboard.json`` (without its score estimates) and its score matrix (runs, scenarios).

    A learner's runs are the training seeds finished on every scenario of the grid (none: no
    matrix); a scripted policy's, its one run per scenario. The episode means pool the
    episodes of those runs.
    """
    trained = policy not in SCRIPTED
    if trained:
        seeds: list[int | None] = [k for k in args.seeds if all(k in by_scenario.get(s, {}) for s in args.scenarios)]
    else:
        seeds = [None]
    chosen = [by_scenario[s][k] for k in seeds for s in args.scenarios]
    entry: dict[str, Any] = {
        "kind": "learner" if trained else "scripted",
        "description": get_learner(policy).description if trained else None,
        "runs": len(seeds),
        "seeds": seeds if trained else [],
        "scenarios": list(args.scenarios),
    }
    matrix = None
    if chosen:
        matrix = np.array([[by_scenario[s][k]["score"] for s in args.scenarios] for k in seeds])
        means = _episode_means([e for run in chosen for e in run["episodes"]])
        del means["mean_return"]  # returns of different scenarios do not add up
        entry.update(means, episodes=sum(len(run["episodes"]) for run in chosen))
    if trained:
        training = [run["record"]["training"] for by_seed in by_scenario.values() for run in by_seed.values()]
        entry["training"] = {
            "cells": len(training),
            "agent_steps_per_s": _mean_or_none([t["agent_steps_per_s"] for t in training]),
            "env_share": _mean_or_none([t["env_share"] for t in training]),
            "wall_time_s": _mean_or_none([t["wall_time_s"] for t in training]),
        }
    return entry, matrix


def build_leaderboard(
    args: Args, records: Mapping[str, Mapping[str, Any]], scripted: Mapping[str, Mapping[str, list[dict[str, float]]]]
) -> dict[str, Any]:
    """The ``leaderboard.json`` document of the grid ``args`` from the finished cells' records and the scripted episodes.

    Args:
        records: cell name -> the cell's record (``cell.json``), for the finished cells.
        scripted: scenario -> policy -> episodes, for every scenario of the grid.
    """
    from usv_formation_env.benchmark import machine_info

    cells = grid_cells(args)
    scenarios: dict[str, Any] = {}
    references: dict[str, tuple[float, float]] = {}
    for scenario in args.scenarios:
        random_return = _episode_means(scripted[scenario]["random"])["mean_return"]
        nsb_return = _episode_means(scripted[scenario]["nsb"])["mean_return"]
        references[scenario] = (random_return, nsb_return)
        scenarios[scenario] = {
            "eval_seeds": eval_seeds(args),
            "random_mean_return": random_return,
            "nsb_mean_return": nsb_return,
            "policies": {},
        }
    runs = _scored_runs(args, records, scripted, references)
    board_cells: dict[str, Any] = {}
    for policy, by_scenario in runs.items():
        for scenario, by_seed in by_scenario.items():
            for seed, run in by_seed.items():
                if seed is not None:
                    board_cells[Cell(scenario=scenario, learner=policy, seed=seed).name] = _cell_summary(
                        run, references[scenario]
                    )
            scenarios[scenario]["policies"][policy] = {
                "normalized_score": {
                    "mean": float(np.mean([r["score"] for r in by_seed.values()])),
                    "per_seed": {("-" if s is None else str(s)): r["score"] for s, r in by_seed.items()},
                },
                **_episode_means([e for r in by_seed.values() for e in r["episodes"]]),
                "runs": len(by_seed),
            }
    entries = {policy: _policy_entry(args, policy, runs.get(policy, {})) for policy in (*args.learners, *SCRIPTED)}
    matrices = {policy: matrix for policy, (_, matrix) in entries.items() if matrix is not None}
    estimates = interval_estimates(matrices, args.bootstrap_reps, args.bootstrap_seed)
    no_estimate = {"iqm": None, "mean": None, "ci95": {"iqm": [None, None], "mean": [None, None]}}
    policies = {
        policy: {"normalized_score": estimates.get(policy, no_estimate), **entry} for policy, (entry, _) in entries.items()
    }
    missing = [c.name for c in cells if c.name not in records]
    return {
        "policies": policies,
        "scenarios": scenarios,
        "cells": {c.name: board_cells[c.name] for c in cells if c.name in board_cells},
        "grid": {
            "scenarios": list(args.scenarios),
            "learners": list(args.learners),
            "seeds": list(args.seeds),
            "budget": args.budget,
            "eval_seeds": eval_seeds(args),
            "eval_points": args.eval_points,
            "max_time": args.max_time,
            "recipe_flags": list(args.recipe_flags),
            "bootstrap": {"reps": args.bootstrap_reps, "seed": args.bootstrap_seed},
            "cells": len(cells),
            "finished": len(cells) - len(missing),
            "missing": missing,
            "command": rebuild_command(args),
        },
        "machine": {**machine_info(), "packages": _package_versions()},
        "score_matrices": {p: m.tolist() for p, m in matrices.items()},
    }


def _package_versions() -> dict[str, str | None]:
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {}
    for name in ("stable-baselines3", "torch", "rliable", "scipy", "numpy", "numba"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _num(value: Any, digits: int = 2) -> str:
    return "-" if value is None else f"{value:,.{digits}f}"


def _estimate(score: Mapping[str, Any], stat: str) -> str:
    lo, hi = score["ci95"][stat]
    if score[stat] is None:
        return "-"
    return f"{score[stat]:.3f} [{lo:.3f}, {hi:.3f}]"


def markdown(board: Mapping[str, Any]) -> str:
    """``leaderboard.md``: the aggregate table, the per-scenario scores, the cells, the plots and the command."""
    grid = board["grid"]
    seeds = grid["eval_seeds"]
    lines = [
        "# Leaderboard",
        "",
        f"Rebuild: `{grid['command']}`",
        "",
        f"Grid: {len(grid['scenarios'])} scenarios ({', '.join(grid['scenarios'])}) x {len(grid['learners'])} learners x "
        f"{len(grid['seeds'])} training seeds ({', '.join(map(str, grid['seeds']))}), {grid['budget']:,} agent-steps per cell; "
        f"{grid['finished']} of {grid['cells']} cells finished."
        + (f" Missing: {', '.join(grid['missing'])}." if grid["missing"] else ""),
        "",
        f"Every policy is scored on the held-out seeds {seeds[0]}-{seeds[-1]} ({len(seeds)} episodes per scenario"
        + (f", {grid['max_time']:g} s missions" if grid["max_time"] is not None else "")
        + "). Normalised score: 0 = the random policy's mean return, 1 = NSB's, per scenario. IQM and mean over "
        "scenarios x training seeds with 95 % stratified bootstrap intervals (rliable, "
        f"{grid['bootstrap']['reps']:,} replicates); the rates and errors are over the same episodes.",
        "",
        "| policy | runs | IQM [95 % CI] | mean [95 % CI] | collision-episode rate | success rate | final formation error (m) "
        "| final barycenter error (m) | training agent-steps/s | env share |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, entry in board["policies"].items():
        training = entry.get("training", {})
        score = entry["normalized_score"]
        lines.append(
            f"| {name} | {entry['runs']} | {_estimate(score, 'iqm')} | {_estimate(score, 'mean')} "
            f"| {_num(entry.get('collision_rate'), 3)} | {_num(entry.get('success_rate'), 3)} "
            f"| {_num(entry.get('final_formation_error_m'), 3)} | {_num(entry.get('final_barycenter_error_m'), 3)} "
            f"| {_num(training.get('agent_steps_per_s'), 0)} | {_num(training.get('env_share'), 2)} |"
        )
    lines += [
        "",
        "## Per scenario",
        "",
        "Mean normalised score over the training seeds (runs), then the mean return and the collision-episode rate.",
        "",
        "| policy | " + " | ".join(grid["scenarios"]) + " |",
        "|---|" + "---|" * len(grid["scenarios"]),
    ]
    for name in board["policies"]:
        row = []
        for scenario in grid["scenarios"]:
            entry = board["scenarios"][scenario]["policies"].get(name)
            row.append(
                "-"
                if entry is None
                else f"{entry['normalized_score']['mean']:.3f} ({entry['runs']}); {entry['mean_return']:.1f}; "
                f"{entry['collision_rate']:.2f}"
            )
        lines.append(f"| {name} | " + " | ".join(row) + " |")
    lines += [
        "",
        "## Cells",
        "",
        "| cell | agent-steps | training wall time (min) | training agent-steps/s | env alone agent-steps/s | env share "
        "| normalised score | mean return | collision-episode rate |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, cell in board["cells"].items():
        lines.append(
            f"| {name} | {cell['agent_steps']:,} | {cell['wall_time_s'] / 60:.1f} | {_num(cell.get('agent_steps_per_s'), 0)} "
            f"| {_num(cell.get('env_alone_agent_steps_per_s'), 0)} | {_num(cell.get('env_share'), 2)} | {cell['normalized_score']:.3f} "
            f"| {cell['mean_return']:.1f} | {cell['collision_rate']:.2f} |"
        )
    machine = board["machine"]
    lines += [
        "",
        "![learning curves](learning_curves.png)",
        "",
        "![performance profile](performance_profile.png)",
        "",
        f"Report written {machine['date']} on {machine['cpu']} ({machine['cores']} cores), Python {machine['python']}, "
        + ", ".join(f"{k} {v}" for k, v in machine["packages"].items() if v)
        + "; each cell's cell.json records the machine it was trained on.",
    ]
    return "\n".join(lines) + "\n"


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_learning_curves(board: Mapping[str, Any], path: Path) -> None:
    """Normalised held-out score against agent-steps: a panel per scenario, per learner the mean over seeds and their range."""
    plt = _pyplot()
    grid = board["grid"]
    fig, axes = plt.subplots(1, len(grid["scenarios"]), figsize=(max(6.5, 5.0 * len(grid["scenarios"])), 3.8), squeeze=False)
    for ax, scenario in zip(axes[0], grid["scenarios"]):
        for k, learner in enumerate(grid["learners"]):
            curves = [c["curve"] for c in board["cells"].values() if c["scenario"] == scenario and c["learner"] == learner]
            curves = [c for c in curves if c]
            if not curves:
                continue
            steps = np.array([p["timesteps"] for p in curves[0]], dtype=float)
            scores = np.array([np.interp(steps, [p["timesteps"] for p in c], [p["normalized_score"] for p in c]) for c in curves])
            ax.plot(steps, scores.mean(axis=0), color=f"C{k}", marker="o", ms=3, label=f"{learner} ({len(curves)} seeds)")
            ax.fill_between(steps, scores.min(axis=0), scores.max(axis=0), color=f"C{k}", alpha=0.2, lw=0)
        ax.axhline(1.0, color="k", ls="--", lw=1, label="NSB")
        ax.axhline(0.0, color="0.5", ls=":", lw=1, label="random")
        ax.set_title(scenario, fontsize=9)
        ax.set_xlabel("agent-steps")
        ax.set_ylabel("normalised score (held-out seeds)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("Learning curves: mean over the training seeds, band: their range", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_performance_profile(board: Mapping[str, Any], path: Path, reps: int, seed: int) -> None:
    """rliable's score distributions: the fraction of (seed, scenario) runs scoring above each threshold, with 95 % bands."""
    plt = _pyplot()
    matrices = {name: np.asarray(m) for name, m in board["score_matrices"].items()}
    fig, ax = plt.subplots(figsize=(7.0, 4.2))
    if matrices:
        every = np.concatenate([m.ravel() for m in matrices.values()])
        taus = np.linspace(min(0.0, every.min()) - 0.05, max(1.0, every.max()) + 0.05, 201)
        profiles = performance_profiles(matrices, taus, reps, seed)
        for k, (name, profile) in enumerate(profiles.items()):
            ax.plot(taus, profile["profile"], color=f"C{k}", ls="--" if name in SCRIPTED else "-", label=name)
            ax.fill_between(taus, profile["ci95"][0], profile["ci95"][1], color=f"C{k}", alpha=0.15, lw=0)
    ax.axvline(1.0, color="k", ls="--", lw=1)
    ax.set_xlabel("normalised score tau (0 = random, 1 = NSB)")
    ax.set_ylabel("fraction of runs with score > tau")
    ax.set_title("Performance profile over scenarios x training seeds (95 % stratified bootstrap bands)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_report(args: Args, board: Mapping[str, Any], out: Path) -> None:
    """``leaderboard.json``, ``leaderboard.md`` and the two plots into ``out``."""
    _write_json(out / "leaderboard.json", board)
    (out / "leaderboard.md").write_text(markdown(board))
    plot_learning_curves(board, out / "learning_curves.png")
    plot_performance_profile(board, out / "performance_profile.png", args.bootstrap_reps, args.bootstrap_seed)


# --------------------------------------------------------------------------- main
def _duration(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds >= 90 else f"{seconds:.0f} s"


def plan_grid(args: Args) -> tuple[list[Cell], dict[str, str], dict[str, dict[str, Any]]]:
    """(the cells to compute, every cell's :func:`cell_state`, the records of the evaluated cells).

    A cell is computed if it is selected (``--cells``) and trained but not evaluated, or
    neither and ``--train`` is on; an evaluated cell is reused (:func:`load_cell`).
    """
    out = Path(args.out)
    cells = grid_cells(args)
    selected = {c.name for c in select_cells(cells, args.cells)}
    states = {c.name: cell_state(out / "cells" / c.name) for c in cells}
    todo = [
        c for c in cells if c.name in selected and (states[c.name] == "trained" or (states[c.name] != "evaluated" and args.train))
    ]
    records = {c.name: load_cell(args, c, out / "cells" / c.name) for c in cells if states[c.name] == "evaluated"}
    return todo, states, records


def run_grid(args: Args) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Train and evaluate the selected cells, reuse the finished ones: (records of the finished cells, failed cell names).

    Prints a line per computed cell with the estimated time left (the mean training time of
    the cells trained so far in this run, times the cells left to train).
    """
    out = Path(args.out)
    todo, states, records = plan_grid(args)
    to_train = sum(states[c.name] != "trained" for c in todo)
    failed: list[str] = []
    trained_seconds: list[float] = []
    for position, cell in enumerate(todo, start=1):
        directory, label = out / "cells" / cell.name, f"[{position}/{len(todo)}] {cell.name}"
        seconds = None
        try:
            if states[cell.name] != "trained":
                print(
                    f"{label}: training ({'resumed' if states[cell.name] == 'interrupted' else 'new'})",
                    file=sys.stderr,
                    flush=True,
                )
                seconds = train_cell(args, cell, directory)
                trained_seconds.append(seconds)
            record = evaluate_cell(args, cell, directory, seconds)
        except (RuntimeError, OSError, ValueError) as error:
            print(f"{label}: FAILED: {error}", file=sys.stderr, flush=True)
            failed.append(cell.name)
            continue
        records[cell.name] = record
        left = to_train - len(trained_seconds)
        eta = f"; ETA {_duration(left * float(np.mean(trained_seconds)))}" if trained_seconds and left else ""
        trained = "" if seconds is None else f"trained in {_duration(seconds)}, "
        print(
            f"{label}: {trained}evaluated in {_duration(record['evaluation_wall_time_s'])}, "
            f"mean return {_episode_means(record['episodes'])['mean_return']:.1f}{eta}",
            file=sys.stderr,
            flush=True,
        )
    return records, failed


def compute_cell(args: Args, cell: Cell) -> tuple[dict[str, Any], float | None]:
    """Train the cell unless its training finished (resuming an interrupted one), then evaluate it: (its record, the
    training's wall time in s or None)."""
    directory = Path(args.out) / "cells" / cell.name
    seconds = None if cell_state(directory) == "trained" else train_cell(args, cell, directory)
    return evaluate_cell(args, cell, directory, seconds), seconds


def limit_threads(threads: int) -> None:
    """Run the evaluations of this process on ``threads`` cores: torch's intra-op threads (the learned policies'
    inference) and numba's parallel loops over the episodes of a batch (batches of 16 or more run on every core
    otherwise, and under load their threads wait for each other); the outputs do not change."""
    try:
        import torch

        torch.set_num_threads(threads)
    except ImportError:
        pass
    try:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    except ImportError:
        pass


def _cell_trial(config: Mapping[str, Any], args: Args) -> None:
    """A Ray Tune trial: compute the cell ``config["cell"]`` of the grid ``args`` and report its mean return and node."""
    import ray
    from ray import tune

    limit_threads(args.torch_threads)
    cell = next(c for c in grid_cells(args) if c.name == config["cell"])
    record, seconds = compute_cell(args, cell)
    node = ray.get_runtime_context().get_node_id()
    tune.report({"mean_return": _episode_means(record["episodes"])["mean_return"], "train_seconds": seconds or 0.0, "node": node})


def start_ray(address: str | None, num_cpus: float | None = None) -> None:
    """Attach to the Ray cluster at ``address``, or start a local one (on 127.0.0.1, see :func:`run_grid_ray`)."""
    import ray

    if address is not None:
        ray.init(address=address, log_to_driver=False)
        return
    ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)


def run_grid_ray(args: Args) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """:func:`run_grid` with the cells to compute as Ray Tune trials: (records of the finished cells, failed cell names).

    One trial per cell, each reserving ``--cpus-per-trial`` CPUs; a failed trial is run
    again up to ``--max-failures`` times (its recipe resumes from its last checkpoint); the
    finished cells are reused as in the local path. Every trial writes into ``OUT/cells``,
    which must therefore be one directory for every node (one machine, or a shared
    filesystem); Tune's own records go to ``OUT/ray``. Ray binds to 127.0.0.1 unless the
    environment sets ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER`` (1 for a multi-machine cluster),
    which Ray reads when it is imported.
    """
    os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    import ray
    from ray import tune

    args = dataclasses.replace(args, out=str(Path(args.out).resolve()))  # trials run in directories of their own
    todo, _, records = plan_grid(args)
    failed: list[str] = []
    if not todo:
        return records, failed
    start_ray(args.address)
    try:
        cpus = ray.cluster_resources().get("CPU", 0.0)
        print(
            f"Ray: {len(todo)} trials of {args.cpus_per_trial:g} CPU each on a cluster of {cpus:g} CPUs "
            f"({len(ray.nodes())} nodes), each retried up to {args.max_failures} times",
            file=sys.stderr,
            flush=True,
        )
        trainable = tune.with_resources(tune.with_parameters(_cell_trial, args=args), {"cpu": args.cpus_per_trial})
        tuner = tune.Tuner(
            trainable,
            param_space={"cell": tune.grid_search([c.name for c in todo])},
            run_config=tune.RunConfig(
                name="leaderboard",
                storage_path=str(Path(args.out) / "ray"),
                failure_config=tune.FailureConfig(max_failures=args.max_failures),
                verbose=1,
            ),
        )
        results = tuner.fit()
    finally:
        ray.shutdown()
    errors = {result.config["cell"]: result.error for result in results if result.error is not None}
    nodes = {result.config["cell"]: (result.metrics or {}).get("node", "?")[:8] for result in results}
    for cell in todo:
        directory = Path(args.out) / "cells" / cell.name
        if cell.name in errors or cell_state(directory) != "evaluated":
            print(f"{cell.name}: FAILED: {errors.get(cell.name, 'no cell.json')}", file=sys.stderr, flush=True)
            failed.append(cell.name)
            continue
        records[cell.name] = load_cell(args, cell, directory)
        means = _episode_means(records[cell.name]["episodes"])
        print(
            f"{cell.name}: mean return {means['mean_return']:.1f} (on node {nodes.get(cell.name, '?')})",
            file=sys.stderr,
            flush=True,
        )
    return records, failed


def main(argv: Sequence[str] | None = None) -> int:
    """Compute the selected cells of the grid and write the report over every finished cell (see the module docstring)."""
    args = parse_args(argv)
    limit_threads(args.torch_threads)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        records, failed = (run_grid_ray if args.ray else run_grid)(args)
    except ValueError as error:  # a --cells pattern that matches nothing, a cell computed with other settings
        raise SystemExit(f"python -m train.leaderboard: {error}") from None
    scripted = {scenario: scripted_results(args, scenario, out) for scenario in args.scenarios}
    board = build_leaderboard(args, records, scripted)
    write_report(args, board, out)
    grid = board["grid"]
    print(
        f"wrote leaderboard.json, leaderboard.md, learning_curves.png and performance_profile.png into {out}: "
        f"{grid['finished']} of {grid['cells']} cells finished"
        + (f"; missing: {', '.join(grid['missing'])}" if grid["missing"] else ""),
        file=sys.stderr,
    )
    if failed:
        print(f"failed cells (see their train.log): {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
