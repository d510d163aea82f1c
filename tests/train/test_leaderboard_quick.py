"""``python -m train.leaderboard --quick``: the tiny grid trains, reports, is reused, and a retrained cell reproduces its evaluation."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from train import leaderboard

pytest.importorskip("rliable")

QUICK_CELL = "open_water__ppo__seed0"


@pytest.fixture(scope="module")
def quick_grid(tmp_path_factory):
    """The output directory of a finished ``--quick`` grid (computed once per module)."""
    out = tmp_path_factory.mktemp("leaderboard") / "quick"
    assert leaderboard.main(["--quick", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_quick_writes_the_report_of_every_policy_with_nsb_at_1_and_random_at_0(quick_grid):
    board = json.loads((quick_grid / "leaderboard.json").read_text())
    assert list(board["policies"]) == [*leaderboard.QUICK["learners"], "nsb", "motor_schema", "random"]
    for name, entry in board["policies"].items():
        score = entry["normalized_score"]
        assert set(score) == {"iqm", "mean", "ci95"} and all(isinstance(score[k], float) for k in ("iqm", "mean")), name
        lo, hi = score["ci95"]["iqm"]
        assert lo <= score["iqm"] <= hi, name
        assert 0.0 <= entry["collision_rate"] <= 1.0, name
    for name in ("nsb", "random"):
        score = board["policies"][name]["normalized_score"]
        assert score["iqm"] == score["mean"] == (1.0 if name == "nsb" else 0.0)
    for learner in leaderboard.QUICK["learners"]:
        assert board["policies"][learner]["runs"] == len(leaderboard.QUICK["seeds"])
        assert board["policies"][learner]["training"]["agent_steps_per_s"] > 0
    assert board["grid"]["missing"] == [] and board["grid"]["finished"] == 4
    cell = board["cells"][QUICK_CELL]
    assert cell["agent_steps"] >= leaderboard.QUICK["budget"] and len(cell["curve"]) >= 2
    seeds = board["scenarios"]["open_water"]["eval_seeds"]
    assert len(seeds) == leaderboard.QUICK["eval_episodes"]
    stored = json.loads((quick_grid / "cells" / QUICK_CELL / leaderboard.CELL_FILE).read_text())
    assert [e["seed"] for e in stored["episodes"]] == seeds, "per-episode results on the held-out seeds are kept"
    for name in ("leaderboard.md", "learning_curves.png", "performance_profile.png"):
        assert (quick_grid / name).stat().st_size > 0, name
    assert board["grid"]["command"] in (quick_grid / "leaderboard.md").read_text()


@pytest.mark.slow
def test_a_second_run_reuses_the_finished_cells_without_training(quick_grid, monkeypatch):
    before = (quick_grid / "leaderboard.json").read_text()

    def no_training(*args, **kwargs):
        raise AssertionError(f"a finished cell was trained again: {args}")

    monkeypatch.setattr(subprocess, "Popen", no_training)
    assert leaderboard.main(["--quick", "--out", str(quick_grid)]) == 0
    again = json.loads((quick_grid / "leaderboard.json").read_text())
    first = json.loads(before)
    assert again["policies"] == first["policies"] and again["cells"] == first["cells"]


@pytest.mark.slow
def test_a_cell_retrained_with_the_same_seed_reproduces_its_evaluation_exactly(quick_grid, tmp_path):
    out = tmp_path / "again"
    assert leaderboard.main(["--quick", "--out", str(out), "--cells", QUICK_CELL]) == 0
    first = json.loads((quick_grid / "cells" / QUICK_CELL / leaderboard.CELL_FILE).read_text())
    second = json.loads((out / "cells" / QUICK_CELL / leaderboard.CELL_FILE).read_text())
    assert second["episodes"] == first["episodes"]
    assert second["curve"] == [dict(p, wall_time_s=q["wall_time_s"]) for p, q in zip(first["curve"], second["curve"])]
    board = json.loads((out / "leaderboard.json").read_text())
    assert board["grid"]["finished"] == 1 and len(board["grid"]["missing"]) == 3, "the other cells are listed as missing"
    assert board["policies"]["residual_ppo"]["runs"] == 0 and board["policies"]["residual_ppo"]["normalized_score"]["iqm"] is None


@pytest.mark.slow
def test_a_cell_interrupted_in_training_resumes_from_its_last_checkpoint(quick_grid, tmp_path):
    name = "open_water__residual_ppo__seed0"
    argv = ["--quick", "--out", str(tmp_path), "--cells", name]
    directory = tmp_path / "cells" / name
    shutil.copytree(quick_grid / "cells" / name, directory)  # the grid's cell, as `--cells` trains it alone
    for path in (directory / "final_model.zip", directory / "throughput.json", directory / leaderboard.CELL_FILE):
        path.unlink()
    for path in (directory / "checkpoints").glob("*512_steps*"):
        path.unlink()  # as if stopped between the checkpoints at 256 and 512 agent-steps
    assert leaderboard.cell_state(directory) == "interrupted"
    assert leaderboard.main(argv) == 0
    record = json.loads((directory / leaderboard.CELL_FILE).read_text())
    assert record["training"]["resumed"] == 1 and record["training"]["agent_steps"] == leaderboard.QUICK["budget"]
    assert "resuming" in (directory / "train.log").read_text()
    assert Path(json.loads((directory / "args.json").read_text())["run_dir"]) == directory, "the copy records where it ran"
