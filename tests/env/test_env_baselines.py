"""Scripted baselines through the env: NSB meets the core's acceptance, random stays in its space."""

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import NSBPolicy, RandomPolicy
from usv_formation_env.acceptance import AcceptanceBounds, check_mission
from usv_formation_env.env import aec_env


def _nsb_episode(record_episode, seed):
    env = usv.parallel_env()  # paper2006, default env config
    policy = NSBPolicy(env)
    cap = env.config.simulation.guidance_steps + 1  # hard step cap
    mission, final_info = record_episode(env, policy, seed=seed, max_steps=cap)
    return env, policy, mission, final_info


def _assert_accepted(env, policy, mission, final_info):
    assert len(mission.time) == env.config.simulation.guidance_steps + 1, "the episode must end by truncation"
    metrics = final_info["metrics"]
    assert metrics["collisions"] == 0
    assert metrics["formation_error_m"] < AcceptanceBounds().max_final_formation_error_m
    assert metrics["success"]
    (result,) = check_mission(mission)
    failed = [name for name, ok in result["checks"].items() if not ok]
    assert not failed, f"the core's acceptance checks {failed} fail through the env: {result}"
    # The velocity action's scale should not clip NSB in normal operation (EnvConfig.velocity_scale).
    assert policy.saturated_steps == 0, "NSB commands beyond velocity_scale: revisit EnvConfig.velocity_scale"


def test_nsb_policy_paper2006_one_seed(record_episode):
    _assert_accepted(*_nsb_episode(record_episode, seed=0))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [s if s < 3 else pytest.param(s, marks=pytest.mark.extended) for s in range(20)])
def test_nsb_policy_paper2006_twenty_seeds(record_episode, seed):
    # Three seeds in CI, the twenty as extended checks: the core's NSB passes on the twenty (tests/test_acceptance.py)
    # and the env step is the core step with the decoded command (tests/env/test_env_reward.py).
    _, _, mission, final_info = _nsb_episode(record_episode, seed)
    assert final_info["metrics"]["collisions"] == 0
    (result,) = check_mission(mission)
    failed = [name for name, ok in result["checks"].items() if not ok]
    assert not failed, f"seed {seed}: acceptance checks {failed} fail: {result}"


def test_nsb_policy_in_residual_mode_sends_zeros():
    env = usv.parallel_env(action_mode="residual")
    obs, _ = env.reset(seed=0)
    actions = NSBPolicy(env)(obs)
    assert set(actions) == set(env.agents)
    assert all(a.dtype == np.float32 and not np.any(a) for a in actions.values())


def test_nsb_policy_through_wrappers():
    aec = aec_env()
    policy = NSBPolicy(aec)
    assert policy.env is aec.unwrapped
    import gymnasium

    import usv_formation_env.env  # noqa: F401 - registers the env

    central = gymnasium.make("usv_formation_env/Centralized-v0")
    assert NSBPolicy(central).env is central.unwrapped.parallel_env


def test_random_policy_is_seeded_and_in_space(run_policy):
    env = usv.parallel_env(max_time=3.0)
    policy = RandomPolicy(env, seed=3)
    obs, _ = env.reset(seed=0)
    actions = policy(obs)
    assert all(env.action_space(a).contains(x) for a, x in actions.items())
    a = run_policy(env, RandomPolicy(env, seed=3), seed=0, max_steps=40)
    b = run_policy(env, RandomPolicy(env, seed=3), seed=0, max_steps=40)
    c = run_policy(env, RandomPolicy(env, seed=4), seed=0, max_steps=40)
    assert a["rewards"] == b["rewards"]
    assert a["rewards"] != c["rewards"]


def test_random_does_worse_than_nsb(run_policy):
    # A scripted policy as a test (LunarLander style): a bound between the baselines.
    env = usv.parallel_env(max_time=20.0)
    nsb = run_policy(env, NSBPolicy(env), seed=1, max_steps=201)
    rnd = run_policy(env, RandomPolicy(env, seed=1), seed=1, max_steps=201)
    nsb_return = nsb["infos"][-1]["usv_0"]["metrics"]["return"]
    rnd_return = rnd["infos"][-1]["usv_0"]["metrics"]["return"]
    assert nsb["infos"][-1]["usv_0"]["metrics"]["formation_error_m"] < 2.0
    assert nsb_return > rnd_return
