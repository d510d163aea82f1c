"""The centralised single-agent Gymnasium env usv_formation_env/Centralized-v0."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import usv_formation_env as usv
from baselines import NSBPolicy
from usv_formation_env.env import CENTRALIZED_ENV_ID, CentralizedEnv

pytestmark = pytest.mark.filterwarnings("ignore:render_mode='human' needs an interactive")


def test_registered_on_import_of_the_env_package():
    assert CENTRALIZED_ENV_ID == "usv_formation_env/Centralized-v0"
    assert CENTRALIZED_ENV_ID in gymnasium.registry
    env = gymnasium.make(CENTRALIZED_ENV_ID)
    assert isinstance(env.unwrapped, CentralizedEnv)
    assert env.observation_space.shape == (8 * 32,)
    assert env.action_space.shape == (16,)


@pytest.mark.parametrize("mode", ["velocity", "residual", "thrust"])
def test_gymnasium_check_env(mode):
    env = gymnasium.make(CENTRALIZED_ENV_ID, action_mode=mode)
    check_env(env.unwrapped)


def test_stable_baselines3_check_env():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    sb3_check_env(gymnasium.make(CENTRALIZED_ENV_ID).unwrapped, warn=True)


def test_joint_observation_action_and_reward_match_the_parallel_env():
    central = gymnasium.make(CENTRALIZED_ENV_ID, max_time=3.0).unwrapped
    parallel = usv.parallel_env(max_time=3.0)
    joint, info = central.reset(seed=2)
    obs, infos = parallel.reset(seed=2)
    assert np.array_equal(joint, np.concatenate([obs[a] for a in parallel.possible_agents]))
    assert info == infos["usv_0"]
    policy = NSBPolicy(parallel)
    done = False
    while not done:
        actions = policy(obs)
        obs, rewards, terms, truncs, infos = parallel.step(actions)
        joint, reward, terminated, truncated, info = central.step(central.join_actions(actions))
        assert np.array_equal(joint, np.concatenate([obs[a] for a in parallel.possible_agents]))
        assert reward == rewards["usv_0"] and info == infos["usv_0"]
        assert (terminated, truncated) == (terms["usv_0"], truncs["usv_0"])
        done = terminated or truncated
    assert truncated and info["metrics"]["time_s"] == pytest.approx(3.0)


def test_rgb_render_through_the_centralised_env():
    env = gymnasium.make(CENTRALIZED_ENV_ID, render_mode="rgb_array", config={"env": {"render_width": 320, "render_height": 240}})
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
