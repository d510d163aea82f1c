"""PPO trains through faults: a tiny run on the fault scenarios, a vessel lost within its 3 s episodes."""

from __future__ import annotations

import json

import pytest


@pytest.mark.parametrize("scenario", ["funnel_faults", pytest.param("paper2006_vessel_loss", marks=pytest.mark.extended)])
def test_tiny_run_trains_through_a_vessel_loss(tmp_path, scenario, run_training):
    run_dir = tmp_path / scenario
    run_training(
        run_dir,
        "--scenario", scenario,
        "--eval-scenarios", scenario,
        "--action-mode", "residual",
        "--total-timesteps", "512",
        "--set", "faults.loss_time=1.0", "--set", "faults.loss_probability=1.0",
    )  # fmt: skip
    assert (run_dir / "final_model.zip").is_file()
    args = json.loads((run_dir / "args.json").read_text())
    assert args["scenario"] == scenario
    throughput = json.loads((run_dir / "throughput.json").read_text())
    assert throughput["num_timesteps"] >= 512
