"""The residual mode with a zero action is the NSB baseline in the velocity mode, bit for bit."""

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import NSBPolicy
from usv_formation_env.actions import action_to_velocity, residual_to_velocity, velocity_to_action

# A whole (short) episode: 40 s covers the forming up from the random start, vessel-vessel
# avoidance and the first 7 s of wall avoidance at the funnel (walls become active at
# about 32.4 s); the full 150 s mission would triple the test time.
MAX_TIME = 40.0


def _episode(mode, seed):
    env = usv.parallel_env(action_mode=mode, max_time=MAX_TIME)
    policy = NSBPolicy(env)
    obs, _ = env.reset(seed=seed)
    eta, nu, commands, rewards, infos, observations = [env.fleet_state.eta], [env.fleet_state.nu], [], [], [], [obs]
    wall_task_seen = False
    steps = 0
    while env.agents and steps <= env.config.simulation.guidance_steps:  # hard cap
        tasks = env.nsb_guidance().obstacle_tasks
        wall_task_seen |= bool(np.any(tasks.active & ~tasks.is_vessel))
        actions = policy(obs)
        commands.append(np.stack([actions[a] for a in env.possible_agents]))
        obs, rew, _, _, info = env.step(actions)
        eta.append(env.fleet_state.eta)
        nu.append(env.fleet_state.nu)
        rewards.append(rew)
        infos.append(info)
        observations.append(obs)
        steps += 1
    return {
        "eta": np.stack(eta),
        "nu": np.stack(nu),
        "commands": np.stack(commands),
        "rewards": rewards,
        "infos": infos,
        "obs": observations,
        "wall_task_seen": wall_task_seen,
        "steps": steps,
        "size": env.observation_layout.size,
    }


def test_zero_residual_reproduces_nsb_velocity_mode_bit_for_bit():
    velocity = _episode("velocity", seed=0)
    residual = _episode("residual", seed=0)
    assert velocity["steps"] == residual["steps"] == int(round(MAX_TIME / 0.1))
    assert velocity["wall_task_seen"], "the compared window should include wall avoidance"
    assert not np.any(residual["commands"])  # NSBPolicy sends zero residuals
    assert np.array_equal(velocity["eta"], residual["eta"])
    assert np.array_equal(velocity["nu"], residual["nu"])
    assert velocity["rewards"] == residual["rewards"]
    assert velocity["infos"] == residual["infos"]
    # The observations share every field but the residual mode's trailing NSB command.
    common = velocity["size"]
    for ov, orr in zip(velocity["obs"], residual["obs"]):
        assert all(np.array_equal(ov[a], orr[a][:common]) for a in ov)


def test_residual_observation_holds_the_nsb_command_it_adds_to():
    env = usv.parallel_env(action_mode="residual")
    obs, _ = env.reset(seed=3)
    layout = env.observation_layout
    nsb = action_to_velocity(env.nsb_action(), env.config.env.velocity_scale)
    psi = env.fleet_state.eta[0, :, 2]
    c, s = np.cos(psi), np.sin(psi)
    heading_frame = np.stack([c * nsb[:, 0] + s * nsb[:, 1], -s * nsb[:, 0] + c * nsb[:, 1]], axis=-1)
    got = np.stack([obs[a][[layout.index("nsb_x"), layout.index("nsb_y")]] for a in env.possible_agents])
    np.testing.assert_array_equal(got, heading_frame.astype(np.float32))


def test_nonzero_residual_adds_the_scaled_action_to_the_nsb_command():
    env = usv.parallel_env(action_mode="residual")
    env.reset(seed=2)
    sim, state = env.simulation, env.fleet_state
    residual = np.tile(np.array([0.5, -0.25], dtype=np.float32), (env.config.n_vessels, 1))
    expected = residual_to_velocity(env.nsb_action()[None], residual[None], env.config.env.velocity_scale, 2.0)
    np.testing.assert_array_equal(expected[0] - action_to_velocity(env.nsb_action(), 60.0), np.tile([1.0, -0.5], (8, 1)))
    core_state, _ = sim.step(state, expected)
    env.step({a: residual[i] for i, a in enumerate(env.possible_agents)})
    assert np.array_equal(env.fleet_state.eta, core_state.eta)


def test_velocity_encoding_keeps_direction_when_it_saturates():
    v = np.array([[120.0, -30.0], [3.0, 4.0], [-0.0, -0.0], [0.0, -70.0]])
    a = velocity_to_action(v, 60.0)
    assert a.dtype == np.float32
    assert np.all(np.abs(a) <= 1.0)
    np.testing.assert_allclose(a[0], [1.0, -0.25], rtol=1e-7)  # shrunk along its direction
    np.testing.assert_allclose(action_to_velocity(a[1], 60.0), [3.0, 4.0], rtol=1e-7)  # below the scale: kept
    assert not np.any(np.signbit(a[a == 0.0]))  # no negative zeros (see actions.py)
    np.testing.assert_allclose(a[3], [0.0, -1.0])


@pytest.mark.parametrize("residual", [0.0, -0.0])
def test_zero_residual_of_either_sign_changes_no_bit(residual):
    rng = np.random.default_rng(0)
    v = rng.normal(scale=30.0, size=(1000, 2))
    v[:10] = 0.0
    nsb_action = velocity_to_action(v, 60.0)
    decoded = action_to_velocity(nsb_action, 60.0)
    with_residual = residual_to_velocity(nsb_action, np.full_like(nsb_action, residual), 60.0, 2.0)
    assert np.array_equal(decoded, with_residual)
    assert np.array_equal(np.signbit(decoded), np.signbit(with_residual))
