"""Every public entry point rejects bad input with a message naming it, and the env stays usable."""

import dataclasses

import gymnasium
import numpy as np
import pytest

import usv_formation_env as usv
from baselines import NSBPolicy, RandomPolicy
from usv_formation_env.config import ConfigError
from usv_formation_env.env import CENTRALIZED_ENV_ID, parallel_env


@pytest.fixture
def env():
    e = usv.parallel_env(max_time=2.0)
    e.reset(seed=0)
    return e


def _valid(env):
    return {a: np.zeros(2, dtype=np.float32) for a in env.agents}


def _assert_rejected(env, actions, match, exc=ValueError):
    """The step is rejected, changes nothing, and a valid step works afterwards."""
    before = env.fleet_state
    with pytest.raises(exc, match=match):
        env.step(actions)
    assert env.fleet_state is before
    env.step(_valid(env))
    assert env.fleet_state is not before


def test_step_before_reset():
    e = usv.parallel_env()
    with pytest.raises(RuntimeError, match=r"before reset\(\)"):
        e.step({a: np.zeros(2, np.float32) for a in e.possible_agents})
    with pytest.raises(RuntimeError, match="reset"):
        e.state()
    with pytest.raises(RuntimeError, match="reset"):
        _ = e.fleet_state
    e.reset(seed=0)
    e.step(_valid(e))


def test_step_after_the_end_then_reset(env):
    while env.agents:
        env.step(_valid(env))
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step({a: np.zeros(2, np.float32) for a in env.possible_agents})
    env.reset()
    env.step(_valid(env))


@pytest.mark.parametrize(
    "value, match",
    [
        ([np.nan, 0.0], "not finite"),
        ([0.0, np.inf], "not finite"),
        ([-np.inf, 0.0], "not finite"),
        ([1.5, 0.0], "outside the action space"),
        ([0.0, -1.01], "outside the action space"),
        ([0.0, 0.0, 0.0], r"shape \(3,\)"),
        ([[0.0, 0.0]], r"shape \(1, 2\)"),
        (0.5, r"shape \(\)"),
        (["a", "b"], "dtype"),
        ([1 + 1j, 0.0], "dtype"),
        ([True, False], "dtype"),
        (None, "dtype"),
        ([[0.0], [0.0, 1.0]], "dtype"),  # ragged
    ],
)
def test_bad_action_values(env, value, match):
    actions = _valid(env)
    actions["usv_2"] = value
    _assert_rejected(env, actions, f"usv_2.*{match}|{match}.*usv_2|{match}")


def test_action_error_names_the_agent_and_the_space(env):
    actions = _valid(env)
    actions["usv_5"] = np.array([2.0, 0.0], dtype=np.float32)
    with pytest.raises(ValueError) as info:
        env.step(actions)
    message = str(info.value)
    assert "usv_5" in message and "Box(-1.0, 1.0, (2,), float32)" in message and "rejected, not clipped" in message


def test_in_range_actions_of_other_numeric_dtypes_are_accepted(env):
    actions = _valid(env)
    actions["usv_0"] = np.array([0.25, -1.0], dtype=np.float64)
    actions["usv_1"] = [1, 0]
    actions["usv_2"] = (0.5, 0.5)
    env.step(actions)


def test_unknown_missing_and_non_dict_actions(env):
    actions = _valid(env)
    actions["usv_99"] = np.zeros(2, np.float32)
    _assert_rejected(env, actions, r"unknown or finished agent\(s\) \['usv_99'\]")
    actions = _valid(env)
    del actions["usv_4"]
    _assert_rejected(env, actions, r"missing actions for agent\(s\) \['usv_4'\]")
    _assert_rejected(env, [np.zeros(2)] * 8, "must be a dict")


def test_unknown_agent_in_space_queries(env):
    with pytest.raises(ValueError, match="unknown agent 'usv_8'"):
        env.observation_space("usv_8")
    with pytest.raises(ValueError, match="unknown agent 3"):
        env.action_space(3)


@pytest.mark.parametrize("seed", [-1, 1.5, "7", True])
def test_bad_seeds(env, seed):
    with pytest.raises(ValueError, match=r"seed=.*non-negative integer"):
        env.reset(seed=seed)
    env.step(_valid(env))


def test_bad_reset_options(env):
    with pytest.raises(ValueError, match="must be None or a dict"):
        env.reset(seed=0, options=[1, 2])
    with pytest.raises(ValueError, match=r"options\['eta'\].*shape \(8, 3\)"):
        env.reset(seed=0, options={"eta": np.zeros((7, 3))})
    with pytest.raises(ValueError, match=r"options\['eta'\].*finite"):
        env.reset(seed=0, options={"eta": np.full((8, 3), np.nan)})
    with pytest.warns(UserWarning, match=r"unknown reset option\(s\) \['etaa'\]; known options: \['eta'\]"):
        env.reset(seed=0, options={"etaa": 1})
    eta = np.zeros((8, 3))
    eta[:, 0] = 20.0 * np.arange(8)
    env.reset(seed=0, options={"eta": eta})
    assert np.array_equal(env.fleet_state.eta[0], eta)


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(ConfigError, match=r"unknown scenario 'paper2007'.*paper2006"):
        usv.parallel_env(scenario="paper2007")
    with pytest.raises(ConfigError, match="scenario name"):
        usv.parallel_env(scenario=2006)


def test_unknown_override_keys():
    with pytest.raises(ConfigError, match=r"unknown override\(s\) \['n_vesels'\]; allowed overrides"):
        usv.parallel_env(n_vesels=4)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['velocity_scal'\] in config.env"):
        usv.parallel_env(config={"env": {"velocity_scal": 3.0}})


@pytest.mark.parametrize(
    "overrides, match",
    [
        ({"config": {"vessel": {"mass_matrix": [[-25.8, 0, 0], [0, 33.8, 1.01], [0, 1.01, 2.76]]}}}, "VesselConfig.mass_matrix"),
        ({"config": {"vessel": {"hull_radius": 0.0}}}, r"VesselConfig.hull_radius=0.0 is invalid: must be > 0"),
        ({"config": {"simulation": {"dt": -0.01}}}, r"SimulationConfig.dt=-0.01 is invalid: must be > 0"),
        ({"max_time": 0.0}, r"SimulationConfig.duration=0.0 is invalid"),
        ({"safe_distance": -15.0}, r"GuidanceConfig.safe_distance=-15.0 is invalid"),
        ({"n_vessels": 1}, r"FleetConfig.n_vessels=1 is invalid: must be an integer >= 2"),
        ({"config": {"env": {"velocity_scale": 0.0}}}, r"EnvConfig.velocity_scale=0.0 is invalid: must be > 0"),
        ({"config": {"env": {"k_nearest_vessels": 1.5}}}, r"EnvConfig.k_nearest_vessels=1.5 is invalid: must be an integer >= 0"),
        ({"config": {"env": {"collision_handling": "ignore"}}}, r"collision_handling='ignore'.*\['penalize', 'terminate'\]"),
        ({"config": {"reward": {"collision": -1.0}}}, r"RewardConfig.collision=-1.0 is invalid: must be >= 0"),
        ({"config": {"reward": {"success_formation_error": 0.0}}}, r"RewardConfig.success_formation_error=0.0"),
    ],
)
def test_physically_invalid_config_values(overrides, match):
    with pytest.raises(ConfigError, match=match):
        usv.parallel_env(**overrides)


def test_bad_action_and_render_modes():
    with pytest.raises(ConfigError, match=r"action_mode='torque'.*\['velocity', 'residual', 'thrust'\]"):
        usv.parallel_env(action_mode="torque")
    with pytest.raises(ValueError, match=r"render_mode='rgb'.*\['human', 'rgb_array'\]"):
        usv.parallel_env(render_mode="rgb")
    e = usv.parallel_env()
    e.reset(seed=0)
    with pytest.raises(RuntimeError, match="render_mode"):
        e.render()


def test_config_and_overrides_together_are_refused():
    cfg = usv.make_config("paper2006")
    with pytest.raises(ConfigError, match="either config"):
        usv.parallel_env(config=cfg, n_vessels=4)
    with pytest.raises(ConfigError, match="either config"):
        usv.parallel_env(scenario="paper2006", config=cfg)
    with pytest.raises(ConfigError, match="must be a FleetConfig"):
        usv.parallel_env(config=42)
    env = usv.parallel_env(config=dataclasses.replace(cfg, n_vessels=3))
    assert env.possible_agents == ["usv_0", "usv_1", "usv_2"]


def test_world_sampler_must_return_a_world():
    with pytest.raises(TypeError, match="callable"):
        parallel_env(world_sampler=3)
    e = parallel_env(world_sampler=lambda config, rng: "a world")
    with pytest.raises(TypeError, match="World of batch size 1"):
        e.reset(seed=0)


def test_policy_bad_input(env):
    with pytest.raises(TypeError, match="usv_formation_v0 env"):
        NSBPolicy(object())
    with pytest.raises(ValueError, match=r"'velocity' or 'residual'.*'thrust'"):
        NSBPolicy(usv.parallel_env(action_mode="thrust"))
    with pytest.raises(ValueError, match="seed"):
        RandomPolicy(env, seed=-3)
    policy = NSBPolicy(env)
    obs, *_ = env.step(_valid(env))
    with pytest.raises(TypeError, match="dict agent -> observation"):
        policy([obs["usv_0"]])
    with pytest.raises(ValueError, match=r"unknown agent\(s\) \['boat'\]"):
        policy({**obs, "boat": obs["usv_0"]})
    with pytest.raises(ValueError, match=r"lack live agent\(s\) \['usv_7'\]"):
        policy({a: o for a, o in obs.items() if a != "usv_7"})
    env.step(policy(obs))
    fresh = usv.parallel_env()
    with pytest.raises(RuntimeError, match="reset"):
        NSBPolicy(fresh)({})


def test_centralized_env_bad_actions():
    import usv_formation_env.env  # noqa: F401 - registers the env

    env = gymnasium.make(CENTRALIZED_ENV_ID, max_time=1.0).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"joint action has shape \(8,\): expected \(16,\)"):
        env.step(np.zeros(8, np.float32))
    bad = np.zeros(16, np.float32)
    bad[5] = 3.0
    with pytest.raises(ValueError, match=r"usv_2.*outside the action space"):
        env.step(bad)
    env.step(np.zeros(16, np.float32))
