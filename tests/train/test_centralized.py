"""Centralised PPO: the fleet slots are Centralized-v0's vector form, and its policy replays Centralized-v0's episode."""

from __future__ import annotations

import numpy as np
import pytest

import usv_formation_env as usv
from baselines.centralized import CentralizedPPOPolicy
from baselines.ppo import SavedPPO
from train import ppo
from train.ppo_centralized import CENTRALIZED_RECIPE, FleetSlots, parse_args
from usv_formation_env.env import CentralizedEnv
from usv_formation_env.env.vector import CentralizedVectorEnv

SEED = 900000


def _args(tmp_path, *extra: str):
    argv = ["--num-envs", "2", "--n-steps", "8", "--batch-size", "16", "--max-time", "2", "--run-dir", str(tmp_path / "run")]
    return parse_args([*argv, *extra])


def test_fleet_slots_are_the_centralized_vector_env(tmp_path):
    """Observations, rewards, episode ends and final observations equal CentralizedVectorEnv's, step for step."""
    args = _args(tmp_path)
    config = ppo.training_config(args)
    fleets = FleetSlots(usv.make_vec_env(config=config, num_envs=3, action_mode="velocity", seed=SEED), config.n_vessels)
    central = CentralizedVectorEnv(num_envs=3, config=config, action_mode="velocity")
    assert fleets.num_envs == 3 and fleets.observation_space == central.single_observation_space
    assert fleets.action_space == central.single_action_space
    observations, _ = central.reset(seed=SEED)
    np.testing.assert_array_equal(fleets.reset(), observations)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(30):  # 2 s missions of 20 steps: every fleet ends once and restarts
        actions = rng.uniform(-1.0, 1.0, size=central.action_space.shape).astype(np.float32)
        joint, rewards, dones, infos = fleets.step(actions)
        observations, central_rewards, terminated, truncated, central_infos = central.step(actions)
        np.testing.assert_array_equal(joint, observations)
        np.testing.assert_array_equal(rewards, central_rewards.astype(np.float32))
        np.testing.assert_array_equal(dones, terminated | truncated)
        for b in np.flatnonzero(dones):
            np.testing.assert_array_equal(infos[b]["terminal_observation"], central_infos["final_obs"][b])
            assert infos[b]["TimeLimit.truncated"] == bool(truncated[b] and not terminated[b])
        ends += int(dones.sum())
    assert ends == 3


def test_fleet_slots_reward_is_the_team_reward_plus_the_vessels_mean_shaping(tmp_path):
    args = _args(
        tmp_path, "--vessel-distance", "0.1", "--shaping", "0", "--action-repeat", "1", "--no-norm-obs", "--no-norm-reward"
    )
    shaped, raw = ppo.wrap_training_env(args, args.scenario, set(), 0, None, FleetSlots)
    vessels, _ = ppo.wrap_training_env(args, args.scenario, set(), 0, None)
    shaped.reset()
    vessels.reset()
    actions = np.full((shaped.num_envs, shaped.action_space.shape[0]), 0.2, dtype=np.float32)
    _, rewards, _, _ = shaped.step(actions)
    _, vessel_rewards, _, _ = vessels.step(actions.reshape(vessels.num_envs, -1))
    np.testing.assert_allclose(rewards, vessel_rewards.reshape(shaped.num_envs, -1).mean(axis=1), rtol=1e-6)
    assert shaped.seconds > 0, "the outermost wrapper times the env"
    with pytest.raises(ValueError, match="n_vessels=3 must divide the 16 vessel slots"):
        FleetSlots(raw, 3)


@pytest.fixture(scope="module")
def fresh_model_dir(tmp_path_factory):
    """A run directory holding an untrained centralised model (random network) and its normalisation."""
    tmp_path = tmp_path_factory.mktemp("centralized")
    args = _args(tmp_path)
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    venv, _ = ppo.wrap_training_env(args, args.scenario, set(), 0, None, FleetSlots)
    model = CENTRALIZED_RECIPE.build_model(args, venv)
    ppo.write_run_files(args, run_dir)
    model.save(str(run_dir / "final_model.zip"))
    model.get_vec_normalize_env().save(str(run_dir / "final_vecnormalize.pkl"))
    return run_dir, args


def test_the_pettingzoo_policy_replays_the_centralized_env_episode(fresh_model_dir):
    run_dir, args = fresh_model_dir
    config = ppo.training_config(args)
    saved = SavedPPO(run_dir)
    assert saved.obs_dim == config.n_vessels * usv.parallel_env(config=config).observation_space("usv_0").shape[0]
    central = CentralizedEnv(config=config, action_mode="velocity")
    env = usv.parallel_env(config=config, action_mode="velocity")
    policy = CentralizedPPOPolicy(env, saved)
    joint, _ = central.reset(seed=SEED)
    observations, _ = env.reset(seed=SEED)
    steps = 0
    while env.agents:
        np.testing.assert_array_equal(np.concatenate([observations[a] for a in env.possible_agents]), joint)
        actions = policy(observations)
        np.testing.assert_array_equal(central.join_actions(actions), saved.act(joint))
        observations, rewards, *_ = env.step(actions)
        joint, reward, terminated, truncated, _ = central.step(saved.act(joint))
        assert all(r == reward for r in rewards.values())
        steps += 1
    assert terminated or truncated
    assert steps == config.simulation.guidance_steps


def test_the_policy_refuses_a_per_vessel_model_and_another_action_frame(fresh_model_dir, tiny_residual_run):
    run_dir, _ = fresh_model_dir
    with pytest.raises(ValueError, match=r"sees \d+ observation fields, the joint observation of this env has 8 vessels"):
        CentralizedPPOPolicy(usv.parallel_env("paper2006", action_mode="residual", max_time=1.0), tiny_residual_run)
    with pytest.raises(ValueError, match=r"EnvConfig\.action_frame='heading'"):
        CentralizedPPOPolicy(usv.parallel_env("paper2006", action_mode="velocity", max_time=1.0), run_dir)


def test_per_vessel_fields_are_refused(tmp_path):
    args = _args(tmp_path, "--policy-fields", "fleet")
    with pytest.raises(ValueError, match="--policy-fields fleet is invalid for the centralised recipe"):
        CENTRALIZED_RECIPE.build_model(args, None)
