"""Resuming an interrupted run continues its step count, its TensorBoard run and its evaluation log."""

from __future__ import annotations

import csv
import json

import pytest


def _eval_steps(run_dir):
    with open(run_dir / "evaluations.csv", newline="") as f:
        return [int(r["timesteps"]) for r in csv.DictReader(f)]


@pytest.mark.slow
def test_resume_continues_from_the_last_checkpoint(tmp_path, run_training):
    run_dir = tmp_path / "run"
    common = ["--action-mode", "residual", "--checkpoint-freq", "256", "--eval-freq", "256"]
    run_training(run_dir, *common, "--total-timesteps", "512")
    first_steps = _eval_steps(run_dir)
    first_events = sorted((run_dir / "tb" / "PPO_1").glob("events.out.tfevents.*"))
    assert (run_dir / "checkpoints" / "ckpt_512_steps.zip").is_file()
    assert (run_dir / "checkpoints" / "ckpt_vecnormalize_512_steps.pkl").is_file()

    # --eval-episodes is not a resume override: the run keeps its stored one (1), and its seeds
    proc = run_training(run_dir, *common, "--total-timesteps", "1024", "--resume", "--eval-episodes", "2")
    assert "resuming" in proc.stderr and "ckpt_512_steps" in proc.stderr

    steps = _eval_steps(run_dir)
    assert steps[: len(first_steps)] == first_steps, "the first run's evaluations are kept"
    assert max(steps) >= 1024 and min(steps[len(first_steps) :]) > 512, "the resumed run continues the step count"
    with open(run_dir / "evaluations.csv", newline="") as f:
        assert {r["episodes"] for r in csv.DictReader(f)} == {"1"}, "a resumed run evaluates on its own seeds"
    assert sorted((run_dir / "tb").iterdir()) == [run_dir / "tb" / "PPO_1"], "the resumed run logs into the same TensorBoard run"
    events = sorted((run_dir / "tb" / "PPO_1").glob("events.out.tfevents.*"))
    assert set(first_events) < set(events), "the first run's TensorBoard events are kept"
    assert json.loads((run_dir / "throughput.json").read_text())["num_timesteps"] == 1024
    assert (run_dir / "checkpoints" / "ckpt_1024_steps.zip").is_file()


def test_evaluation_logs_of_earlier_versions_are_read_and_extended_in_their_columns(tmp_path):
    from train.ppo import EVAL_COLUMNS, append_evaluations, read_evaluations

    old = [c.replace("mean_last_", "mean_final_") for c in EVAL_COLUMNS]  # the header before the rename
    path = tmp_path / "evaluations.csv"
    path.write_text(",".join(old) + "\n" + ",".join(str(k) for k in range(len(old))) + "\n")
    row = {name: f"new-{name}" for name in EVAL_COLUMNS}
    append_evaluations(path, [row])
    assert path.read_text().splitlines()[0] == ",".join(old), "an old log keeps its header"
    first, second = read_evaluations(path)
    assert list(first) == list(EVAL_COLUMNS) and first["mean_last_formation_error_m"] == str(
        old.index("mean_final_formation_error_m")
    )
    assert second == row, "rows appended to an old log read back under the new names"
    fresh = tmp_path / "fresh.csv"
    append_evaluations(fresh, [row])
    assert read_evaluations(fresh) == [row]
