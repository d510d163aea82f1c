"""Egocentric observations: what each field holds, padding, bounds, and invariance to the frame."""

import numpy as np
import pytest

import usv_formation_env as usv
from usv_formation_env.geometry import rotation_2d


def _field(env, obs, agent, name):
    return obs[agent][env.observation_layout.index(name)]


def _heading_frame(vec, psi):
    return rotation_2d(psi).T @ vec


def test_own_state_slot_and_barycenter_fields():
    env = usv.parallel_env()
    obs, _ = env.reset(seed=1)
    for _ in range(30):
        obs, *_ = env.step({a: np.full(2, 0.05, np.float32) for a in env.agents})
    state = env.fleet_state
    pos = state.positions[0]
    sigma_bd, sigma_dot_bd = env.simulation.barycenter_reference(state.time)
    for i, agent in enumerate(env.possible_agents):
        psi = state.eta[0, i, 2]
        got = [_field(env, obs, agent, k) for k in ("u", "v", "r", "cos_psi", "sin_psi")]
        np.testing.assert_allclose(got, [*state.nu[0, i], np.cos(psi), np.sin(psi)], rtol=1e-6, atol=1e-6)
        slot = pos.mean(axis=0) + state.offsets[0, i] - pos[i]
        np.testing.assert_allclose(
            [_field(env, obs, agent, "slot_x"), _field(env, obs, agent, "slot_y")],
            _heading_frame(slot, psi),
            rtol=1e-5,
            atol=1e-4,
        )
        error = sigma_bd[0] - pos.mean(axis=0)
        got = [_field(env, obs, agent, "barycenter_error_x"), _field(env, obs, agent, "barycenter_error_y")]
        np.testing.assert_allclose(got, _heading_frame(error, psi), rtol=1e-5, atol=1e-4)
        got = [_field(env, obs, agent, "barycenter_rate_x"), _field(env, obs, agent, "barycenter_rate_y")]
        np.testing.assert_allclose(got, _heading_frame(sigma_dot_bd[0], psi), rtol=1e-5, atol=1e-5)


def test_nearest_vessels_and_obstacles_come_nearest_first_with_padding():
    eta = np.array([[0.0, 0.0, 0.0], [0.0, 30.0, np.pi / 2]])
    env = usv.parallel_env(
        n_vessels=2, obstacles=[{"type": "point", "position": (50.0, 0.0)}, {"type": "point", "position": (-20.0, 0.0)}]
    )
    obs, _ = env.reset(seed=0, options={"eta": eta})
    o = dict(zip(env.observation_layout.names, obs["usv_0"]))
    # Heading north: x forward = north, y starboard = east.
    assert (o["vessel0_x"], o["vessel0_y"], o["vessel0_present"]) == pytest.approx((0.0, 30.0, 1.0), abs=1e-5)
    assert o["vessel1_present"] == o["vessel2_present"] == 0.0 == o["vessel1_x"]
    assert (o["obstacle0_x"], o["obstacle0_y"], o["obstacle0_present"]) == pytest.approx((-20.0, 0.0, 1.0), abs=1e-5)
    assert (o["obstacle1_x"], o["obstacle1_present"]) == pytest.approx((50.0, 1.0), abs=1e-5)
    o = dict(zip(env.observation_layout.names, obs["usv_1"]))
    # Heading east: the other vessel, 30 m to the west, is 30 m astern.
    assert (o["vessel0_x"], o["vessel0_y"]) == pytest.approx((-30.0, 0.0), abs=1e-4)


def test_no_obstacles_means_padding_only():
    env = usv.parallel_env(obstacles=[])
    obs, _ = env.reset(seed=0)
    layout = env.observation_layout
    for name in ("obstacle0_x", "obstacle0_present", "obstacle1_present"):
        assert all(obs[a][layout.index(name)] == 0.0 for a in env.agents)


def test_fields_are_clipped_to_their_bounds():
    eta = np.zeros((8, 3))
    eta[:, 0] = 20.0 * np.arange(8)
    eta[7, 0] = 5000.0  # far beyond the 1000 m range of relative positions
    env = usv.parallel_env()
    obs, _ = env.reset(seed=0, options={"eta": eta})
    space = env.observation_space("usv_7")
    assert space.contains(obs["usv_7"])
    assert np.max(np.abs(obs["usv_7"])) == 1000.0


def test_observations_do_not_depend_on_where_the_mission_is_or_how_it_is_oriented():
    # Translate and rotate the whole mission (path, obstacles, current, initial poses):
    # the egocentric observations are unchanged but for cos/sin of the heading.
    rng = np.random.default_rng(0)
    angle, shift = 0.7, np.array([130.0, -45.0])
    rot = rotation_2d(angle)

    def move(p):
        return tuple(rot @ np.asarray(p, dtype=float) + shift)

    base = usv.make_config("paper2006")
    moved = usv.make_config(
        "paper2006",
        path={"start": move(base.path.start), "goal": move(base.path.goal)},
        obstacles=[{"type": "segment", "start": move(o.start), "end": move(o.end)} for o in base.obstacles],
        current=tuple(rot @ np.asarray(base.current)),
    )
    eta = np.column_stack([rng.uniform(-40, 40, (8, 2)), rng.uniform(-np.pi, np.pi, 8)])
    eta_moved = np.column_stack([eta[:, :2] @ rot.T + shift, eta[:, 2] + angle])
    env_a, env_b = usv.parallel_env(config=base), usv.parallel_env(config=moved)
    obs_a, _ = env_a.reset(seed=0, options={"eta": eta})
    obs_b, _ = env_b.reset(seed=0, options={"eta": eta_moved})
    for _ in range(20):
        actions = {a: np.full(2, 0.0, np.float32) for a in env_a.agents}
        obs_a, *_ = env_a.step(actions)
        obs_b, *_ = env_b.step(actions)
    keep = [k for k, name in enumerate(env_a.observation_layout.names) if name not in ("cos_psi", "sin_psi")]
    for agent in env_a.agents:
        np.testing.assert_allclose(obs_a[agent][keep], obs_b[agent][keep], rtol=1e-4, atol=1e-3)
