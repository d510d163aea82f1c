"""``--curriculum``: one model trained through several scenarios in order, its stages checked up front."""

from __future__ import annotations

import csv
import json

import pytest

from train.ppo import Args, curriculum_stages, parse_args


def test_stages_end_where_their_counts_add_up_and_the_last_takes_the_rest():
    args = Args(curriculum=("open_water:300", "transit:200", "funnel"), total_timesteps=1000)
    assert curriculum_stages(args) == [("open_water", 300), ("transit", 500), ("funnel", 1000)]
    assert curriculum_stages(Args(scenario="transit", total_timesteps=7)) == [("transit", 7)]


def test_the_run_is_named_after_the_last_stage():
    args = parse_args(["--curriculum", "open_water:300", "transit", "--total-timesteps", "1000", "--action-mode", "velocity"])
    assert args.scenario == "transit" and args.run_dir == "runs/transit__velocity__seed0"


@pytest.mark.parametrize(
    ("stages", "message"),
    [
        (["open_sea:10", "transit"], "unknown scenario 'open_sea'"),
        (["open_water:10", "transit:20"], "give it no count"),
        (["open_water", "transit"], "SCENARIO:AGENT_STEPS with a positive count"),
        (["open_water:0", "transit"], "SCENARIO:AGENT_STEPS with a positive count"),
        (["open_water:1000", "transit"], "leaves none of --total-timesteps=1000"),
    ],
)
def test_a_bad_stage_list_is_refused_naming_what_is_wrong(stages, message, capsys):
    with pytest.raises(SystemExit):
        parse_args(["--curriculum", *stages, "--total-timesteps", "1000"])
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_a_curriculum_run_trains_each_stage_in_turn_on_one_model(tmp_path, run_training):
    run_dir = tmp_path / "run"
    proc = run_training(
        run_dir,
        *("--action-mode", "velocity", "--curriculum", "open_water:256", "transit", "--total-timesteps", "512"),
        *("--eval-scenarios", "open_water", "transit", "--eval-freq", "0", "--checkpoint-freq", "256"),
    )
    assert "[curriculum] open_water up to 256" in proc.stderr and "[curriculum] transit up to 512" in proc.stderr
    stored = json.loads((run_dir / "args.json").read_text())
    assert stored["scenario"] == "transit" and stored["curriculum"] == ["open_water:256", "transit"]
    with open(run_dir / "evaluations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    # evaluated at the start, at the end of each stage: both scenarios each time
    assert sorted({int(r["timesteps"]) for r in rows}) == [0, 256, 512]
    assert {r["scenario"] for r in rows} == {"open_water", "transit"}
    assert json.loads((run_dir / "throughput.json").read_text())["num_timesteps"] == 512
    assert (run_dir / "final_model.zip").is_file() and (run_dir / "final_vecnormalize.pkl").is_file()
