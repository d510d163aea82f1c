"""The from-scratch pipeline carries a good policy: the slot-tracking rule through the training VecEnv scores like NSB."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

import usv_formation_env as usv
from baselines.slot_tracking import slot_tracking_action
from train.ppo import make_training_env, parse_args, run_episodes, training_config
from train.shaping import SlotProgressShaping, target_distance

REPO = Path(__file__).resolve().parents[2]
PROXY = ["--set", "obstacles=[]", "env.velocity_scale=6.0", "env.action_frame=heading"]
"""The open-water proxy: paper2006 without its walls, a velocity unit of 6 m/s, heading-frame actions."""


def _args(*extra: str):
    return parse_args(["--action-mode", "velocity", "--num-envs", "4", "--max-time", "30", "--seed", "5", *PROXY, *extra])


def test_slot_tracking_through_the_training_vecenv_scores_like_nsb():
    """Observations de-normalised by VecNormalize, actions decoded by the env: the rule's returns match NSB's."""
    args = _args()
    raw = make_training_env(args, heldout=set())
    layout, settings = raw.batch.observation_layout, training_config(args).env
    venv = VecNormalize(VecMonitor(raw), norm_obs=True, norm_reward=True, gamma=0.99)
    normalised = venv.reset()
    seeds = [int(s) for s in raw.batch.episode_seeds]
    returns: dict[int, float] = {}
    for _ in range(raw.batch.config.simulation.guidance_steps):
        # what a network would see, mapped back: the rule acts on exactly the env's observations
        observed = venv.unnormalize_obs(normalised)
        np.testing.assert_allclose(observed, venv.get_original_obs(), rtol=1e-4, atol=1e-3)
        actions = slot_tracking_action(venv.get_original_obs(), layout, settings.velocity_scale, settings.action_frame)
        normalised, _, dones, infos = venv.step(actions)
        for k in np.flatnonzero(dones):
            if k % raw.n_vessels == 0 and infos[k]["episode_seed"] not in returns:
                returns[infos[k]["episode_seed"]] = infos[k]["episode"]["r"]
        if len(returns) == len(seeds):
            break
    assert sorted(returns) == sorted(seeds)
    nsb = {e["seed"]: e for e in run_episodes(None, args.scenario, "velocity", seeds, {"max_time": 30.0}, args.set)}
    rule = {e["seed"]: e for e in run_episodes(
        lambda obs: slot_tracking_action(obs, layout, settings.velocity_scale, settings.action_frame),
        args.scenario, "velocity", seeds, {"max_time": 30.0}, args.set,
    )}  # fmt: skip
    for seed in seeds:
        # the VecMonitor's episode return (float32 rewards) is the batched evaluation's
        assert returns[seed] == pytest.approx(rule[seed]["return"], rel=1e-4)
        assert rule[seed]["collisions"] == 0
    mean_rule = np.mean([returns[s] for s in seeds])
    mean_nsb = np.mean([nsb[s]["return"] for s in seeds])
    assert mean_rule >= mean_nsb - 0.1 * abs(mean_nsb), f"rule {mean_rule:.1f} vs NSB {mean_nsb:.1f}"


def test_shaping_is_the_potential_difference_and_the_monitor_sees_the_team_reward():
    args = _args("--gamma", "0.9")
    raw = make_training_env(args, heldout=set())
    layout = raw.batch.observation_layout
    monitor = VecMonitor(raw)
    shaped = SlotProgressShaping(monitor, layout, weight=0.5, gamma=0.9, distance_weight=0.1)
    obs = shaped.reset()
    actions = np.zeros((shaped.num_envs, 2), dtype=np.float32)
    team_total = np.zeros(shaped.num_envs)
    for _ in range(3):
        before = -0.5 * target_distance(obs, layout)
        obs, rewards, _, _ = shaped.step(actions)
        team = np.repeat(_team(raw), raw.n_vessels)
        distance = target_distance(obs, layout)
        np.testing.assert_allclose(rewards, team - 0.9 * 0.5 * distance - before - 0.1 * distance, rtol=1e-5, atol=1e-5)
        team_total += team
    # the monitor below the wrapper counts the team reward only
    np.testing.assert_allclose(monitor.episode_returns, team_total, rtol=1e-5)


def _team(raw) -> np.ndarray:
    """The team reward of the last step, (B,): the sum of its terms."""
    return sum(raw.batch_infos["reward_terms"].values())


def test_shaping_rejects_a_negative_weight():
    args = _args()
    raw = make_training_env(args, heldout=set())
    with pytest.raises(ValueError, match=r"shaping weight=-1\.0 is invalid"):
        SlotProgressShaping(raw, raw.batch.observation_layout, weight=-1.0, gamma=0.9)


def test_set_is_repeatable_and_adds_to_a_sibling_recipes_overrides():
    from train.ppo_scratch import SCRATCH_DEFAULTS

    args = parse_args(["--set", "obstacles=[]", "--set", "env.velocity_scale=6.0"], SCRATCH_DEFAULTS)
    assert args.set == ("env.action_frame=heading", "obstacles=[]", "env.velocity_scale=6.0")
    assert training_config(args).env.action_frame == "heading" and training_config(args).obstacles == ()
    assert parse_args([]).set == () and parse_args([]).shaping == 0.0, "train.ppo keeps the residual recipe's defaults"
    with pytest.raises(ValueError, match=r"unknown default\(s\) \['gama'\]"):
        parse_args([], {"gama": 0.9})


def test_scratch_recipe_run_is_loadable_only_in_its_action_frame(tmp_path, run_training):
    from baselines.ppo import PPOPolicy

    run_dir = tmp_path / "scratch"
    run_training(run_dir, "--total-timesteps", "512", "--set", "obstacles=[]", module="train.ppo_scratch")
    env_config = json.loads((run_dir / "env_config.json").read_text())
    assert env_config["action_frame"] == "heading"
    with pytest.raises(ValueError, match=r"EnvConfig.action_frame='heading'.*--set env.action_frame=heading"):
        PPOPolicy(usv.parallel_env(action_mode="velocity"), run_dir)
    env = usv.parallel_env(action_mode="velocity", config={"env": {"action_frame": "heading"}}, obstacles=[], max_time=1.0)
    policy = PPOPolicy(env, run_dir)
    obs, _ = env.reset(seed=0)
    assert set(policy(obs)) == set(env.agents)


def test_behaviour_cloning_writes_a_ppo_run_directory(tmp_path):
    from baselines.ppo import SavedPPO
    from train.clone import clone

    args = _args("--run-dir", str(tmp_path / "clone"), "--batch-size", "256")
    result = clone(args, steps=10, epochs=1)
    assert result["samples"] == 10 * 4 * 8
    saved = SavedPPO(tmp_path / "clone")
    assert saved.act(np.zeros((3, saved.obs_dim), dtype=np.float32)).shape == (3, 2)


def test_action_repeat_sums_the_rewards_and_reports_an_episode_end_at_once():
    from train.shaping import ActionRepeat

    args = parse_args(["--action-mode", "velocity", "--num-envs", "2", "--max-time", "1.0", *PROXY])
    raw, reference = make_training_env(args, heldout=set()), make_training_env(args, heldout=set())
    repeated = ActionRepeat(VecMonitor(raw), 3)
    repeated.reset()
    reference.reset()
    actions = np.full((repeated.num_envs, 2), 0.3, dtype=np.float32)
    expected = []
    for _ in range(10):  # the 1 s episode: 10 guidance steps
        _, rewards, dones, infos = reference.step(actions)
        expected.append(rewards)
    for decision in range(4):  # 3 + 3 + 3 + 1 steps: the episode ends in the first inner step of the 4th
        _, rewards, dones, infos = repeated.step(actions)
        np.testing.assert_allclose(rewards, np.sum(expected[3 * decision : 3 * decision + 3], axis=0), rtol=1e-6)
        assert dones.all() == (decision == 3)
    assert all("terminal_observation" in info and "episode" in info for info in infos)
    with pytest.raises(ValueError, match=r"action repeat=0 is invalid"):
        ActionRepeat(raw, 0)
