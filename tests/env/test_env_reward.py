"""The env's reward is the core's team_reward of (state, step record), whatever acted."""

import inspect

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import RandomPolicy
from usv_formation_env.metrics import EpisodeTally, update_tally
from usv_formation_env.reward import REWARD_TERMS, team_reward
from usv_formation_env.simulation import FleetSimulation, StepRecord


def test_team_reward_sees_no_action_or_controller():
    assert list(inspect.signature(team_reward).parameters) == ["config", "state", "record", "sigma_bd"]


@pytest.mark.parametrize("mode", ["velocity", "residual", "thrust"])
def test_env_reward_is_team_reward_of_state_and_record(mode):
    env = usv.parallel_env(action_mode=mode)
    policy = RandomPolicy(env, seed=1)
    obs, _ = env.reset(seed=9)
    for _ in range(15):
        obs, rewards, _, _, infos = env.step(policy(obs))
        state, record = env.fleet_state, env.last_step_record
        out = team_reward(env.config, state, record, env.simulation.barycenter_reference(state.time)[0])
        # The compiled backend scores with the same elementwise terms: equal to round-off.
        assert rewards["usv_0"] == pytest.approx(float(out.reward[0]), rel=1e-12, abs=1e-12)
        terms = infos["usv_0"]["reward_terms"]
        assert terms == pytest.approx({k: float(out.terms[k][0]) for k in REWARD_TERMS}, rel=1e-12, abs=1e-12)
        assert infos["usv_0"]["cost"] == float(out.cost[0])


def test_env_step_equals_core_step_with_the_decoded_command():
    env = usv.parallel_env()
    env.reset(seed=4)
    sim = FleetSimulation(env.config)
    state = sim.reset(4)
    action = np.array([[0.1, -0.2]] * 8, dtype=np.float32)
    state, record = sim.step(state, action[None].astype(np.float64) * env.config.env.velocity_scale)
    _, rewards, *_ = env.step({a: action[i] for i, a in enumerate(env.possible_agents)})
    assert np.array_equal(env.fleet_state.eta, state.eta)
    expected = team_reward(env.config, state, record, sim.barycenter_reference(state.time)[0])
    assert rewards["usv_0"] == pytest.approx(float(expected.reward[0]), rel=1e-12, abs=1e-12)


def _record(n, vessel_distance, obstacle_distance, tau=(0.0, 0.0)):
    ves = np.full((1, n, n), vessel_distance, dtype=float)
    ves[:, np.eye(n, dtype=bool)] = np.inf
    return StepRecord(
        tau_mean_square=np.broadcast_to(np.asarray(tau, dtype=float), (1, n, 2)).copy(),
        min_vessel_distance=ves,
        min_obstacle_distance=np.full((1, n, 1), obstacle_distance, dtype=float),
    )


def test_reward_terms_by_hand():
    cfg = usv.make_config("paper2006", n_vessels=3, obstacles=[{"type": "point", "position": (500.0, 0.0)}])
    sim = FleetSimulation(cfg)
    eta = np.array([[[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [20.0, 0.0, 0.0]]])
    state = sim.reset(eta=eta)
    sigma_bd = np.array([[13.0, 4.0]])  # barycenter (10, 0): error 5 m
    weights = cfg.reward
    # Far from everything, no force: only the formation and barycenter terms.
    out = team_reward(cfg, state, _record(3, 100.0, 100.0), sigma_bd)
    fe = float(np.sqrt(np.mean(np.sum((state.offsets[0] - (eta[0, :, :2] - [10.0, 0.0])) ** 2, axis=-1))))
    assert out.terms["formation_error"][0] == pytest.approx(-weights.formation_error * fe)
    assert out.terms["barycenter_error"][0] == pytest.approx(-weights.barycenter_error * 5.0)
    assert out.terms["clearance_violation"][0] == 0.0 == out.terms["collision"][0] == out.terms["control_effort"][0]
    assert out.cost[0] == 0.0
    # Every vessel 7.5 m from the others (half the 15 m safe distance) and 0.5 m from the obstacle.
    out = team_reward(cfg, state, _record(3, 7.5, 0.5, tau=(31.6**2, 0.0)), sigma_bd)
    assert out.clearance_violation[0] == pytest.approx((15.0 - 0.5) / 15.0)
    assert out.contacts[0] == 3  # three vessel-obstacle contacts (hull radius 1 m); no vessel pair
    assert out.cost[0] == 3.0
    assert out.terms["collision"][0] == -weights.collision * 3
    assert out.terms["control_effort"][0] == pytest.approx(-weights.control_effort * 1.0)
    assert out.reward[0] == pytest.approx(sum(out.terms[k][0] for k in REWARD_TERMS))


def test_tally_counts_contact_onsets_once():
    tally = EpisodeTally.empty(1, 2, 0)
    touching = np.array([[[False, True], [False, False]]])
    apart = np.zeros_like(touching)
    none = np.zeros((1, 2, 0), dtype=bool)
    clearance = np.array([[1.5, 1.5]])
    for contact in (touching, touching, apart, touching):
        tally = update_tally(tally, contact, none, clearance, 15.0, np.array([2.0]))
    assert tally.collisions[0] == 2
    assert tally.clearance_violations[0] == 4
    assert tally.mean_control_effort[0] == 2.0


def _colliding_start():
    eta = np.zeros((8, 3))
    eta[:, 0] = 30.0 * np.arange(8)
    eta[1, 0] = 1.0  # vessel 1 overlaps vessel 0 (hull discs of 1 m radius)
    return eta


def test_collision_is_penalised_and_counted_by_default():
    env = usv.parallel_env(max_time=1.0)
    assert env.config.env.collision_handling == "penalize"
    env.reset(seed=0, options={"eta": _colliding_start()})
    _, _, terms, _, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    info = infos["usv_0"]
    assert info["cost"] >= 1.0
    assert info["reward_terms"]["collision"] == -env.config.reward.collision * info["metrics"]["contacts"]
    assert info["metrics"]["collisions"] >= 1
    assert not any(terms.values()) and env.agents  # the episode goes on
    assert info["metrics"]["success"] is False


def test_collision_terminates_when_configured():
    env = usv.parallel_env(config={"env": {"collision_handling": "terminate"}})
    env.reset(seed=0, options={"eta": _colliding_start()})
    _, _, terms, truncs, _ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert all(terms.values()) and not any(truncs.values())
    assert env.agents == []


def test_weighted_terms_take_the_quantities_in_reward_terms_order():
    from usv_formation_env.reward import term_weights, weighted_terms

    assert tuple(inspect.signature(weighted_terms).parameters)[1:] == REWARD_TERMS
    cfg = usv.make_config("paper2006")
    weights = term_weights(cfg.reward)
    assert weights.tolist() == [getattr(cfg.reward, name) for name in REWARD_TERMS]
    quantities = [np.linspace(0.0, 3.0, 4) + k for k in range(5)]
    *terms, total = weighted_terms(weights, *quantities)
    assert all(np.array_equal(t, -w * q) for t, w, q in zip(terms, weights, quantities, strict=True))
    assert np.array_equal(total, sum(terms))
