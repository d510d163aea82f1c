"""RLlib cells in the leaderboard: ``rllib_residual_ppo`` trains with ``train.rllib``, is resumed, and is scored by batch."""

from __future__ import annotations

import json
import shutil

import pytest

from train import leaderboard
from train.leaderboard import Cell, cell_state, parse_args, recipe_command
from usv_formation_env.evaluation import evaluate

pytest.importorskip("ray")
pytest.importorskip("rliable")

LEARNER = "rllib_residual_ppo"
TINY_RLLIB = (
    "--num-env-runners", "0", "--num-envs-per-env-runner", "1", "--train-batch-size", "256", "--minibatch-size", "128",
    "--num-epochs", "1",
)  # fmt: skip
"""One RLlib iteration of 256 agent-steps (32 steps of the 8 vessels), sampled in the driver."""


def test_the_rllib_recipe_accepts_the_cell_command(tmp_path):
    from train import rllib

    args = parse_args(["--learners", LEARNER, "--max-time", "5", "--eval-seed", "500", "--eval-episodes", "3"])
    command = recipe_command(args, Cell(scenario="funnel", learner=LEARNER, seed=1), tmp_path, resume=True)
    assert command[1:3] == ["-m", "train.rllib"]
    parsed = rllib.parse(command[3:])
    assert (parsed.scenario, parsed.seed, parsed.run_dir, parsed.resume) == ("funnel", 1, str(tmp_path), True)
    assert (parsed.total_timesteps, parsed.max_time, parsed.eval_max_time) == (args.budget, 5.0, 5.0)
    assert parsed.action_mode == "residual" and parsed.eval_seeds == "500-502" and parsed.eval_episodes == 3
    assert parsed.throughput_seconds == 0.0 and parsed.torch_threads == 1 and not parsed.progress_bar


@pytest.fixture(scope="module", name="rllib_cell")
def _rllib_cell(tmp_path_factory):
    """A one-cell grid of the RLlib learner, trained and scored: its argv, cell directory and cell record."""
    out = tmp_path_factory.mktemp("rllib_grid")
    argv = ["--scenarios", "open_water", "--learners", LEARNER, "--seeds", "0", "--budget", "256", "--eval-episodes", "3",
            "--eval-points", "1", "--max-time", "5", "--bootstrap-reps", "200", "--out", str(out), "--", *TINY_RLLIB]  # fmt: skip
    assert leaderboard.main(argv) == 0
    directory = out / "cells" / f"open_water__{LEARNER}__seed0"
    return argv, directory, json.loads((directory / leaderboard.CELL_FILE).read_text())


@pytest.mark.slow
def test_an_rllib_cell_trains_is_scored_by_batch_and_enters_the_report(rllib_cell, tmp_path):
    _, directory, record = rllib_cell
    assert record["policy"] == "rllib" and record["evaluation_batched"] is True
    assert record["training"]["agent_steps"] >= 256 and record["training"]["agent_steps_per_s"] > 0
    assert record["overrides"] == ["env.action_frame=heading"], "scored in the frame it was trained in"

    spec = f"rllib:{directory}"
    seeds = [e["seed"] for e in record["episodes"]]
    one_by_one = evaluate([spec], ["open_water"], seeds, max_time=5.0, overrides=record["overrides"])
    for batched, single in zip(record["episodes"], one_by_one.episodes["open_water"][spec]):
        assert {k: v for k, v in batched.items() if k != "seed"} == pytest.approx(single, rel=1e-6, abs=1e-9)

    board = json.loads((directory.parents[1] / "leaderboard.json").read_text())
    assert board["policies"][LEARNER]["runs"] == 1 and board["grid"]["missing"] == []
    assert isinstance(board["policies"][LEARNER]["normalized_score"]["iqm"], float)

    # without its record, the cell is one to resume: its checkpoints/iter_N/ are what --resume restores
    interrupted = tmp_path / directory.name
    shutil.copytree(directory, interrupted, ignore=shutil.ignore_patterns(leaderboard.CELL_FILE, "throughput.json"))
    assert cell_state(interrupted) == "interrupted"


@pytest.mark.slow
@pytest.mark.extended
def test_an_interrupted_rllib_cell_resumes_from_its_checkpoint(rllib_cell):
    """Extended: RLlib's resume is checked in CI by the tiny run of tests/train/test_rllib.py, the grid's by the SB3
    cells of tests/train/test_leaderboard_quick.py; this one trains a second time (Ray starts again, ~20 s)."""
    argv, directory, record = rllib_cell
    for path in (directory / leaderboard.CELL_FILE, directory / "throughput.json"):
        path.unlink()
    assert cell_state(directory) == "interrupted", "its checkpoints/iter_N/ are what --resume restores"
    assert leaderboard.main(argv) == 0
    assert "resuming" in (directory / "train.log").read_text()
    again = json.loads((directory / leaderboard.CELL_FILE).read_text())
    assert again["training"]["resumed"] == 1 and again["episodes"] == record["episodes"]
