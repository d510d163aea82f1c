"""``evaluate(..., batched=True)``: every seed of a policy stepped as one batch gives the one-at-a-time path's metrics."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import usv_formation_env as usv
from usv_formation_env import evaluation
from usv_formation_env.config import ConfigError
from usv_formation_env.evaluation import batch_capable, evaluate, register_policy, run_batched

REPO = Path(__file__).resolve().parents[1]
SCRIPTED = ["nsb", "motor_schema", "random"]
SEEDS = [3, 4, 5]


def both_paths(policies, scenario, seeds=SEEDS, max_time=20.0, **kwargs):
    """(the one-at-a-time result, the batched result) of the same policies, scenario and seeds."""
    one = evaluate(policies, [scenario], seeds, max_time=max_time, **kwargs)
    batch = evaluate(policies, [scenario], seeds, max_time=max_time, batched=True, **kwargs)
    return one, batch


@pytest.mark.parametrize("scenario", ["paper2006", "funnel", "random_current", "funnel_faults"])
def test_the_scripted_policies_score_the_same_episodes_in_a_batch(scenario):
    """A fixed world, procedural worlds of different obstacle counts, currents, and vessels lost mid-episode."""
    one, batch = both_paths(SCRIPTED, scenario)
    for policy in SCRIPTED:
        assert batch.batched[(scenario, policy)] and not one.batched[(scenario, policy)]
        for seed, single, together in zip(SEEDS, one.episodes[scenario][policy], batch.episodes[scenario][policy]):
            assert together == single, f"{policy}, seed {seed}"
    assert batch.to_json() == one.to_json()


def test_random_draws_each_episode_from_its_own_seed_in_a_batch():
    """The random policy's episode of a seed does not depend on the other seeds of the batch."""
    alone = evaluate(["random"], ["open_water"], [7], max_time=5.0, batched=True).episodes["open_water"]["random"]
    among = evaluate(["random"], ["open_water"], [6, 7, 8], max_time=5.0, batched=True).episodes["open_water"]["random"]
    assert among[1] == alone[0] and among[0] != among[1]


def test_a_policy_without_a_batch_act_runs_one_episode_after_the_other(monkeypatch):
    monkeypatch.setattr(evaluation, "_POLICIES", dict(evaluation._POLICIES))

    class Cruise:
        """Every vessel at half speed ahead; no act_batch."""

        def __init__(self, env):
            self.env = env

        def __call__(self, observations):
            return {a: np.array([0.5, 0.0], dtype=np.float32) for a in observations}

    register_policy("cruise", lambda make_env, _: Cruise(make_env("velocity")))
    one, batch = both_paths(["cruise", "nsb"], "open_water", max_time=3.0)
    assert not batch.batched[("open_water", "cruise")] and batch.batched[("open_water", "nsb")]
    assert batch.episodes == one.episodes
    with pytest.raises(TypeError, match="Cruise cannot act in a batch: it needs act_batch"):
        run_batched(Cruise(usv.parallel_env("open_water")), [0])


def test_a_stochastic_policy_without_reset_batch_is_not_batched():
    from baselines import NSBPolicy

    policy = NSBPolicy(usv.parallel_env("open_water"))
    assert batch_capable(policy)
    policy.reset = lambda seed: None
    assert not batch_capable(policy), "reset(seed) without reset_batch(seeds): a batch would not reseed it"


def test_batch_acts_refuse_another_action_mode_or_shape():
    from baselines import MotorSchemaPolicy, NSBPolicy, RandomPolicy

    env = usv.parallel_env("open_water", max_time=1.0)
    batch = usv.batched_env("open_water", num_envs=2, max_time=1.0)
    observations = batch.reset(seed=0)
    residual = usv.batched_env("open_water", num_envs=2, max_time=1.0, action_mode="residual")
    for policy in (NSBPolicy(env), MotorSchemaPolicy(env), RandomPolicy(env, seed=0)):
        assert policy.act_batch(batch, observations).shape == (2, env.config.n_vessels, 2)
        with pytest.raises(ValueError, match=r"observations must be the batched env's array .* got shape \(8, 32\)"):
            policy.act_batch(batch, observations[0])
        with pytest.raises(ValueError, match="the batched env is in action mode 'residual', the policy acts in 'velocity'"):
            policy.act_batch(residual, residual.reset(seed=0))
    random = RandomPolicy(env, seed=0)
    random.batch_rngs = [np.random.default_rng(0)]
    with pytest.raises(ValueError, match="batch_rngs holds 1 generators for a batch of 2 episodes"):
        random.act_batch(batch, observations)


def test_batched_scoring_renders_no_videos(tmp_path):
    with pytest.raises(ConfigError, match="--batched steps the episodes together and renders none"):
        evaluate(["nsb"], ["open_water"], [0], max_time=1.0, batched=True, video_episodes=1, video_dir=tmp_path)


def test_cli_evaluate_batched_writes_the_one_at_a_time_json(tmp_path):
    from usv_formation_env.config import json_safe

    out = tmp_path / "eval.json"
    args = ["--policy", "nsb", "--policy", "random", "--scenario", "transit", "--episodes", "2", "--max-time", "3"]
    proc = subprocess.run(
        [sys.executable, "-m", "usv_formation_env.cli", "evaluate", *args, "--json", str(out), "--batched"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    one = evaluate(["nsb", "random"], ["transit"], [0, 1], max_time=3.0)
    expected = json.loads(json.dumps(json_safe(one.to_json())))
    assert json.loads(out.read_text()) == {**expected, "overrides": []}


# ------------------------------------------------------------------------------------ learned policies
def saved_run(tmp_path: Path, algorithm: str, action_mode: str = "velocity", centralized: bool = False) -> Path:
    """A run directory holding an untrained SB3 model of ``algorithm`` with its output layer scaled up (no training)."""
    pytest.importorskip("stable_baselines3")
    import stable_baselines3
    import torch

    config = usv.make_config("funnel", max_time=20.0)
    if centralized:
        from usv_formation_env.env import CentralizedEnv

        env = CentralizedEnv(config=config, action_mode=action_mode)
    else:
        env = usv.make_vec_env(config=config, num_envs=1, action_mode=action_mode, seed=0)
    model = getattr(stable_baselines3, algorithm)("MlpPolicy", env, seed=0, device="cpu")
    output = model.policy.action_net if algorithm == "PPO" else model.policy.actor.mu
    with torch.no_grad():
        output.weight.mul_(50.0)  # actions far from zero, most of them inside the box
    run_dir = tmp_path / algorithm.lower()
    run_dir.mkdir()
    model.save(run_dir / "final_model.zip")
    (run_dir / "args.json").write_text(json.dumps({"action_mode": action_mode}))
    return run_dir


@pytest.mark.parametrize(
    ("kind", "algorithm", "action_mode", "centralized"),
    [
        ("ppo", "PPO", "velocity", False),
        ("ppo", "PPO", "residual", False),
        ("sac", "SAC", "velocity", False),
        ("ppo_centralized", "PPO", "velocity", True),
    ],
)
def test_a_learned_policy_scores_the_same_episodes_in_a_batch(tmp_path, kind, algorithm, action_mode, centralized):
    """Exactly: one forward pass of n rows per episode, as one at a time (one pass of B * n rows would round otherwise)."""
    spec = f"{kind}:{saved_run(tmp_path, algorithm, action_mode, centralized)}"
    one, batch = both_paths([spec], "funnel")
    assert batch.batched[("funnel", spec)]
    singles, together = one.episodes["funnel"][spec], batch.episodes["funnel"][spec]
    assert len({e["return"] for e in singles}) == len(SEEDS), "the seeds' episodes differ"
    for seed, single, batched in zip(SEEDS, singles, together):
        assert batched == single, f"seed {seed}"
