"""The leaderboard's grid, cells and report, without training: arguments, cell states, recipe commands, the JSON's form."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from train import leaderboard
from train.leaderboard import Cell, build_leaderboard, cell_state, parse_args, recipe_command, select_cells


def test_quick_gives_the_defaults_of_the_tiny_grid_and_explicit_flags_win():
    args = parse_args(["--quick", "--seeds", "4", "5", "6"])
    assert args.scenarios == leaderboard.QUICK["scenarios"] and args.budget == leaderboard.QUICK["budget"]
    assert args.seeds == (4, 5, 6), "a flag given beside --quick replaces its default"
    assert args.recipe_flags == leaderboard.QUICK["recipe_flags"]
    assert parse_args(["--quick", "--", "--num-envs", "2"]).recipe_flags == ("--num-envs", "2")
    assert parse_args([]).learners == tuple(leaderboard.LEARNERS), "every registered learner by default"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--scenarios", "atlantis"], "unknown scenario 'atlantis'"),
        (["--learners", "dqn"], "unknown learner 'dqn'"),
        (["--seeds", "1", "1"], "--seeds=[1, 1] must name at least one value, none twice"),
        (["--budget", "0"], "--budget=0 is invalid"),
    ],
)
def test_bad_arguments_are_refused_naming_them(argv, message, capsys):
    with pytest.raises(SystemExit):
        parse_args(argv)
    assert message in capsys.readouterr().err


def test_cells_patterns_select_a_part_of_the_grid_and_a_pattern_that_matches_nothing_is_refused():
    args = parse_args(["--scenarios", "open_water", "transit", "--learners", "ppo", "--seeds", "0", "1"])
    cells = leaderboard.grid_cells(args)
    assert [c.name for c in cells] == [
        "open_water__ppo__seed0",
        "open_water__ppo__seed1",
        "transit__ppo__seed0",
        "transit__ppo__seed1",
    ]
    assert [c.name for c in select_cells(cells, ["transit__*", "*__seed0"])] == [
        "open_water__ppo__seed0",
        "transit__ppo__seed0",
        "transit__ppo__seed1",
    ]
    with pytest.raises(ValueError, match="'funnel__\\*' matches no cell of the grid"):
        select_cells(cells, ["funnel__*"])


def test_the_recipe_command_trains_on_the_scenario_and_holds_out_the_evaluation_seeds(tmp_path):
    args = parse_args(
        ["--learners", "ppo", "--budget", "1000", "--eval-points", "4", "--eval-seed", "500", "--eval-episodes", "3"]
    )
    cell = Cell(scenario="transit", learner="ppo", seed=2)
    command = recipe_command(args, cell, tmp_path, resume=False)
    assert command[1:3] == ["-m", leaderboard.get_learner("ppo").module]
    flags = dict(itertools.pairwise(command))
    assert flags["--scenario"] == "transit" and flags["--seed"] == "2" and flags["--total-timesteps"] == "1000"
    assert flags["--eval-seeds"] == "500-502" and flags["--eval-episodes"] == "3" and flags["--eval-freq"] == "250"
    assert "--resume" not in command and recipe_command(args, cell, tmp_path, resume=True)[-1] == "--resume"


def test_cell_states_follow_the_files_a_recipe_leaves(tmp_path):
    assert cell_state(tmp_path / "absent") == "new"
    (tmp_path / "checkpoints").mkdir()
    assert cell_state(tmp_path) == "new", "a run without a checkpoint cannot resume"
    (tmp_path / "checkpoints" / "ckpt_256_steps.zip").write_bytes(b"")
    assert cell_state(tmp_path) == "interrupted"
    (tmp_path / "final_model.zip").write_bytes(b"")
    (tmp_path / "throughput.json").write_text("{}")
    assert cell_state(tmp_path) == "trained"
    (tmp_path / leaderboard.CELL_FILE).write_text("{}")
    assert cell_state(tmp_path) == "evaluated"


def test_cell_states_follow_the_files_the_rllib_recipe_leaves(tmp_path):
    (tmp_path / "checkpoints" / "iter_000003").mkdir(parents=True)
    assert cell_state(tmp_path) == "new", "an RLlib checkpoint without its progress.json cannot resume"
    (tmp_path / "checkpoints" / "iter_000003" / "progress.json").write_text("{}")
    assert cell_state(tmp_path) == "interrupted"
    (tmp_path / "final").mkdir()
    (tmp_path / "throughput.json").write_text("{}")
    assert cell_state(tmp_path) == "interrupted", "a final/ without the shared module is not a finished checkpoint"
    (tmp_path / "final" / "learner_group" / "learner" / "rl_module" / "shared").mkdir(parents=True)
    assert cell_state(tmp_path) == "trained"


def _episodes(returns, collisions=0.0):
    return [
        {
            "seed": k,
            "return": r,
            "collisions": collisions,
            "success": 1.0,
            "final_formation_error_m": 0.5,
            "final_barycenter_error_m": 1.0,
        }
        for k, r in enumerate(returns)
    ]


def _record(args, cell, returns, collisions=0.0):
    training = {"agent_steps": args.budget, "wall_time_s": 10.0, "agent_steps_per_s": 100.0, "env_share": None}
    return {
        "cell": cell.name,
        "scenario": cell.scenario,
        "learner": cell.learner,
        "seed": cell.seed,
        "key": leaderboard.cell_key(args, cell),
        "episodes": _episodes(returns, collisions),
        "curve": [{"timesteps": 0, "mean_return": -100.0, "nsb_mean_return": -10.0}],
        "training": training,
    }


def test_the_report_scores_nsb_1_and_random_0_and_aggregates_the_seeds_finished_everywhere():
    args = parse_args(
        ["--scenarios", "open_water", "transit", "--learners", "ppo", "--seeds", "0", "1", "2", "--bootstrap-reps", "200"]
    )
    scripted = {
        "open_water": {
            "nsb": _episodes([-10.0, -12.0]),
            "motor_schema": _episodes([-8.0, -9.0]),
            "random": _episodes([-100.0, -300.0]),
        },
        "transit": {
            "nsb": _episodes([-20.0, -20.0]),
            "motor_schema": _episodes([-25.0, -25.0]),
            "random": _episodes([-220.0, -220.0]),
        },
    }
    records = {}
    for scenario, returns in (("open_water", [-56.0, -56.0]), ("transit", [-120.0, -120.0])):
        for seed in (0, 1):
            cell = Cell(scenario=scenario, learner="ppo", seed=seed)
            records[cell.name] = _record(args, cell, returns, collisions=float(seed))
    seed2 = Cell(scenario="open_water", learner="ppo", seed=2)
    records[seed2.name] = _record(args, seed2, [-11.0, -11.0])  # seed 2 has not finished transit

    board = build_leaderboard(args, records, scripted)

    assert set(board) >= {"policies", "scenarios", "cells", "grid", "machine"}
    assert list(board["policies"]) == ["ppo", "nsb", "motor_schema", "random"]
    for name, entry in board["policies"].items():
        score = entry["normalized_score"]
        assert set(score) == {"iqm", "mean", "ci95"} and set(score["ci95"]) == {"iqm", "mean"}, name
        assert {"collision_rate", "final_formation_error_m", "final_barycenter_error_m"} <= set(entry), name
    nsb, random = board["policies"]["nsb"]["normalized_score"], board["policies"]["random"]["normalized_score"]
    assert nsb["iqm"] == nsb["mean"] == 1.0 and nsb["ci95"]["iqm"] == [1.0, 1.0]
    assert random["iqm"] == random["mean"] == 0.0
    for scenario in args.scenarios:
        detail = board["scenarios"][scenario]["policies"]
        assert detail["nsb"]["normalized_score"]["mean"] == 1.0 and detail["random"]["normalized_score"]["mean"] == 0.0
    # ppo: (-56 - -200) / (-11 - -200) = 144/189 on open_water, (-120 - -220) / 200 = 0.5 on transit, seeds 0 and 1 only
    ppo = board["policies"]["ppo"]
    assert ppo["runs"] == 2 and ppo["seeds"] == [0, 1]
    assert ppo["normalized_score"]["mean"] == pytest.approx((144 / 189 + 0.5) / 2)
    assert ppo["collision_rate"] == 0.5, "seed 1's episodes collide, seed 0's do not"
    assert ppo["training"]["cells"] == 5 and ppo["training"]["env_share"] is None
    assert board["scenarios"]["open_water"]["policies"]["ppo"]["runs"] == 3
    assert board["cells"]["open_water__ppo__seed2"]["normalized_score"] == pytest.approx(1.0)
    assert board["grid"]["missing"] == ["transit__ppo__seed2"] and board["grid"]["finished"] == 5
    assert board["cells"]["transit__ppo__seed0"]["curve"] == [{"timesteps": 0, "normalized_score": pytest.approx(0.6)}]
    json.dumps(board, allow_nan=False)
    text = leaderboard.markdown(board)
    assert board["grid"]["command"] in text and "Missing: transit__ppo__seed2" in text


def test_a_finished_cell_computed_with_other_settings_is_not_reused(tmp_path):
    args = parse_args(["--learners", "ppo", "--budget", "1000"])
    cell = Cell(scenario="open_water", learner="ppo", seed=0)
    (tmp_path / leaderboard.CELL_FILE).write_text(json.dumps(_record(args, cell, [-1.0])))
    assert leaderboard.load_cell(args, cell, tmp_path)["cell"] == cell.name
    with pytest.raises(ValueError, match="budget: stored 1000, this grid 2000"):
        leaderboard.load_cell(parse_args(["--learners", "ppo", "--budget", "2000"]), cell, tmp_path)


def test_the_normalised_score_refuses_references_that_give_no_scale():
    from train.stats import normalized_score

    np.testing.assert_array_equal(normalized_score([-200.0, -10.0, 0.0], -200.0, -10.0), [0.0, 1.0, 200 / 190])
    with pytest.raises(ValueError, match="must be finite and differ"):
        normalized_score(1.0, -5.0, -5.0)


@pytest.mark.parametrize("name", sorted(leaderboard.LEARNERS))
def test_every_learners_recipe_accepts_the_cell_command(name, tmp_path):
    import importlib

    from train import ppo

    args = parse_args(["--learners", name, "--max-time", "5", "--", "--verbose", "0"])
    command = recipe_command(args, Cell(scenario="open_water", learner=name, seed=1), tmp_path, resume=True)
    recipe = importlib.import_module(leaderboard.get_learner(name).module)
    if hasattr(recipe, "parse_args"):
        parsed = recipe.parse_args(command[3:])
    else:  # a sibling recipe of train.ppo: its main parses train.ppo's arguments with its own defaults
        parsed = ppo.parse_args(command[3:], getattr(recipe, "SCRATCH_DEFAULTS", None))
    assert (parsed.scenario, parsed.seed, parsed.run_dir, parsed.resume) == ("open_water", 1, str(tmp_path), True)
    assert (parsed.total_timesteps, parsed.max_time, parsed.eval_max_time) == (args.budget, 5.0, 5.0)
    assert parsed.throughput_seconds == 0.0 and parsed.torch_threads == 1 and not parsed.progress_bar
