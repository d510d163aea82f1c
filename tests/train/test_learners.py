"""The learner registry: every entry names a recipe that accepts its flags, trains, resumes and is scored by evaluate."""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest

from train.learners import LEARNERS, get_learner
from usv_formation_env.cli import main
from usv_formation_env.evaluation import evaluate, policy_names


def _parse(name: str, *extra: str):
    learner = LEARNERS[name]
    recipe = importlib.import_module(learner.module)
    if hasattr(recipe, "parse_args"):
        return recipe.parse_args([*learner.flags, *extra])
    # a sibling recipe of train.ppo: its main parses train.ppo's arguments with its own defaults
    from train import ppo

    return ppo.parse_args([*learner.flags, *extra], getattr(recipe, "SCRATCH_DEFAULTS", None))


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_every_learner_runs_a_recipe_that_accepts_its_flags(name):
    learner = LEARNERS[name]
    assert _parse(name, "--scenario", "open_water").scenario == "open_water"
    assert learner.name == name and learner.description
    assert f"{learner.policy}:ARG" in policy_names(), f"evaluate has no policy kind {learner.policy!r} for {name}"


def test_the_issue_names_its_learners():
    assert {"ppo", "sac", "residual_ppo", "residual_sac", "ppo_centralized"} <= set(LEARNERS)
    assert _parse("residual_sac").action_mode == "residual" and _parse("sac").action_mode == "velocity"


def test_an_unknown_learner_is_refused_listing_the_known_ones():
    with pytest.raises(ValueError, match="unknown learner 'dqn'; known: ppo"):
        get_learner("dqn")


def _settings(run_dir: Path) -> list[str]:
    return list(json.loads((run_dir / "args.json").read_text())["set"])


RETRAINED = ("sac",)
"""The learners whose run is trained twice (:func:`test_a_retrained_run_reproduces_its_model_and_evaluations`); its second
run then takes the checks of :func:`test_every_learner_trains_resumes_and_is_scored_deterministically_by_evaluate`."""

EXTENDED_RETRAINED = ("ppo_centralized",)
"""Learners also trained twice in the extended checks (``--extended``); CI trains them once."""

SAME_RECIPE = {"residual_sac": "sac", "residual_ppo": "tests/train/test_resume.py"}
"""Learners whose recipe module another check trains and resumes in CI (the value): their own run is an extended
check. The registry's flags of each are parsed in CI (:func:`test_every_learner_runs_a_recipe_that_accepts_its_flags`)."""

FIRST_RUN = ("--total-timesteps", "256", "--checkpoint-freq", "256")
"""The first run of every learner: 256 agent-steps, a checkpoint at the end of it."""


def _resumes_and_is_scored_deterministically_by_evaluate(name: str, run_dir: Path, run_training, capsys) -> None:
    """The checks after a learner's first run (:data:`FIRST_RUN`) into ``run_dir``: it resumes to 512 agent-steps from its
    checkpoint, and evaluate (the CLI and the library) scores the resumed model deterministically."""
    learner = LEARNERS[name]
    assert (run_dir / "checkpoints" / "ckpt_256_steps.zip").is_file(), sorted(p.name for p in (run_dir / "checkpoints").iterdir())
    resume = ("--total-timesteps", "512", "--checkpoint-freq", "256", "--eval-freq", "0", "--resume")
    proc = run_training(run_dir, *resume, module=learner.module, flags=learner.flags)
    assert "resuming" in proc.stderr and "ckpt_256_steps" in proc.stderr

    throughput = json.loads((run_dir / "throughput.json").read_text())
    assert throughput["num_timesteps"] >= 512, "every recipe counts agent-steps"
    assert throughput["env_seconds"] > 0 and 0 < throughput["env_share"] <= 1, throughput
    assert throughput["eval_seconds"] > 0

    spec = f"{learner.policy}:{run_dir}"
    out = run_dir.parent / "evaluation.json"
    args = ["evaluate", "--policy", spec, "--episodes", "1", "--seed", "900000", "--max-time", "3", "--json", str(out)]
    for setting in _settings(run_dir):
        args += ["--set", setting]
    assert main(args) == 0, capsys.readouterr().err[-3000:]  # the CLI in this process: no second interpreter to start
    scored = json.loads(out.read_text())["policies"][spec]["return"]["mean"]

    first, second = (
        evaluate([spec], ["paper2006"], [900000, 900001], max_time=3.0, overrides=_settings(run_dir)).episodes["paper2006"][spec]
        for _ in range(2)
    )
    assert first == second, "a loaded model is evaluated deterministically"
    assert first[0]["return"] == scored, "the CLI and the library score the same episode"
    if learner.module == "train.sac":  # the replay buffer: reloaded on resume, and only the newest one kept
        checkpoints = run_dir / "checkpoints"
        assert "no replay buffer" not in proc.stderr
        assert sorted(p.name for p in checkpoints.glob("ckpt_replay_buffer_*")) == ["ckpt_replay_buffer_512_steps.pkl"]
        assert (checkpoints / "ckpt_256_steps.zip").is_file(), "models and normalisation of every checkpoint are kept"
        assert list((run_dir / "tb").glob("SAC_1/events.out.tfevents.*")), "no TensorBoard log"


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=pytest.mark.extended) if n in SAME_RECIPE else n for n in sorted(LEARNERS) if n not in RETRAINED],
)
def test_every_learner_trains_resumes_and_is_scored_deterministically_by_evaluate(name, tmp_path, run_training, capsys):
    """The learners of :data:`RETRAINED` take these checks in the retrained test, on its second run."""
    learner = LEARNERS[name]
    run_dir = tmp_path / name
    run_training(run_dir, *FIRST_RUN, "--eval-freq", "0", module=learner.module, flags=learner.flags, fresh_process=True)
    _resumes_and_is_scored_deterministically_by_evaluate(name, run_dir, run_training, capsys)


@pytest.mark.slow
@pytest.mark.parametrize("name", [*RETRAINED, *(pytest.param(n, marks=pytest.mark.extended) for n in EXTENDED_RETRAINED)])
def test_a_retrained_run_reproduces_its_model_and_evaluations(name, tmp_path, run_training, capsys):
    """Same seed, same machine, one torch thread: the same weights and the same held-out evaluations, exactly.

    The second run then resumes and is scored by evaluate as every learner's run is."""
    import csv

    import torch

    learner = LEARNERS[name]
    runs = [tmp_path / "first", tmp_path / "second"]
    for run_dir in runs:
        run_training(run_dir, *FIRST_RUN, "--eval-freq", "128", module=learner.module, flags=learner.flags, fresh_process=True)
    rows = []
    for run_dir in runs:
        with open(run_dir / "evaluations.csv", newline="") as f:
            rows.append([{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(f)])
    assert rows[0] == rows[1] and len(rows[0]) == 3
    weights = [_policy_weights(run_dir) for run_dir in runs]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    _resumes_and_is_scored_deterministically_by_evaluate(name, runs[1], run_training, capsys)


def _policy_weights(run_dir: Path) -> dict:
    """The policy's state dict of the run's final model (read from the SB3 zip, no env needed)."""
    import io
    import zipfile

    import torch

    with zipfile.ZipFile(run_dir / "final_model.zip") as archive:
        return torch.load(io.BytesIO(archive.read("policy.pth")), map_location="cpu")
