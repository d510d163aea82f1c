"""``usv-formation evaluate``: metrics, intervals, the policy registry, determinism and the outputs."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from usv_formation_env import evaluation
from usv_formation_env.config import ConfigError
from usv_formation_env.evaluation import (
    METRICS,
    PolicyNotFoundError,
    evaluate,
    interval,
    load_policy,
    policy_names,
    register_policy,
    run_episode,
)

REPO = Path(__file__).resolve().parents[1]
REQUIRED = (
    "return",
    "formation_error_m",
    "barycenter_error_m",
    "min_clearance_m",
    "clearance_violations",
    "collisions",
    "success",
    "control_effort",
)
BASELINES = ["nsb", "motor_schema", "random"]


def test_required_metrics_are_all_reported():
    assert set(REQUIRED) <= set(METRICS)
    for metric in METRICS:
        assert f"``{metric}``" in evaluation.__doc__, f"metric {metric} is not defined in the module docstring"


def test_t_interval_matches_scipy_and_wilson_interval_stays_in_0_1():
    values = [1.0, 2.5, 2.0, 4.0, 3.5]
    out = interval(values)
    lo, hi = stats.t.interval(0.95, len(values) - 1, loc=np.mean(values), scale=stats.sem(values))
    assert out["mean"] == pytest.approx(2.6) and out["ci95"] == pytest.approx([lo, hi])
    assert interval([3.0, 3.0, 3.0]) == {"mean": 3.0, "ci95": [3.0, 3.0]}
    assert interval([7.0]) == {"mean": 7.0, "ci95": [None, None]}
    every = interval([1.0] * 20, proportion=True)
    assert every["mean"] == 1.0 and every["ci95"] == pytest.approx([0.8389, 1.0], abs=1e-4)  # Wilson, 20/20
    half = interval([0.0, 1.0] * 10, proportion=True)
    assert half["ci95"] == pytest.approx([0.2993, 0.7007], abs=1e-4)


def test_registry_resolves_names_and_explains_errors():
    assert {"nsb", "motor_schema", "random", "ppo:ARG"} <= set(policy_names())
    with pytest.raises(PolicyNotFoundError, match="known policies: nsb, motor_schema, random, ppo:ARG"):
        evaluate(["nsb", "bogus"], ["paper2006"], [0])
    with pytest.raises(PolicyNotFoundError, match="takes no argument"):
        load_policy("nsb:x", lambda mode: None)
    with pytest.raises(PolicyNotFoundError, match="needs an argument"):
        load_policy("ppo", lambda mode: None)
    with pytest.raises(ConfigError, match=r"no PPO model at runs/missing\.zip"):
        evaluate(["ppo:runs/missing.zip"], ["paper2006"], [0], max_time=0.2)  # the loader: baselines/ppo.py, tests/train
    with pytest.raises(ValueError, match="already registered"):
        register_policy("nsb", lambda make_env, arg: None)


def test_a_registered_prefix_loader_gets_its_argument(monkeypatch):
    from baselines import NSBPolicy

    monkeypatch.setattr(evaluation, "_POLICIES", dict(evaluation._POLICIES))
    seen = []

    def loader(make_env, argument):
        seen.append(argument)
        return NSBPolicy(make_env("residual"))  # zero residuals: NSB through the residual mode

    register_policy("zero-residual", loader, prefix=True)
    result = evaluate(["zero-residual:some/path", "nsb"], ["paper2006"], [3], max_time=1.0)
    assert seen == ["some/path"]
    a, b = (result.episodes["paper2006"][p][0] for p in ("zero-residual:some/path", "nsb"))
    assert a == b, "a zero residual must reproduce NSB exactly"


def test_episode_metrics_follow_their_definitions():
    import usv_formation_env as usv
    from baselines import NSBPolicy

    env = usv.parallel_env(max_time=15.0)
    policy = NSBPolicy(env)
    metrics, frames = run_episode(env, policy, seed=2)
    assert frames == []
    # Replay the same episode and recompute each metric from the per-step infos.
    obs, _ = env.reset(seed=2)
    rewards, fe, be, t = [], [], [], []  # t: the step times
    while env.agents:
        obs, r, _, _, infos = env.step(policy(obs))
        info = infos["usv_0"]["metrics"]
        rewards.append(r["usv_0"])
        fe.append(info["formation_error_m"])
        be.append(info["barycenter_error_m"])
        t.append(info["time_s"])
    last = np.arange(len(t)) >= len(t) - 100  # the last 10 s of 0.1 s steps
    assert metrics["return"] == pytest.approx(sum(rewards), rel=1e-12)
    assert metrics["formation_error_m"] == pytest.approx(np.mean(fe))
    assert metrics["final_formation_error_m"] == pytest.approx(np.mean(np.asarray(fe)[last]))
    assert metrics["barycenter_error_m"] == pytest.approx(np.mean(be))
    assert metrics["final_barycenter_error_m"] == pytest.approx(np.mean(np.asarray(be)[last]))
    assert last.sum() == 100
    assert metrics["min_clearance_m"] == info["episode_min_clearance_m"]
    assert metrics["clearance_violations"] == info["clearance_violations"]
    assert metrics["collisions"] == info["collisions"] == 0
    assert metrics["success"] == 1.0
    assert metrics["control_effort"] == info["mean_control_effort"]


def test_same_seeds_give_the_same_table_in_any_order():
    seeds = [5, 6, 7]
    kwargs = {"max_time": 3.0}
    first = evaluate(BASELINES, ["random_obstacles"], seeds, **kwargs)
    again = evaluate(BASELINES, ["random_obstacles"], seeds, **kwargs)
    assert first.to_json() == again.to_json()
    assert first.episodes == again.episodes
    assert first.table("random_obstacles") == again.table("random_obstacles")
    reordered = evaluate(list(reversed(BASELINES)), ["random_obstacles"], list(reversed(seeds)), **kwargs)
    for policy in BASELINES:
        assert reordered.episodes["random_obstacles"][policy] == first.episodes["random_obstacles"][policy][::-1]
    other = evaluate(["random"], ["random_obstacles"], [8, 9, 10], **kwargs)
    assert other.episodes["random_obstacles"]["random"] != first.episodes["random_obstacles"]["random"]


def test_json_csv_and_plot(tmp_path):
    result = evaluate(BASELINES, ["paper2006"], [0, 1], max_time=2.0)
    result.write_json(tmp_path / "one.json")
    single = json.loads((tmp_path / "one.json").read_text())
    assert list(single) == ["scenario", "seeds", "policies"]
    assert single["scenario"] == "paper2006" and single["seeds"] == [0, 1]
    assert list(single["policies"]) == BASELINES
    for metrics in single["policies"].values():
        assert list(metrics) == list(METRICS)
        for stat in metrics.values():
            assert set(stat) == {"mean", "ci95"} and len(stat["ci95"]) == 2
            assert stat["ci95"][0] <= stat["mean"] <= stat["ci95"][1]
    result.write_csv(tmp_path / "one.csv")
    with (tmp_path / "one.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 6 and set(rows[0]) == {"scenario", "policy", "seed", *METRICS}
    nsb_returns = [float(r["return"]) for r in rows if r["policy"] == "nsb"]
    assert np.mean(nsb_returns) == pytest.approx(single["policies"]["nsb"]["return"]["mean"])

    several = evaluate(["nsb"], ["paper2006", "random_current"], [0, 1], max_time=2.0)
    doc = several.to_json()
    assert list(doc) == ["scenarios"] and list(doc["scenarios"]) == ["paper2006", "random_current"]
    assert doc["scenarios"]["random_current"] == several.summary("random_current")

    image = pytest.importorskip("PIL.Image")
    pytest.importorskip("matplotlib")
    several.plot(tmp_path / "cmp.png")
    with image.open(tmp_path / "cmp.png") as png:
        assert png.format == "PNG" and min(png.size) > 300


def test_videos_of_chosen_episodes(tmp_path):
    image = pytest.importorskip("PIL.Image")
    pytest.importorskip("matplotlib")
    result = evaluate(["nsb"], ["narrow_channel"], [0, 1], max_time=2.0, video_episodes=1, video_dir=tmp_path, video_every=5)
    assert [p.name for p in result.videos] == ["narrow_channel_nsb_seed0.gif"]
    with image.open(result.videos[0]) as gif:
        assert gif.format == "GIF" and gif.n_frames == 5  # reset + every 5 of 20 steps


def run_cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "usv_formation_env.cli", "evaluate", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=REPO,
    )


def test_cli_evaluate_prints_the_table_and_writes_the_files(tmp_path):
    out = tmp_path / "eval.json"
    result = run_cli(
        "--policy", "nsb", "--policy", "motor_schema", "--policy", "random", "--scenario", "paper2006",
        "--episodes", "2", "--seed", "10", "--max-time", "2", "--json", str(out), "--csv", str(tmp_path / "eval.csv"),
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "| metric | nsb | motor_schema | random |" in result.stdout
    assert "| success (rate) |" in result.stdout and "Student t" in result.stdout
    assert "episode" in result.stderr, "progress should be reported on stderr"
    doc = json.loads(out.read_text())
    assert doc["scenario"] == "paper2006" and doc["seeds"] == [10, 11]
    assert (tmp_path / "eval.csv").exists()


def test_cli_evaluate_errors(capsys):
    """Bad policies and scenarios exit 2 with a message (the CLI's main in this process; tests/test_cli.py runs the
    console command in subprocesses)."""
    from usv_formation_env.cli import main

    for args, message in (
        (("--policy", "ppo:runs/missing", "--max-time", "0.2"), "no PPO model"),
        (("--policy", "nsb", "--policy", "simulated_annealing"), "unknown policy 'simulated_annealing'"),
        (("--scenario", "atlantis"), "unknown scenario 'atlantis'"),
    ):
        assert main(["evaluate", *args, "--episodes", "1"]) == 2, args
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, err
