"""Recipe options: ``--max-wall-time`` stops training early and cleanly; ``--final-learning-rate`` anneals the step size."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_a_run_out_of_wall_time_stops_early_with_its_model_and_final_evaluation(tmp_path, run_training):
    run_dir = tmp_path / "run"
    budget = 1_000_000  # far more than the first rollout: only the wall-time limit can end this run
    proc = run_training(run_dir, "--action-mode", "residual", "--total-timesteps", str(budget), "--max-wall-time", "0.01")
    assert "--max-wall-time 0.01 s reached" in proc.stderr
    assert (run_dir / "final_model.zip").is_file() and (run_dir / "final_vecnormalize.pkl").is_file()
    steps = json.loads((run_dir / "throughput.json").read_text())["num_timesteps"]
    assert 0 < steps < budget, "it stepped the env and stopped long before the budget"
    with open(run_dir / "evaluations.csv", newline="") as f:
        evaluated = [int(row["timesteps"]) for row in csv.DictReader(f)]
    assert evaluated[0] == 0 and evaluated[-1] == steps, "the final evaluation scores the model as it stopped"


@pytest.mark.parametrize("value", ["0", "-5"])
def test_a_wall_time_that_is_not_positive_is_refused_by_name(tmp_path, value):
    cmd = [sys.executable, "-m", "train.ppo", "--run-dir", str(tmp_path / "r"), "--max-wall-time", value]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and f"--max-wall-time={float(value)} is invalid: must be a positive" in proc.stderr
    assert not (tmp_path / "r").exists(), "nothing is written for a refused command"


def test_the_step_size_anneals_linearly_from_the_learning_rate_to_the_final_one(tmp_path, run_training, tiny_residual_run):
    from stable_baselines3 import PPO

    run_dir = tmp_path / "run"
    run_training(run_dir, "--total-timesteps", "512", "--learning-rate", "1e-3", "--final-learning-rate", "1e-4")
    schedule = PPO.load(str(run_dir / "final_model.zip"), device="cpu").lr_schedule
    assert (
        schedule(1.0) == pytest.approx(1e-3) and schedule(0.5) == pytest.approx(5.5e-4) and schedule(0.0) == pytest.approx(1e-4)
    )
    # a run without --final-learning-rate (the session's tiny residual run: no second training)
    stored = json.loads((tiny_residual_run / "args.json").read_text())
    assert stored["final_learning_rate"] is None
    schedule = PPO.load(str(tiny_residual_run / "final_model.zip"), device="cpu").lr_schedule
    assert schedule(1.0) == schedule(0.0) == pytest.approx(stored["learning_rate"]), "without it the step size stays constant"


def test_a_final_learning_rate_that_is_not_positive_is_refused_by_name(tmp_path):
    cmd = [sys.executable, "-m", "train.ppo", "--run-dir", str(tmp_path / "r"), "--final-learning-rate", "0"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "--final-learning-rate=0.0 is invalid: must be a positive step size" in proc.stderr


def test_training_reward_weights_change_the_training_episodes_only():
    from train.ppo import parse_args, scenario_config, scenario_overrides, training_config

    args = parse_args(["--scenario", "funnel", "--train-reward", "collision=100", "clearance_violation=5"])
    trained = training_config(args).reward
    scored = scenario_config(args.scenario, scenario_overrides(args, evaluation=True), args.set).reward
    assert (trained.collision, trained.clearance_violation) == (100.0, 5.0)
    assert (scored.collision, scored.clearance_violation) == (10.0, 1.0), "the evaluations keep the scenario's reward"


@pytest.mark.parametrize("item", ["collision", "speed=3", "=4"])
def test_a_malformed_training_reward_is_refused_by_name(item, capsys):
    from train.ppo import parse_args

    with pytest.raises(SystemExit) as stop:
        parse_args(["--train-reward", item])
    assert stop.value.code == 2
    assert f"--train-reward {item!r} is invalid: must be FIELD=VALUE with FIELD one of formation_error" in capsys.readouterr().err
