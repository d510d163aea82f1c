"""Subprocess smoke runs of the PPO recipe with a budget of seconds (CleanRL style)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_help_lists_the_arguments():
    out = subprocess.run([sys.executable, "-m", "train.ppo", "--help"], cwd=REPO, capture_output=True, text=True, check=True)
    for flag in ("--action-mode", "--scenario", "--total-timesteps", "--num-envs", "--eval-seeds", "--resume", "--run-dir"):
        assert flag in out.stdout


@pytest.mark.parametrize("mode", ["velocity", "residual"])
def test_tiny_run_writes_a_loadable_run_directory(tmp_path, mode, run_training, tiny_residual_run):
    run_dir = tiny_residual_run  # the residual run of this test, trained once per session (conftest.py)
    if mode != "residual":
        run_dir = tmp_path / mode
        run_training(run_dir, "--action-mode", mode, "--total-timesteps", "512")
    for name in ("args.json", "final_model.zip", "final_vecnormalize.pkl", "evaluations.csv", "throughput.json"):
        assert (run_dir / name).is_file(), f"{name} missing from the run directory {sorted(p.name for p in run_dir.iterdir())}"
    assert json.loads((run_dir / "args.json").read_text())["action_mode"] == mode
    throughput = json.loads((run_dir / "throughput.json").read_text())
    assert throughput["num_timesteps"] >= 512
    assert throughput["env"]["agent_steps_per_s"] > 0 and throughput["training_agent_steps_per_s"] > 0
    with open(run_dir / "evaluations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert int(rows[0]["timesteps"]) == 0, "the run evaluates its initial policy"
    assert int(rows[-1]["timesteps"]) >= 512
    assert list((run_dir / "tb").glob("PPO_1/events.out.tfevents.*")), "no TensorBoard log"


def test_default_run_dir_is_named_after_scenario_mode_and_seed():
    from train.ppo import parse_args

    args = parse_args(["--scenario", "paper2006", "--action-mode", "velocity", "--seed", "3"])
    assert args.run_dir == "runs/paper2006__velocity__seed3"
    assert args.log_std_init == -0.5
    assert parse_args([]).log_std_init <= -1.5, "residual mode starts with a small spread round NSB"
    assert parse_args([]).policy_fields == ("fleet",) and args.policy_fields == ("all",)


def test_refuses_to_overwrite_a_run(tiny_residual_run):
    cmd = [
        sys.executable,
        "-m",
        "train.ppo",
        "--run-dir",
        str(tiny_residual_run),
        "--total-timesteps",
        "512",
        "--no-progress-bar",
    ]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "--resume" in proc.stderr


def test_help_text_comes_from_the_argument_definitions():
    import dataclasses

    from train.ppo import Args

    wide = {**os.environ, "COLUMNS": "10000"}  # no wrapping inside a help text (argparse breaks lines at hyphens)
    out = subprocess.run(
        [sys.executable, "-m", "train.ppo", "--help"], cwd=REPO, capture_output=True, text=True, check=True, env=wide
    )
    text = " ".join(out.stdout.split())
    for field in dataclasses.fields(Args):
        assert "help" in field.metadata, f"Args.{field.name} has no help: define it with option(default, help)"
        if field.metadata["help"]:
            assert " ".join(field.metadata["help"].split()) in text, f"the help of --{field.name.replace('_', '-')} is missing"
