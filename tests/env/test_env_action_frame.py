"""EnvConfig.action_frame: heading-frame velocity and residual actions, and the NED default unchanged."""

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import NSBPolicy
from baselines.slot_tracking import SlotTrackingPolicy
from usv_formation_env.actions import action_to_velocity, residual_to_velocity, velocity_to_action
from usv_formation_env.config import ConfigError

OPEN_WATER = {"obstacles": [], "max_time": 20.0}
"""paper2006 without its walls, 20 s: the open-water proxy, short."""


def _heading(frame, mode="velocity", scale=6.0):
    return usv.batched_env(
        "paper2006",
        num_envs=2,
        action_mode=mode,
        config={"env": {"velocity_scale": scale, "action_frame": frame}},
        **OPEN_WATER,
    )


def test_action_frame_is_validated():
    with pytest.raises(ConfigError, match=r"EnvConfig.action_frame='body' is invalid: must be one of \['ned', 'heading'\]"):
        usv.make_config(config={"env": {"action_frame": "body"}})


def test_heading_frame_action_is_rotated_by_psi():
    psi = np.array([0.0, np.pi / 2, np.pi, -np.pi / 4])
    forward = np.tile(np.float32([0.5, 0.0]), (4, 1))
    velocity = action_to_velocity(forward, 4.0, psi)
    np.testing.assert_allclose(velocity, 2.0 * np.stack([np.cos(psi), np.sin(psi)], axis=-1), atol=1e-12)
    # encoding in the heading frame and decoding give the velocity back (within the box)
    v = np.array([[1.0, -2.0], [3.0, 0.5], [-0.2, 0.1], [2.5, 2.5]])
    np.testing.assert_allclose(action_to_velocity(velocity_to_action(v, 4.0, psi), 4.0, psi), v, atol=1e-6)
    # psi None is the NED frame, bit for bit
    np.testing.assert_array_equal(action_to_velocity(forward, 4.0, None), action_to_velocity(forward, 4.0))


def test_heading_frame_saturates_in_its_own_box():
    action = velocity_to_action(np.array([[0.0, 10.0]]), 5.0, np.array([np.pi / 2]))
    np.testing.assert_allclose(action, [[1.0, 0.0]], atol=1e-7)  # east = forward when psi = 90 deg


def test_zero_residual_is_nsb_bit_for_bit_in_the_heading_frame():
    env = _heading("heading", mode="residual")
    env.reset(seed=[3, 4])
    nsb = env._nsb_entry()[2]
    command, _ = env._decode(np.zeros((2, env.n_vessels, 2), dtype=np.float32))
    np.testing.assert_array_equal(command, action_to_velocity(nsb, 6.0))
    residual = np.full((2, env.n_vessels, 2), 0.5, dtype=np.float32)
    psi = env.fleet_state.eta[..., 2]
    np.testing.assert_array_equal(env._decode(residual)[0], residual_to_velocity(nsb, residual, 6.0, 2.0, psi))


@pytest.mark.parametrize("policy_class", [NSBPolicy, SlotTrackingPolicy])
def test_policies_score_alike_in_both_frames(policy_class):
    """NSB (through ``env.nsb_action()``) and the slot-tracking rule command the same velocities in either frame."""
    returns = {}
    for frame in ("ned", "heading"):
        env = usv.parallel_env("paper2006", action_mode="velocity", config={"env": {"action_frame": frame}}, **OPEN_WATER)
        policy = policy_class(env)
        obs, _ = env.reset(seed=11)
        total = 0.0
        for _ in range(env.config.simulation.guidance_steps):
            obs, rewards, _, _, _ = env.step(policy(obs))
            total += next(iter(rewards.values()))
            if not env.agents:
                break
        returns[frame] = total
    # the same commands up to the float32 rounding of the action in another frame (60 m/s: no saturation)
    assert returns["heading"] == pytest.approx(returns["ned"], rel=1e-3)
