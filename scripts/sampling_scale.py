"""Sampling throughput: RLlib with 1 and 2 env runners and SB3, the same scenario and mode, one run after another.

    NUMBA_NUM_THREADS=1 /work/venv-ray/bin/python scripts/sampling_scale.py --seconds 60 --out runs/measure

Each run (SB3 first, then RLlib) trains PPO in residual mode on ``--scenario`` (default ``paper2006``) for about
``--seconds`` of wall time, without periodic evaluations, and reports env-steps/s (one
env-step: one guidance step of one episode; agent-steps / n_vessels) of

- *sampling*: the time spent collecting experience, the policy's forward passes
  included: RLlib's ``env_runner_sampling_timer`` (``throughput.json`` of
  :mod:`train.rllib`), SB3's rollouts (from ``on_rollout_start`` to ``on_rollout_end``
  of a callback);
- *training*: the whole training loop, sampling and learning, over its wall time
  without the start and end evaluations.

RLlib runs as ``python -m train.rllib`` in a process of its own per runner count (it
starts and stops a local Ray instance), with ``--num-envs-per-env-runner`` episodes
per runner; SB3 runs in this process with :mod:`train.ppo`'s recipe and its VecEnv of
``--sb3-num-envs`` episodes (the batched env, all vessels of all episodes in one call).
The machine should be quiet: 2 env runners take two cores. Prints a markdown table and
writes it with the figures as JSON to ``--out``/sampling_scale.json.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def rllib_run(runners: int, args: argparse.Namespace) -> dict[str, Any]:
    """One ``train.rllib`` run with ``runners`` env runners; its ``throughput.json`` as env-steps/s."""
    run_dir = args.out / f"rllib{runners}"
    command = [
        sys.executable, "-m", "train.rllib", "--action-mode", "residual", "--scenario", args.scenario,
        "--num-env-runners", str(runners), "--num-envs-per-env-runner", str(args.rllib_envs_per_runner),
        "--total-timesteps", "1000000000", "--eval-freq", "0", "--eval-episodes", "1", "--eval-scenarios", args.scenario,
        "--checkpoint-freq", "1000000000", "--max-wall-time", str(args.seconds), "--throughput-seconds", "3",
        "--no-progress-bar", "--run-dir", str(run_dir),
    ]  # fmt: skip
    subprocess.run(command, check=True, cwd=REPO, env=os.environ | {"PYTHONPATH": str(REPO)})
    summary = json.loads((run_dir / "throughput.json").read_text())
    n_vessels = summary["env"]["agents"]
    learning = summary["num_timesteps"] / summary["training_agent_steps_per_s"] - summary["eval_seconds"]
    return {
        "learner": f"RLlib PPO, {runners} env runner(s) x {args.rllib_envs_per_runner} envs",
        "sampling_env_steps_per_s": summary["sampling_env_steps_per_s"],
        "training_env_steps_per_s": summary["num_timesteps"] / n_vessels / learning,
        "env_alone_env_steps_per_s": summary["env"]["env_steps_per_s"],
        "env_steps": summary["num_timesteps"] // n_vessels,
        "command": " ".join(command),
    }


def sb3_run(args: argparse.Namespace) -> dict[str, Any]:
    """SB3 PPO (train.ppo's residual recipe) for ``args.seconds``; rollouts timed by a callback."""
    from stable_baselines3.common.callbacks import BaseCallback

    from train import ppo

    flags = {"--action-mode": "residual", "--scenario": args.scenario, "--num-envs": str(args.sb3_num_envs)}
    recipe_args = ppo.parse_args(
        [*(x for pair in flags.items() for x in pair), "--no-progress-bar", "--run-dir", str(args.out / "sb3")]
    )
    n_vessels = ppo.training_config(recipe_args).n_vessels
    venv, _ = ppo.wrap_training_env(recipe_args, recipe_args.scenario, set(ppo.parse_seeds(recipe_args.eval_seeds)), 0, None)
    model = ppo.build_model(recipe_args, venv)

    class Timer(BaseCallback):
        """Times the completed rollouts and counts their agent-steps; ends learning after ``args.seconds``."""

        def __init__(self) -> None:
            super().__init__()
            self.sampling, self.sampled, self.began = 0.0, 0, time.perf_counter()
            self.started, self.start_steps = 0.0, 0

        def _on_rollout_start(self) -> None:
            self.started, self.start_steps = time.perf_counter(), self.model.num_timesteps

        def _on_rollout_end(self) -> None:
            self.sampling += time.perf_counter() - self.started
            self.sampled += self.model.num_timesteps - self.start_steps

        def _on_step(self) -> bool:
            return time.perf_counter() - self.began < args.seconds

    timer = Timer()
    model.learn(total_timesteps=10**12, callback=timer, progress_bar=False)
    wall = time.perf_counter() - timer.began
    env_steps = model.num_timesteps / n_vessels
    venv.close()
    return {
        "learner": f"SB3 PPO, {args.sb3_num_envs} envs in one batched VecEnv",
        "sampling_env_steps_per_s": timer.sampled / n_vessels / timer.sampling,
        "training_env_steps_per_s": env_steps / wall,
        "env_alone_env_steps_per_s": None,
        "env_steps": int(env_steps),
        "command": f"train.ppo's recipe: --action-mode residual --scenario {args.scenario} --num-envs {args.sb3_num_envs}",
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="wall time of each training run, s")
    parser.add_argument("--scenario", default="paper2006")
    parser.add_argument("--rllib-envs-per-runner", type=int, default=8)
    parser.add_argument("--sb3-num-envs", type=int, default=64)
    parser.add_argument("--runners", type=int, nargs="+", default=[1, 2], help="RLlib env-runner counts to run")
    parser.add_argument("--out", type=Path, default=Path("runs/measure"))
    args = parser.parse_args(argv)
    args.out = args.out.resolve()
    args.out.mkdir(parents=True, exist_ok=True)
    rows = [sb3_run(args)]
    write(args, rows)
    for runners in args.runners:
        rows.append(rllib_run(runners, args))
        write(args, rows)
    print(write(args, rows))
    return 0


def write(args: argparse.Namespace, rows: list[dict[str, Any]]) -> str:
    """The table of ``rows``; writes it with the figures to ``args.out``/sampling_scale.json (after every run)."""
    lines = [
        "| learner | sampling env-steps/s | training env-steps/s | env alone env-steps/s | env-steps |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        alone = "-" if row["env_alone_env_steps_per_s"] is None else f"{row['env_alone_env_steps_per_s']:,.0f}"
        lines.append(
            f"| {row['learner']} | {row['sampling_env_steps_per_s']:,.0f} | {row['training_env_steps_per_s']:,.0f} | "
            f"{alone} | {row['env_steps']:,} |"
        )
    table = "\n".join(lines)
    record = {"scenario": args.scenario, "seconds": args.seconds, "rows": rows, "table": table, "load": os.getloadavg()}
    (args.out / "sampling_scale.json").write_text(json.dumps(record, indent=2) + "\n")
    return table


if __name__ == "__main__":
    sys.exit(main())
