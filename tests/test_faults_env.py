"""The env adapters under faults: PettingZoo agents that terminate alone, fixed batched and SB3 slots."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import usv_formation_env as usv
from usv_formation_env.batched import FAULT_METRICS, METRICS, batched_env
from usv_formation_env.config import FaultConfig
from usv_formation_env.scenarios import FAULT_SCENARIOS, make_config

pettingzoo_test = pytest.importorskip("pettingzoo.test")


def _early_loss(scenario: str, loss_time: float = 0.5, **fields):
    """``scenario`` with its vessel loss (if any) at ``loss_time`` for sure, so that short episodes see it."""
    config = make_config(scenario)
    faults = config.faults if config.faults.vessel_loss else FaultConfig(loss_vessel=0)
    faults = dataclasses.replace(faults, loss_time=loss_time, loss_probability=1.0, **fields)
    return dataclasses.replace(config, faults=faults)


@pytest.mark.parametrize("scenario", FAULT_SCENARIOS)
def test_the_fault_scenarios_pass_the_pettingzoo_tests_through_a_loss(scenario: str) -> None:
    config = _early_loss(scenario)
    pettingzoo_test.parallel_api_test(usv.parallel_env(config=config), num_cycles=30)
    pettingzoo_test.parallel_seed_test(lambda: usv.parallel_env(config=config))


def test_a_lost_vessel_terminates_alone_and_the_others_go_on() -> None:
    env = usv.parallel_env(config=_early_loss("paper2006", loss_time=0.3, loss_vessel=5))
    obs, infos = env.reset(seed=2)
    assert env.agents == env.possible_agents
    assert infos["usv_0"]["metrics"]["survivors"] == 8
    for _step in range(3):
        live = list(env.agents)
        obs, rewards, terminations, _truncations, infos = env.step({a: env.nsb_action()[int(a[4:])] for a in live})
        assert set(obs) == set(rewards) == set(terminations) == set(live)
    assert terminations["usv_5"] and not any(v for a, v in terminations.items() if a != "usv_5")
    assert "usv_5" not in env.agents and len(env.agents) == 7
    assert infos["usv_0"]["metrics"]["survivors"] == 7
    with pytest.raises(ValueError, match="usv_5"):
        env.step({a: np.zeros(2, np.float32) for a in env.possible_agents})
    obs, *_ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert "usv_5" not in obs


def test_a_vessel_lost_at_the_start_is_no_agent() -> None:
    env = usv.parallel_env(config=_early_loss("paper2006", loss_time=0.0, loss_vessel=0))
    obs, infos = env.reset(seed=1)
    assert env.agents == env.possible_agents[1:] and set(obs) == set(infos) == set(env.agents)


def test_the_batched_env_keeps_its_slots_and_names_the_dead() -> None:
    config = _early_loss("paper2006", loss_time=0.3, loss_vessel=3)
    env = batched_env(config=config, num_envs=2)
    obs = env.reset(seed=[4, 5])
    assert env.reset_infos["dead"].shape == (2, 8) and not env.reset_infos["dead"].any()
    for _ in range(4):
        obs, _rewards, _, _, infos = env.step(env.nsb_action())
    assert obs.shape == (2, 8, env.obs_dim)
    assert infos["dead"][:, 3].all() and infos["dead"].sum() == 2
    assert np.all(obs[:, 3] == 0.0) and np.all(np.abs(obs[:, 2]).sum(axis=-1) > 0.0)
    assert list(infos["metrics"]) == [*METRICS, *FAULT_METRICS]
    assert np.array_equal(infos["metrics"]["survivors"], [7, 7])
    # The lost slot's action is ignored: any action there leaves the episode as it was.
    actions = env.nsb_action()
    other = batched_env(config=config, num_envs=2)
    other.reset(seed=[4, 5])
    for _ in range(4):
        other.step(other.nsb_action())
    wild = actions.copy()
    wild[:, 3] = [1.0, -1.0]
    a, b = env.step(actions), other.step(wild)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


def test_faults_off_add_no_infos() -> None:
    env = batched_env("paper2006", num_envs=1)
    env.reset(seed=0)
    _, _, _, _, infos = env.step(env.nsb_action())
    assert "dead" not in infos and list(infos["metrics"]) == list(METRICS)


def test_sb3_slots_of_a_lost_vessel_are_marked_and_get_no_reward() -> None:
    pytest.importorskip("stable_baselines3")
    from usv_formation_env.env.sb3 import make_vec_env

    venv = make_vec_env(config=_early_loss("paper2006", loss_time=0.2, loss_vessel=1), num_envs=2, seed=3)
    venv.reset()
    for _ in range(3):
        venv.step_async(np.zeros((venv.num_envs, 2), dtype=np.float32))
        obs, rewards, _dones, infos = venv.step_wait()
    dead = [k for k, info in enumerate(infos) if info.get("dead")]
    assert dead == [1, 9]
    assert np.all(rewards[dead] == 0.0) and np.all(rewards[[0, 2, 8]] != 0.0)
    assert np.all(obs[dead] == 0.0)


def test_the_centralized_env_keeps_a_lost_vessels_block() -> None:
    pytest.importorskip("gymnasium")
    from usv_formation_env.env.centralized import CentralizedEnv

    env = CentralizedEnv(config=_early_loss("paper2006", loss_time=0.2, loss_vessel=2))
    obs, _ = env.reset(seed=0)
    width = obs.size // 8
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(np.zeros(16, dtype=np.float32))
    assert np.all(obs[2 * width : 3 * width] == 0.0) and np.any(obs[3 * width : 4 * width] != 0.0)
    assert not terminated and not truncated and np.isfinite(reward)
    assert info["metrics"]["survivors"] == 7
