"""Seeded rollouts are exactly reproducible; different seeds differ. On both backends."""

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import NSBPolicy, RandomPolicy
from usv_formation_env.simulation import FleetSimulation
from usv_formation_env.world import World


def _assert_same(a, b):
    assert len(a["eta"]) == len(b["eta"])
    assert all(np.array_equal(x, y) for x, y in zip(a["eta"], b["eta"]))
    assert all(np.array_equal(x, y) for x, y in zip(a["nu"], b["nu"]))
    assert a["rewards"] == b["rewards"]
    assert a["infos"] == b["infos"]
    for oa, ob in zip(a["obs"], b["obs"]):
        assert oa.keys() == ob.keys()
        assert all(np.array_equal(oa[k], ob[k]) for k in oa)


@pytest.mark.parametrize("mode", ["velocity", "residual", "thrust"])
def test_same_seed_same_rollout(run_policy, mode, backend_config):
    runs = []
    for _ in range(2):
        env = usv.parallel_env(action_mode=mode, config=backend_config)
        runs.append(run_policy(env, RandomPolicy(env, seed=7), seed=11, max_steps=60))
    _assert_same(*runs)


def test_same_seed_same_nsb_rollout_on_one_env_reused(run_policy, backend_config):
    env = usv.parallel_env(config=backend_config)
    policy = NSBPolicy(env)
    first = run_policy(env, policy, seed=5, max_steps=80)
    run_policy(env, policy, seed=6, max_steps=30)  # something else in between
    second = run_policy(env, policy, seed=5, max_steps=80)
    _assert_same(first, second)


def test_different_seeds_differ(run_policy, backend_config):
    env = usv.parallel_env(config=backend_config)
    a = run_policy(env, NSBPolicy(env), seed=1, max_steps=20)
    b = run_policy(env, NSBPolicy(env), seed=2, max_steps=20)
    assert not np.array_equal(a["eta"][0], b["eta"][0])
    assert not np.array_equal(a["eta"][-1], b["eta"][-1])
    assert a["rewards"] != b["rewards"]


def test_unseeded_resets_follow_the_last_seed(backend_config):
    def poses(env):
        out = []
        env.reset(seed=3)
        out.append(env.fleet_state.eta.copy())
        for _ in range(3):
            env.reset()
            out.append(env.fleet_state.eta.copy())
        return out

    a, b = poses(usv.parallel_env(config=backend_config)), poses(usv.parallel_env(config=backend_config))
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert len({x.tobytes() for x in a}) == 4  # every episode starts elsewhere


def test_seed_draws_the_same_start_as_the_core(backend_config):
    env = usv.parallel_env(config=backend_config)
    env.reset(seed=12)
    core = FleetSimulation(usv.make_config("paper2006", config=backend_config)).reset(12)
    assert np.array_equal(env.fleet_state.eta, core.eta)
    assert np.array_equal(env.fleet_state.offsets, core.offsets)


def test_world_sampler_draws_from_the_reset_seed_only(backend_config):
    calls = []

    def sampler(config, rng):
        assert isinstance(rng, np.random.Generator)
        angle = rng.uniform(-np.pi, np.pi)
        world = World.from_config(config)
        calls.append(angle)
        return World(
            current=30.0 * np.array([[np.cos(angle), np.sin(angle)]]),
            obstacles=world.obstacles,
            path_start=world.path_start,
            path_goal=world.path_goal,
            path_duration=world.path_duration,
            template=world.template,
            rotate_formation=world.rotate_formation,
        )

    env = usv.parallel_env(world_sampler=sampler, max_time=1.0, config=backend_config)
    currents = []
    for seed in (1, 2, 1):
        env.reset(seed=seed)
        currents.append(env.simulation.world.current.copy())
        assert np.array_equal(env.state()[5:7], env.simulation.world.current[0].astype(np.float32))
    assert np.array_equal(currents[0], currents[2])
    assert not np.array_equal(currents[0], currents[1])
    assert len(calls) == 3
