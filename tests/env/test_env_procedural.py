"""Procedural scenarios through the env: each reset draws the world that the core's episode_config gives for its seed."""

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import NSBPolicy
from usv_formation_env.procedural import NarrowChannelSampler, episode_config
from usv_formation_env.scenarios import world_sampler_for
from usv_formation_env.world import World

PROCEDURAL = ("random_obstacles", "narrow_channel", "random_current")


@pytest.mark.parametrize("name", PROCEDURAL)
def test_env_world_is_the_episode_config_of_the_seed(name):
    env = usv.parallel_env(scenario=name, max_time=1.0)
    base = usv.make_config(name, max_time=1.0)
    worlds = []
    for seed in (3, 4, 3):
        env.reset(seed=seed)
        expected = World.from_config(episode_config(world_sampler_for(name), base, seed))
        world = env.simulation.world
        for attr in ("current", "path_start", "path_goal", "path_duration", "template"):
            assert np.array_equal(getattr(world, attr), getattr(expected, attr)), attr
        assert np.array_equal(world.obstacles.segments, expected.obstacles.segments)
        worlds.append(world)
    first, second = worlds[0], worlds[1]
    differ = (
        not np.array_equal(first.current, second.current) or first.obstacles.segments.shape != second.obstacles.segments.shape
    )
    assert differ or not np.array_equal(first.obstacles.segments, second.obstacles.segments), "seeds 3 and 4 drew the same world"


@pytest.mark.parametrize("name", PROCEDURAL)
def test_observations_see_the_sampled_world(name):
    env = usv.parallel_env(scenario=name, max_time=1.0)
    env.reset(seed=5)
    state = env.state()
    assert np.array_equal(state[5:7], env.simulation.world.current[0].astype(np.float32))
    if name != "random_current":
        assert env.simulation.world.obstacles.num_obstacles >= 2


def test_a_custom_sampler_instance_replaces_the_registered_one():
    env = usv.parallel_env(scenario="narrow_channel", world_sampler=NarrowChannelSampler(width=(52.0, 52.0)), max_time=1.0)
    env.reset(seed=0)
    port, starboard = env.simulation.world.obstacles.segments[0, :, -1, 1]  # each wall's last vertex
    assert abs(np.hypot(*(port - starboard)) - 52.0) < 3.0  # the tilt of at most 3 deg shortens it a little


def test_nsb_short_episode_in_every_procedural_scenario(run_policy):
    for name in PROCEDURAL:
        env = usv.parallel_env(scenario=name, max_time=20.0)
        out = run_policy(env, NSBPolicy(env), seed=2, max_steps=201)
        metrics = out["infos"][-1]["usv_0"]["metrics"]
        assert not env.agents, "the episode must end by truncation within the cap"
        assert metrics["collisions"] == 0, name
        assert metrics["formation_error_m"] < 5.0, name
