"""Scenarios carry their worlds: every way of building an env from a scenario draws the same worlds per seed."""

from __future__ import annotations

import dataclasses
import inspect

import numpy as np
import pytest

import usv_formation_env as usv
from usv_formation_env import scenarios
from usv_formation_env.config import ConfigError, apply_overrides, config_from_dict, config_to_dict
from usv_formation_env.procedural import NarrowChannelSampler, RandomObstaclesSampler, episode_config
from usv_formation_env.scenarios import DEFAULT_SCENARIO, Scenario, get_scenario, register_scenario, world_sampler_for
from usv_formation_env.world import World

SEEDS = (3, 11)
PROCEDURAL = [name for name in usv.SCENARIOS if get_scenario(name).procedural]


def world_arrays(world: World, episode: int = 0) -> dict[str, np.ndarray]:
    """The arrays of one episode of a world (obstacle field, current, path, formation)."""
    field = world.obstacles
    return {
        "segments": field.segments[episode],
        "valid": field.valid[episode],
        "orientation": field.orientation[episode],
        "current": world.current[episode],
        "path_start": world.path_start[episode],
        "path_goal": world.path_goal[episode],
        "path_duration": world.path_duration[episode],
        "template": world.template[episode],
    }


def assert_same_world(a: World, b: World, episode: int = 0, what: str = "") -> None:
    """Episode ``episode`` of ``a`` and of ``b`` meet the same world (batches of the same size: the same padding)."""
    left, right = world_arrays(a, episode), world_arrays(b, episode)
    for key in left:
        assert left[key].shape == right[key].shape and np.array_equal(left[key], right[key]), f"{what}: {key} differs"


@pytest.mark.parametrize("name", list(usv.SCENARIOS))
def test_parallel_env_from_make_config_meets_the_worlds_of_the_scenario_name(name):
    by_config = usv.parallel_env(config=usv.make_config(name))
    by_name = usv.parallel_env(scenario=name)
    for seed in SEEDS:
        by_config.reset(seed=seed)
        by_name.reset(seed=seed)
        assert_same_world(by_config.simulation.world, by_name.simulation.world, what=f"{name} seed {seed}")
    assert by_config.config == by_name.config


@pytest.mark.parametrize("name", list(usv.SCENARIOS))
def test_batched_env_from_make_config_meets_the_worlds_of_the_scenario_name(name):
    by_config = usv.batched_env(config=usv.make_config(name), num_envs=2)
    by_name = usv.batched_env(scenario=name, num_envs=2)
    by_config.reset(seed=SEEDS[0])
    by_name.reset(seed=SEEDS[0])
    for b in range(2):
        assert_same_world(by_config.simulation.world, by_name.simulation.world, b, f"{name} episode {b}")


@pytest.mark.parametrize("name", list(usv.SCENARIOS))
def test_sb3_vec_env_from_make_config_meets_the_worlds_of_the_scenario_name(name):
    pytest.importorskip("stable_baselines3")
    by_config = usv.make_vec_env(config=usv.make_config(name), num_envs=2, seed=SEEDS[1])
    by_name = usv.make_vec_env(scenario=name, num_envs=2, seed=SEEDS[1])
    by_config.reset()
    by_name.reset()
    for b in range(2):
        assert_same_world(by_config.batch.simulation.world, by_name.batch.simulation.world, b, f"{name} episode {b}")


@pytest.mark.parametrize("name", list(usv.SCENARIOS))
def test_gymnasium_ids_from_make_config_meet_the_worlds_of_the_scenario_name(name):
    gymnasium = pytest.importorskip("gymnasium")
    from usv_formation_env.env import CENTRALIZED_ENV_ID

    by_config = gymnasium.make(CENTRALIZED_ENV_ID, config=usv.make_config(name))
    by_name = gymnasium.make(CENTRALIZED_ENV_ID, scenario=name)
    for seed in SEEDS:
        by_config.reset(seed=seed)
        by_name.reset(seed=seed)
        worlds = [env.unwrapped.parallel_env.simulation.world for env in (by_config, by_name)]
        assert_same_world(*worlds, what=f"{name} seed {seed}")
    kwargs = {"num_envs": 2, "vectorization_mode": "vector_entry_point"}
    vec_by_config = gymnasium.make_vec(CENTRALIZED_ENV_ID, config=usv.make_config(name), **kwargs)
    vec_by_name = gymnasium.make_vec(CENTRALIZED_ENV_ID, scenario=name, **kwargs)
    vec_by_config.reset(seed=SEEDS[0])
    vec_by_name.reset(seed=SEEDS[0])
    for b in range(2):
        worlds = [env.unwrapped.batch.simulation.world for env in (vec_by_config, vec_by_name)]
        assert_same_world(*worlds, episode=b, what=f"{name} vector episode {b}")


@pytest.mark.parametrize("name", PROCEDURAL)
def test_overrides_keep_a_procedural_scenario_procedural(name):
    sampler = world_sampler_for(name)
    assert sampler is not None
    variants = {
        "make_config override": usv.make_config(name, n_vessels=6, max_time=2.0),
        "nested override": usv.make_config(name, config={"reward": {"collision": 50.0}}),
        "apply_overrides": apply_overrides(usv.make_config(name), ["n_vessels=6", "guidance.activation=set_based"]),
        "dataclasses.replace": dataclasses.replace(usv.make_config(name), n_vessels=6),
        "config_from_dict": config_from_dict({"n_vessels": 6}, base=usv.make_config(name)),
        "config_to_dict round trip": config_from_dict(config_to_dict(usv.make_config(name, n_vessels=6))),
    }
    for what, config in variants.items():
        assert config.world_sampler == sampler, what
    env = usv.parallel_env(config=variants["make_config override"])
    same = usv.parallel_env(scenario=name, n_vessels=6, max_time=2.0)
    env.reset(seed=5)
    same.reset(seed=5)
    assert_same_world(env.simulation.world, same.simulation.world, what=name)
    expected = World.from_config(episode_config(sampler, variants["make_config override"], 5))
    assert_same_world(env.simulation.world, expected, what=f"{name} vs episode_config")


def test_fixed_scenarios_have_no_sampler_and_paper2006_is_the_funnel():
    for name in usv.SCENARIOS:
        assert (usv.make_config(name).world_sampler is None) == (name not in PROCEDURAL)
    base = {"random_obstacles", "narrow_channel", "random_current"}
    assert set(PROCEDURAL) == base | {f"{name}_limited" for name in base}
    assert usv.make_config("paper2006") == scenarios._paper2006()
    assert usv.make_config("paper2006").world_sampler is None


def test_an_explicit_world_sampler_wins_and_world_sampler_none_fixes_the_world():
    custom = NarrowChannelSampler(width=(52.0, 52.0))
    env = usv.parallel_env(config=usv.make_config("narrow_channel"), world_sampler=custom)
    assert env.config.world_sampler is custom
    env.reset(seed=0)
    expected = World.from_config(episode_config(custom, usv.make_config("narrow_channel"), 0))
    assert_same_world(env.simulation.world, expected, what="explicit sampler")
    fixed = usv.parallel_env(scenario="random_obstacles", config={"world_sampler": None})
    fixed.reset(seed=0)
    assert fixed.config.world_sampler is None and fixed.simulation.world.obstacles.num_obstacles == 0


def test_episode_configs_are_fixed_worlds():
    config = usv.make_config("random_obstacles")
    episode = episode_config(config.world_sampler, config, 4)
    assert episode.world_sampler is None and len(episode.obstacles) > 0
    assert episode_config(None, usv.make_config("paper2006"), 4) == usv.make_config("paper2006")
    env = usv.parallel_env(config=episode)  # the episode's world, not a second draw on top of it
    env.reset(seed=99)
    assert_same_world(env.simulation.world, World.from_config(episode), what="episode config")
    with pytest.raises(TypeError, match="sample_config"):
        episode_config(lambda config, rng: World.from_config(config), config, 0)


def test_every_constructor_has_the_same_default_scenario():
    gymnasium = pytest.importorskip("gymnasium")
    from usv_formation_env.env import CENTRALIZED_ENV_ID
    from usv_formation_env.env import parallel as parallel_module

    constructors = [usv.parallel_env, usv.batched_env, usv.make_vec_env, parallel_module.parallel_env]
    try:
        from usv_formation_env.env import sb3

        constructors.append(sb3.make_vec_env)
    except ImportError:
        pass
    for constructor in constructors:
        assert inspect.signature(constructor).parameters["scenario"].default is None, constructor
    default = usv.make_config(DEFAULT_SCENARIO)
    assert DEFAULT_SCENARIO == "paper2006"
    assert usv.parallel_env().config == default
    assert usv.batched_env().config == default
    assert gymnasium.make(CENTRALIZED_ENV_ID).unwrapped.parallel_env.config == default
    vec = gymnasium.make_vec(CENTRALIZED_ENV_ID, num_envs=1, vectorization_mode="vector_entry_point")
    assert vec.unwrapped.batch.config == default
    ready = dataclasses.replace(default, n_vessels=3)
    assert usv.batched_env(config=ready).config == ready  # the default scenario never conflicts with a ready config
    with pytest.raises(ConfigError, match="either config"):
        usv.batched_env(scenario="paper2006", config=ready)


@pytest.fixture
def scratch_registry():
    """Scenarios registered by a test are removed after it."""
    before = dict(scenarios._REGISTRY)
    yield
    scenarios._REGISTRY.clear()
    scenarios._REGISTRY.update(before)


def test_register_scenario_with_a_world_sampler_in_both_forms(scratch_registry):
    sampler = RandomObstaclesSampler(count=(1, 1))

    @register_scenario("test_one_obstacle", world_sampler=sampler)
    def _one() -> usv.FleetConfig:
        return usv.FleetConfig(n_vessels=4)

    assert callable(_one) and _one().world_sampler is None  # the decorator returns the factory unchanged
    entry = register_scenario("test_one_obstacle_direct", _one, world_sampler=sampler)
    assert isinstance(entry, Scenario) and entry.procedural and get_scenario("test_one_obstacle_direct") is entry
    for name in ("test_one_obstacle", "test_one_obstacle_direct"):
        assert name in usv.SCENARIOS and world_sampler_for(name) is sampler
        env = usv.parallel_env(config=usv.make_config(name))
        env.reset(seed=1)
        assert env.simulation.world.obstacles.num_obstacles == 1
    with pytest.raises(ValueError, match="already registered"):
        register_scenario("test_one_obstacle", _one)
    with pytest.raises(TypeError, match="world_sampler"):
        register_scenario("test_bad_sampler", _one, world_sampler=3)
    with pytest.raises(ConfigError, match="unknown scenario 'nope'"):
        world_sampler_for("nope")


def test_config_rejects_a_world_sampler_that_is_not_callable_or_not_registered():
    with pytest.raises(ConfigError, match=r"world_sampler=3 is invalid"):
        usv.FleetConfig(world_sampler=3)
    with pytest.raises(ConfigError, match=r"config.world_sampler.type='Sampler' is invalid.*RandomObstaclesSampler"):
        config_from_dict({"world_sampler": {"type": "Sampler"}})
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['bogus'\]"):
        config_from_dict({"world_sampler": {"type": "RandomCurrentSampler", "bogus": 1}})


def test_run_mission_meets_the_worlds_of_the_env():
    """A procedural config through run_mission draws each seed's world as the environments do."""
    from usv_formation_env.rollout import run_mission

    config = usv.make_config("random_obstacles", max_time=0.2)
    record = run_mission(config, seed=[5])
    env = usv.batched_env(config=config, num_envs=1)
    env.reset(seed=5)
    np.testing.assert_array_equal(record.obstacles, env.simulation.world.obstacles.segments[0])
    assert record.obstacles.shape[0] > 0
