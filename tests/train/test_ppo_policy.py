"""The trained-model policy: residual initialisation, loading, normalisation and deterministic evaluation."""

from __future__ import annotations

import json

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import NSBPolicy
from baselines.ppo import PPOPolicy, SavedPPO, resolve_model_path
from train.ppo import build_model, make_training_env, parse_args, run_episodes

SHORT = {"max_time": 5.0}
SEEDS = [900000, 900001]


@pytest.fixture(scope="module")
def fresh_residual_model(tmp_path_factory):
    args = parse_args(["--num-envs", "1", "--n-steps", "32", "--batch-size", "128", "--max-time", "5"])
    args.run_dir = str(tmp_path_factory.mktemp("fresh"))
    venv = make_training_env(args, heldout=set(SEEDS))
    yield build_model(args, venv)
    venv.close()


def test_initial_residual_policy_is_nsb(fresh_residual_model):
    import torch

    model = fresh_residual_model
    obs = torch.as_tensor(np.random.default_rng(0).normal(size=(64, model.observation_space.shape[0])), dtype=torch.float32)
    with torch.no_grad():
        dist = model.policy.get_distribution(obs)
    assert torch.all(dist.distribution.mean == 0.0), "the initial mean residual must be exactly zero"
    assert torch.allclose(dist.distribution.stddev, torch.full_like(dist.distribution.stddev, np.exp(-1.5)))

    def act(o):
        return model.predict(o.reshape(-1, o.shape[-1]), deterministic=True)[0].reshape(*o.shape[:-1], -1)

    ppo = run_episodes(act, "paper2006", "residual", SEEDS, SHORT)
    nsb = run_episodes(None, "paper2006", "residual", SEEDS, SHORT)
    assert [e["return"] for e in ppo] == [e["return"] for e in nsb], "deterministic zero residual reproduces NSB bit for bit"


def test_initial_stochastic_residual_policy_scores_near_nsb(fresh_residual_model):
    model = fresh_residual_model
    model.policy.set_training_mode(False)

    def act(o):
        return np.clip(model.predict(o.reshape(-1, o.shape[-1]), deterministic=False)[0], -1, 1).reshape(*o.shape[:-1], -1)

    ppo = np.array([e["return"] for e in run_episodes(act, "paper2006", "residual", SEEDS, SHORT)])
    nsb = np.array([e["return"] for e in run_episodes(None, "paper2006", "residual", SEEDS, SHORT)])
    assert np.all(np.abs(ppo - nsb) <= 0.05 * np.abs(nsb) + 0.5), f"sampled residuals scored {ppo}, NSB {nsb}"


def test_loaded_model_evaluates_deterministically(tiny_residual_run):
    saved = SavedPPO(tiny_residual_run)
    assert saved.normalizer is not None and saved.action_mode == "residual"
    first = run_episodes(saved.act, "paper2006", "residual", SEEDS, SHORT)
    second = run_episodes(SavedPPO(tiny_residual_run).act, "paper2006", "residual", SEEDS, SHORT)
    assert first == second


def test_policy_object_on_the_pettingzoo_env(tiny_residual_run):
    env = usv.parallel_env("paper2006", action_mode="residual", **SHORT)
    policy = PPOPolicy(env, tiny_residual_run)
    obs, _ = env.reset(seed=SEEDS[0])
    for _ in range(5):
        actions = policy(obs)
        assert set(actions) == set(env.agents)
        assert all(a.dtype == np.float32 and a.shape == (2,) and np.all(np.abs(a) <= 1) for a in actions.values())
        obs, *_ = env.step(actions)
    # the same as SavedPPO.act on the stacked observations: normalisation applied once, in one place
    stacked = np.stack([obs[a] for a in env.agents])
    np.testing.assert_array_equal(np.stack(list(policy(obs).values())), policy.saved.act(stacked))


def test_policy_refuses_another_action_mode(tiny_residual_run):
    env = usv.parallel_env("paper2006", action_mode="velocity", **SHORT)
    with pytest.raises(ValueError, match="action_mode='residual'"):
        PPOPolicy(env, tiny_residual_run)
    assert NSBPolicy(env)  # the env itself is fine


def test_resolve_model_path(tiny_residual_run):
    model, normalize, args = resolve_model_path(tiny_residual_run)
    assert model.name == "final_model.zip" and normalize.name == "final_vecnormalize.pkl" and args["action_mode"] == "residual"
    assert resolve_model_path(model)[0] == model
    with pytest.raises(FileNotFoundError, match="run directory"):
        resolve_model_path(tiny_residual_run / "missing")


def test_evaluate_registry_loads_ppo_models(tiny_residual_run):
    from usv_formation_env.evaluation import evaluate

    spec = f"ppo:{tiny_residual_run}"
    first = evaluate(["nsb", spec], ["paper2006"], SEEDS, max_time=3.0)
    second = evaluate([spec, "nsb"], ["paper2006"], SEEDS, max_time=3.0)
    assert first.episodes["paper2006"][spec] == second.episodes["paper2006"][spec], "same seeds, same table"
    assert first.summary("paper2006")["policies"][spec] == second.summary("paper2006")["policies"][spec]


def test_report_writes_tables_and_curves(tiny_residual_run, tmp_path):
    from train.report import main

    assert (
        main(
            ["--models", str(tiny_residual_run), "--episodes", "2", "--seed", "900000", "--max-time", "3", "--out", str(tmp_path)]
        )
        == 0
    )
    for name in ("evaluation.json", "evaluation.csv", "comparison.json", "results.md", "learning_curves.png"):
        assert (tmp_path / name).is_file()
    comparison = json.loads((tmp_path / "comparison.json").read_text())["scenarios"]["paper2006"]
    assert set(next(iter(comparison.values()))["return"]) == {"mean", "ci95"}
