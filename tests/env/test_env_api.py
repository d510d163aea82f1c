"""PettingZoo compliance of usv_formation_v0 for every registered scenario, and its basic contract."""

import subprocess
import sys

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test

import usv_formation_env as usv
from usv_formation_env.env import ENV_NAME, UsvFormationEnv, aec_env, parallel_env
from usv_formation_env.env import parallel as parallel_module

SCENARIOS = list(usv.SCENARIOS)
MODES = ("velocity", "residual", "thrust")

# parallel_api_test calls reset(seed=0, options={"options": 1}); unknown options warn.
pytestmark = pytest.mark.filterwarnings("ignore:ignoring unknown reset option")


def _numpy_cases() -> list:
    """(scenario, mode) pairs on the numpy backend (~1.5 s of numpy per 100 steps): paper2006 in every mode, the
    other scenarios as extended checks. The adapter under test is the same for both backends, and the numpy
    backend's steps on every scenario and mode are checked against the golden record (tests/test_golden.py)."""
    return [
        pytest.param(
            scenario, mode, "numpy", marks=() if scenario == "paper2006" else pytest.mark.extended, id=f"{scenario}-{mode}-numpy"
        )
        for scenario in SCENARIOS
        for mode in MODES
    ]


ALL_CASES = [
    *(pytest.param(s, m, "numba", id=f"{s}-{m}-numba") for s in SCENARIOS for m in MODES),
    *_numpy_cases(),
]


@pytest.mark.parametrize(("scenario", "mode", "backend"), ALL_CASES, indirect=["backend"])
def test_parallel_api_whole_episodes(scenario, mode, backend_config):
    # Short mission (max_time=5 s, 50 steps) so that both of the test's episodes end by
    # truncation inside it; the real 150 s mission would take ~15 s per call.
    env = parallel_env(scenario=scenario, action_mode=mode, max_time=5.0, config=backend_config)
    parallel_api_test(env, num_cycles=1000)


@pytest.mark.parametrize(
    ("scenario", "backend"),
    [
        *((s, "numba") for s in SCENARIOS),
        *(pytest.param(s, "numpy", marks=() if s == "paper2006" else pytest.mark.extended) for s in SCENARIOS),
    ],
    indirect=["backend"],
)
def test_parallel_api_real_config(scenario, backend_config):
    # The real config, unmodified but for the backend: the first 40 steps of each episode.
    parallel_api_test(parallel_env(scenario=scenario, config=backend_config), num_cycles=40)


@pytest.mark.parametrize(
    ("scenario", "mode"),
    [
        pytest.param(s, m, marks=() if m == "velocity" or s == "paper2006" else pytest.mark.extended)
        for s in SCENARIOS
        for m in MODES
    ],
)
def test_parallel_seed(scenario, mode):
    # Every scenario in velocity mode and paper2006 in every mode; the other pairs are extended checks (the
    # action decoding the mode changes holds no state that seeding could miss).
    # PettingZoo's seed test steps two envs to the end of the episode; a 20 s mission (200 steps,
    # past the first slot reassignments and into the obstacles' range) instead of the whole one.
    parallel_seed_test(lambda: parallel_env(scenario=scenario, action_mode=mode, max_time=20.0))


@pytest.mark.parametrize(("scenario", "mode", "backend"), _numpy_cases(), indirect=["backend"])
def test_parallel_seed_short_missions(scenario, mode, backend_config):
    # The seed test steps up to 2000 times per env: on numpy (~15 ms a step) the real mission
    # would take a minute per case, so a 5 s mission (50 steps, ending by truncation).
    parallel_seed_test(lambda: parallel_env(scenario=scenario, action_mode=mode, max_time=5.0, config=backend_config))


RENDERED = ("paper2006", "random_obstacles", "funnel_faults")
"""The scenarios render_test runs on by default: segments, polygons and points, and a fleet that loses a vessel."""


@pytest.mark.filterwarnings("ignore:render_mode='human' needs an interactive")
@pytest.mark.parametrize("scenario", [pytest.param(s, marks=() if s in RENDERED else pytest.mark.extended) for s in SCENARIOS])
def test_render(scenario):
    render_test(lambda render_mode=None: aec_env(scenario=scenario, render_mode=render_mode))


def test_name_agents_and_metadata():
    env = usv.parallel_env(n_vessels=5)
    assert isinstance(env, UsvFormationEnv)
    assert str(env) == ENV_NAME == env.metadata["name"] == "usv_formation_v0"
    assert env.possible_agents == [f"usv_{i}" for i in range(5)]
    assert env.agents == []
    env.reset(seed=0)
    assert env.agents == env.possible_agents
    assert env.agents is not env.possible_agents
    assert set(env.metadata["render_modes"]) == {"human", "rgb_array"}
    assert env.metadata["render_fps"] == env.config.env.render_fps


@pytest.mark.parametrize("mode", MODES)
def test_spaces_are_cached_per_agent(mode):
    env = usv.parallel_env(action_mode=mode)
    for agent in env.possible_agents:
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.action_space(agent) is env.action_space(agent)
        assert env.action_space(agent).shape == (2,)
        assert env.action_space(agent).dtype == np.float32
        assert np.all(env.action_space(agent).low == -1.0) and np.all(env.action_space(agent).high == 1.0)
        assert env.observation_space(agent).dtype == np.float32
    # Distinct objects per agent, so seeding one agent's space leaves the others alone.
    assert env.action_space("usv_0") is not env.action_space("usv_1")
    size = env.observation_layout.size
    assert env.observation_space("usv_0").shape == (size,)
    assert size == (34 if mode == "residual" else 32)


@pytest.mark.parametrize("mode", MODES)
def test_observations_and_state_stay_in_their_spaces(mode):
    env = usv.parallel_env(action_mode=mode, max_time=3.0)
    obs, _ = env.reset(seed=4)
    for agent in env.possible_agents:
        env.action_space(agent).seed(10 + int(agent[4:]))
    while env.agents:
        for agent, o in obs.items():
            assert o.dtype == np.float32
            assert env.observation_space(agent).contains(o), agent
        state = env.state()
        assert state.dtype == np.float32 and env.state_space.contains(state)
        obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
    assert env.state_layout.size == 7 + 9 * env.config.n_vessels


def test_truncation_ends_all_agents_together_at_max_time():
    env = usv.parallel_env(max_time=2.0)
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, rewards, terms, truncs, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        steps += 1
        assert set(rewards) == set(terms) == set(truncs) == set(infos) == set(env.possible_agents)
        assert len(set(rewards.values())) == 1  # one team reward
        assert not any(terms.values())
    assert steps == 20
    assert all(truncs.values())
    assert infos["usv_0"]["metrics"]["time_s"] == pytest.approx(2.0)


def test_infos_hold_reward_terms_cost_and_metrics():
    env = usv.parallel_env(max_time=1.0)
    _, infos = env.reset(seed=0)
    expected_metrics = {
        "time_s",
        "formation_error_m",
        "barycenter_error_m",
        "min_clearance_m",
        "episode_min_clearance_m",
        "clearance_violations",
        "contacts",
        "collisions",
        "control_effort",
        "mean_control_effort",
        "return",
        "success",
    }
    for info in infos.values():
        assert set(info) == {"reward_terms", "cost", "metrics"}
        assert set(info["metrics"]) == expected_metrics
    total = 0.0
    while env.agents:
        _, rewards, _, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        info = infos["usv_3"]
        assert set(info["reward_terms"]) == {
            "formation_error",
            "barycenter_error",
            "clearance_violation",
            "collision",
            "control_effort",
        }
        assert sum(info["reward_terms"].values()) == pytest.approx(rewards["usv_3"], rel=1e-12, abs=1e-12)
        assert all(v <= 0.0 for v in info["reward_terms"].values())
        total += rewards["usv_3"]
        assert info["metrics"]["return"] == pytest.approx(total)
        assert info["cost"] >= 0.0


def test_observation_fields_are_all_documented():
    doc = parallel_module.__doc__
    for mode in MODES:
        layout = usv.parallel_env(action_mode=mode).observation_layout
        for name in layout.names:
            generic = name
            for prefix in ("vessel", "obstacle"):
                if name.startswith(prefix) and name[len(prefix)].isdigit():
                    generic = prefix + "{j}" + name[len(prefix) :].lstrip("0123456789")
            assert f"``{generic}``" in doc, f"observation field {name!r} is missing from the env docstring table"


def test_top_level_parallel_env_imports_the_env_lazily():
    code = (
        "import sys, usv_formation_env as usv;"
        "assert 'pettingzoo' not in sys.modules and 'gymnasium' not in sys.modules;"
        "env = usv.parallel_env(max_time=1.0);"
        "assert 'pettingzoo' in sys.modules;"
        "print(type(env).__name__)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip() == "UsvFormationEnv"
