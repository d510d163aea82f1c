"""The SAC recipe: defaults by action mode, the residual's initial policy is NSB, the same seed builds the same model.

A resumed run reloading its replay buffer (and keeping only the newest) is checked on the SAC learner's run in
tests/train/test_learners.py."""

from __future__ import annotations

import numpy as np
import pytest

from train import ppo
from train.sac import SAC_RECIPE, parse_args

SEEDS = [900000, 900001]
SHORT = {"max_time": 3.0}


def test_defaults_depend_on_the_action_mode():
    velocity, residual = parse_args([]), parse_args(["--action-mode", "residual", "--seed", "2"])
    assert (velocity.learning_starts, velocity.log_std_init) == (20_000, None)
    assert (residual.learning_starts, residual.log_std_init) == (0, -1.5), "no uniform warm-up over NSB"
    assert velocity.run_dir == "runs/paper2006__sac_velocity__seed0"
    assert residual.run_dir == "runs/paper2006__sac_residual__seed2"
    assert velocity.set == ("env.action_frame=heading",) and velocity.action_repeat == 5
    assert parse_args(["--set", "obstacles=[]"]).set == ("env.action_frame=heading", "obstacles=[]")


@pytest.fixture(scope="module")
def fresh_residual(tmp_path_factory):
    argv = ["--action-mode", "residual", "--num-envs", "2", "--buffer-size", "1000", "--max-time", "3", "--no-norm-obs"]
    args = parse_args([*argv, "--run-dir", str(tmp_path_factory.mktemp("sac"))])
    venv, _ = ppo.wrap_training_env(args, args.scenario, set(SEEDS), 0, None)
    return SAC_RECIPE.build_model(args, venv), args


def test_the_initial_residual_policy_is_nsb(fresh_residual):
    import torch

    model, args = fresh_residual
    obs = torch.as_tensor(np.random.default_rng(0).normal(size=(64, model.observation_space.shape[0])), dtype=torch.float32)
    with torch.no_grad():
        mean, log_std, _ = model.policy.actor.get_action_dist_params(obs)
    assert torch.all(mean == 0.0), "the initial mean residual (before tanh) must be exactly zero"
    assert torch.all(log_std == -1.5), "the initial spread is the same for every observation"

    def act(o):
        return model.predict(o.reshape(-1, o.shape[-1]), deterministic=True)[0].reshape(*o.shape[:-1], -1)

    sac = ppo.run_episodes(act, args.scenario, "residual", SEEDS, SHORT, args.set)
    nsb = ppo.run_episodes(None, args.scenario, "residual", SEEDS, SHORT, args.set)
    assert [e["return"] for e in sac] == [e["return"] for e in nsb], "deterministic zero residual reproduces NSB bit for bit"


def test_the_same_seed_builds_the_same_model(fresh_residual):
    import torch

    model, args = fresh_residual
    venv, _ = ppo.wrap_training_env(args, args.scenario, set(SEEDS), 0, None)
    again = SAC_RECIPE.build_model(args, venv)
    for name, value in model.policy.state_dict().items():
        assert torch.equal(value, again.policy.state_dict()[name]), name
    np.testing.assert_array_equal(model.action_space.sample(), again.action_space.sample())  # the seeded warm-up actions
