"""Resuming an interrupted run continues its step count, its TensorBoard run and its evaluation log."""

from __future__ import annotations

import csv
import json


def _eval_steps(run_dir):
    with open(run_dir / "evaluations.csv", newline="") as f:
        return [int(r["timesteps"]) for r in csv.DictReader(f)]


def test_resume_continues_from_the_last_checkpoint(tmp_path, run_training):
    run_dir = tmp_path / "run"
    common = ["--action-mode", "residual", "--checkpoint-freq", "256", "--eval-freq", "256"]
    run_training(run_dir, *common, "--total-timesteps", "512")
    first_steps = _eval_steps(run_dir)
    first_events = sorted((run_dir / "tb" / "PPO_1").glob("events.out.tfevents.*"))
    assert (run_dir / "checkpoints" / "ckpt_512_steps.zip").is_file()
    assert (run_dir / "checkpoints" / "ckpt_vecnormalize_512_steps.pkl").is_file()

    proc = run_training(run_dir, *common, "--total-timesteps", "1024", "--resume")
    assert "resuming" in proc.stderr and "ckpt_512_steps" in proc.stderr

    steps = _eval_steps(run_dir)
    assert steps[: len(first_steps)] == first_steps, "the first run's evaluations are kept"
    assert max(steps) >= 1024 and 0 not in steps[len(first_steps) :], "the resumed run continues the step count"
    assert sorted((run_dir / "tb").iterdir()) == [run_dir / "tb" / "PPO_1"], "the resumed run logs into the same TensorBoard run"
    events = sorted((run_dir / "tb" / "PPO_1").glob("events.out.tfevents.*"))
    assert set(first_events) < set(events), "the first run's TensorBoard events are kept"
    assert json.loads((run_dir / "throughput.json").read_text())["num_timesteps"] == 1024
    assert (run_dir / "checkpoints" / "ckpt_1024_steps.zip").is_file()
