"""The RLlib recipe (``train/rllib.py``) and its policy loader (``baselines/rllib.py``): env, module, a tiny run.

Ray stays on this machine: the recipe's local cluster binds every node to 127.0.0.1
(``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``) and is shut down when the run ends.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # read by Ray when imported: every node on 127.0.0.1
pytest.importorskip("ray.rllib", reason="the rllib extra is not installed")

import usv_formation_env as usv
from train.rllib import FleetMultiAgentEnv, FleetPPOModule, module_spec, parse
from usv_formation_env import cli

REPO = Path(__file__).resolve().parents[2]
LOOPBACK = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_worker_niceness": "0"}
"""Every node on 127.0.0.1; Ray's workers at the default niceness, not its 15, so that they share the CPU with the
other xdist worker's tests instead of waiting for it (docs/scale-out.md)."""


def test_the_env_is_the_pettingzoo_env_step_for_step():
    ours = FleetMultiAgentEnv({"scenario": "funnel", "overrides": {"max_time": 1.0}, "action_mode": "residual"})
    theirs = usv.parallel_env(config=usv.make_config("funnel", max_time=1.0), action_mode="residual")
    obs, _ = ours.reset(seed=7)
    expected, _ = theirs.reset(seed=7)
    rng = np.random.default_rng(0)
    steps = 0
    while theirs.agents:
        for agent in theirs.possible_agents:
            np.testing.assert_array_equal(obs[agent], expected[agent])
        actions = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in theirs.possible_agents}
        obs, rewards, terminateds, truncateds, infos = ours.step(actions)
        expected, expected_rewards, _, expected_truncations, expected_infos = theirs.step(actions)
        assert rewards == expected_rewards
        assert infos["usv_3"]["metrics"] == expected_infos["usv_3"]["metrics"]
        assert truncateds["__all__"] == all(expected_truncations.values())
        assert not terminateds["__all__"]
        steps += 1
    assert steps == 10 and truncateds["__all__"] and ours.agents == []


def test_the_env_never_runs_an_excluded_seed_and_shows_the_chosen_fields():
    env = FleetMultiAgentEnv({"scenario": "open_water", "action_mode": "residual", "exclude_seeds": [5], "fields": [0, 1, 2]})
    env.reset(seed=5)
    assert int(env.batch.episode_seeds[0]) != 5
    obs, _ = env.reset(seed=6)
    assert obs["usv_0"].shape == (3,) and env.observation_spaces["usv_0"].shape == (3,)


def test_env_runners_play_apart_episodes():
    from ray.rllib.env.env_context import EnvContext

    # RLlib seeds env i of runner k with seed + k + i: runner 1's env 1 and runner 2's env 0 both get seed + 2
    first = FleetMultiAgentEnv(EnvContext({"scenario": "open_water"}, worker_index=1))
    second = FleetMultiAgentEnv(EnvContext({"scenario": "open_water"}, worker_index=2))
    first.reset(seed=2)
    second.reset(seed=2)
    assert int(first.batch.episode_seeds[0]) == 2 + FleetMultiAgentEnv.RUNNER_SEED_STRIDE
    assert int(second.batch.episode_seeds[0]) == 2 + 2 * FleetMultiAgentEnv.RUNNER_SEED_STRIDE


@pytest.mark.parametrize("mode", ["residual", "velocity"])
def test_the_residual_module_starts_at_nsb(mode):
    import torch
    from gymnasium import spaces
    from ray.rllib.core.columns import Columns

    args = parse(["--action-mode", mode, "--net-arch", "16", "16"])
    spec = module_spec(args)
    spec.observation_space = spaces.Box(-1000.0, 1000.0, (9,), np.float32)
    spec.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    module = spec.build()
    assert isinstance(module, FleetPPOModule)
    obs = torch.as_tensor(np.random.default_rng(1).normal(0.0, 10.0, (64, 9)).astype(np.float32))
    with torch.no_grad():
        inputs = module.forward_exploration({Columns.OBS: obs})[Columns.ACTION_DIST_INPUTS].numpy()
    mean, log_std = inputs[:, :2], inputs[:, 2:]
    np.testing.assert_array_equal(log_std, np.full((64, 2), args.log_std_init, np.float32))
    if mode == "residual":
        np.testing.assert_array_equal(mean, 0.0)  # the deterministic policy is NSB for every observation
    else:
        assert np.abs(mean).max() > 1e-3, "from scratch, the mean is RLlib's initialisation"


def _run(*args: str, timeout: float = 400) -> subprocess.CompletedProcess:
    env = {**os.environ, **LOOPBACK, "PYTHONPATH": str(REPO)}
    out = subprocess.run([sys.executable, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{' '.join(args)} failed:\n{out.stderr[-4000:]}"
    return out


@pytest.mark.slow
def test_a_tiny_run_checkpoints_resumes_and_evaluates_through_the_cli(tmp_path, capsys):
    run_dir = tmp_path / "run"
    common = [
        "-m", "train.rllib", "--scenario", "open_water", "--max-time", "5", "--eval-max-time", "5",
        "--eval-scenarios", "open_water", "--eval-seeds", "100000-100001", "--eval-episodes", "2",
        "--train-batch-size", "400", "--minibatch-size", "200", "--num-epochs", "1", "--learning-rate", "0.01",
        "--checkpoint-freq", "400", "--eval-freq", "0", "--throughput-seconds", "0",
        "--run-dir", str(run_dir),
    ]  # fmt: skip
    first = _run(*common, "--num-env-runners", "1", "--total-timesteps", "800")
    assert "[iter 2] 800 agent-steps" in first.stderr and "collisions" in first.stderr
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == ["iter_000001", "iter_000002"]
    # resumed with the driver sampling (--num-env-runners is a resume override): no env-runner actor to start again
    second = _run(*common, "--num-env-runners", "0", "--total-timesteps", "1200", "--resume")
    assert "resuming" in second.stderr and "[iter 3] 1200 agent-steps" in second.stderr
    with open(run_dir / "evaluations.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["timesteps"]) for r in rows] == [0, 800, 1200]
    assert float(rows[0]["mean_return"]) == pytest.approx(float(rows[0]["nsb_mean_return"]), abs=1e-9)
    assert float(rows[-1]["mean_return"]) != float(rows[-1]["nsb_mean_return"]), "training moved the policy off NSB"
    throughput = json.loads((run_dir / "throughput.json").read_text())
    assert (throughput["num_timesteps"], throughput["num_env_runners"]) == (1200, 0)
    assert list((run_dir / "tb").glob("events.out.tfevents.*")), "no TensorBoard log"

    report = tmp_path / "evaluation.json"
    evaluate = ["evaluate", "--policy", f"rllib:{run_dir}", "--scenario", "open_water", "--episodes", "2", "--seed", "100000"]
    # the CLI in this process (as tests/train/test_learners.py): loading a checkpoint starts no Ray
    assert cli.main([*evaluate, "--max-time", "5", "--json", str(report)]) == 0, capsys.readouterr().err[-3000:]
    scored = json.loads(report.read_text())["policies"][f"rllib:{run_dir}"]
    # the reloaded checkpoint, through the PettingZoo env, is the policy the run evaluated last on the same seeds
    assert scored["return"]["mean"] == pytest.approx(float(rows[-1]["mean_return"]), rel=1e-6)


def test_a_path_without_a_checkpoint_is_refused_by_evaluate(tmp_path):
    from usv_formation_env.config import ConfigError
    from usv_formation_env.evaluation import load_policy

    with pytest.raises(ConfigError, match=r"no RLlib checkpoint at .*: pass a run directory of train/rllib\.py"):
        load_policy(f"rllib:{tmp_path}", lambda mode: usv.parallel_env(scenario="open_water", action_mode=mode))


def test_the_default_run_directory_and_the_mode_defaults():
    args = parse(["--scenario", "funnel", "--action-mode", "velocity", "--seed", "2"])
    assert args.run_dir == "runs/rllib_funnel__velocity__seed2"
    assert (args.log_std_init, args.policy_fields) == (-0.5, ("all",))
    assert (parse([]).log_std_init, parse([]).policy_fields) == (-1.5, ("fleet",))


def test_an_iteration_whose_step_count_is_nan_counts_the_lifetime_counter():
    from train.rllib import sampled_env_steps

    nan = float("nan")
    assert sampled_env_steps({"num_env_steps_sampled": 2048.0}, None, 100) == 2048
    assert sampled_env_steps({"num_env_steps_sampled": nan, "num_env_steps_sampled_lifetime": 6144.0}, 4096.0, 100) == 2048
    assert sampled_env_steps({"num_env_steps_sampled": nan}, None, 100) == 100


def test_the_shipped_model_loads_from_a_relative_path_and_acts_off_nsb(monkeypatch):
    from baselines.rllib import SavedRLlib

    monkeypatch.chdir(REPO)
    saved = SavedRLlib("train/models/rllib_residual_paper2006")
    obs, _ = usv.parallel_env(scenario="paper2006", action_mode="residual").reset(seed=100100)
    actions = saved.act(np.stack(list(obs.values())))
    assert saved.action_mode == "residual" and actions.shape == (8, 2)
    assert 0 < np.abs(actions).max() <= 1, "a trained residual corrects NSB, within the action box"
