"""The training-only per-vessel clearance penalty (``--vessel-clearance``, train/shaping.py)."""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecEnvWrapper

import usv_formation_env as usv
from train.ppo import make_training_env, parse_args, wrap_training_env
from train.shaping import VesselClearancePenalty, nearest_clearance
from usv_formation_env.metrics import clearance_shortfall, vessel_clearance
from usv_formation_env.obstacles import closest_obstacle_points


def _close_poses(env) -> np.ndarray:
    """Funnel poses: vessels 0 and 1 6 m apart, vessel 2 8 m from the narrow end of a wall, the others clear."""
    n = env.n_vessels
    eta = np.zeros((1, n, 3))
    eta[0, :, 0] = 20.0 * np.arange(n)  # 20 m apart along the path, away from the walls
    eta[0, 1, :2] = (6.0, 0.0)
    eta[0, 2, :2] = (118.0, 30.0)  # 8 m past the end (110, 30) of the upper wall
    return eta


def test_the_clearance_read_from_the_observations_is_the_distance_to_the_nearest_vessel_or_obstacle():
    env = usv.batched_env(num_envs=1, scenario="funnel", action_mode="velocity")
    obs = env.reset(seed=3, eta=_close_poses(env))
    positions = env.fleet_state.positions
    gaps = np.linalg.norm(positions[:, :, None, :] - positions[:, None, :, :], axis=-1)
    gaps[:, np.arange(env.n_vessels), np.arange(env.n_vessels)] = np.inf
    _, obstacle, _ = closest_obstacle_points(env.simulation.world.obstacles, positions)
    expected = vessel_clearance(gaps, obstacle)
    observed = nearest_clearance(obs, env.observation_layout)
    np.testing.assert_allclose(observed, expected, rtol=1e-5, atol=1e-3)
    assert observed[0, 0] == pytest.approx(6.0, abs=1e-3) and observed[0, 2] == pytest.approx(8.0, abs=1e-3)


def _recipe(*extra: str):
    return parse_args(["--scenario", "funnel", "--action-mode", "velocity", "--num-envs", "2", "--max-time", "0.5", *extra])


def test_each_slot_pays_its_own_shortfall_and_the_terminal_observation_counts_at_an_episode_end():
    args = _recipe()
    plain, raw = make_training_env(args, heldout=set()), make_training_env(args, heldout=set())
    penalised = VesselClearancePenalty(raw, raw.batch.observation_layout, weight=4.0, safe_distance=15.0)
    plain.reset(), penalised.reset()
    actions = np.zeros((plain.num_envs, 2), dtype=np.float32)
    ended = False
    for _ in range(plain.batch.config.simulation.guidance_steps):
        obs, team, dones, infos = plain.step(actions)
        _, rewards, _, _ = penalised.step(actions)
        reached = np.array([infos[k]["terminal_observation"] if dones[k] else obs[k] for k in range(len(obs))])
        shortfall = clearance_shortfall(nearest_clearance(reached, raw.batch.observation_layout), 15.0)
        np.testing.assert_allclose(rewards, team - 4.0 * shortfall, rtol=1e-5, atol=1e-5)
        ended |= bool(dones.any())
    assert ended, "the 0.5 s missions end inside the loop"


def test_the_option_adds_the_wrapper_to_the_training_env_and_zero_leaves_it_out():
    def wrappers(venv) -> list[type]:
        kinds = []
        while isinstance(venv, VecEnvWrapper):
            kinds.append(type(venv))
            venv = venv.venv
        return kinds

    on = wrap_training_env(_recipe("--vessel-clearance", "5"), "funnel", set(), 0, None)[0]
    off = wrap_training_env(_recipe(), "funnel", set(), 0, None)[0]
    assert VesselClearancePenalty in wrappers(on) and VesselClearancePenalty not in wrappers(off)


@pytest.mark.parametrize(
    ("weight", "safe", "match"), [(-1.0, 15.0, r"clearance weight=-1\.0"), (1.0, 0.0, r"safe_distance=0\.0")]
)
def test_a_bad_weight_or_safe_distance_is_refused_by_name(weight, safe, match):
    raw = make_training_env(_recipe(), heldout=set())
    with pytest.raises(ValueError, match=match):
        VesselClearancePenalty(raw, raw.batch.observation_layout, weight=weight, safe_distance=safe)


@pytest.mark.parametrize("flag", ["--vessel-clearance", "--vessel-distance", "--shaping"])
@pytest.mark.parametrize("value", ["-1", "nan", "inf"])
def test_a_negative_or_non_finite_training_weight_is_refused_by_name(flag, value, capsys):
    with pytest.raises(SystemExit):
        _recipe(flag, value)
    assert f"{flag}={float(value)} is invalid: must be a finite weight >= 0" in capsys.readouterr().err
