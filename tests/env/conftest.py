"""Helpers shared by the environment tests."""

from __future__ import annotations

import numpy as np
import pytest

from usv_formation_env.metrics import contact_pairs, control_effort
from usv_formation_env.rollout import MissionRecord


def run_policy(env, policy, seed, max_steps):
    """Run ``policy`` from ``reset(seed)`` for at most ``max_steps`` steps (a hard cap).

    Returns a dict of per-step lists: eta, nu (after reset and after every step),
    rewards, infos, observations (after every step).
    """
    obs, infos = env.reset(seed=seed)
    out = {"eta": [env.fleet_state.eta.copy()], "nu": [env.fleet_state.nu.copy()], "rewards": [], "infos": [infos], "obs": [obs]}
    for _ in range(max_steps):
        if not env.agents:
            break
        obs, rewards, _, _, infos = env.step(policy(obs))
        out["eta"].append(env.fleet_state.eta.copy())
        out["nu"].append(env.fleet_state.nu.copy())
        out["rewards"].append(rewards)
        out["infos"].append(infos)
        out["obs"].append(obs)
    return out


def record_episode(env, policy, seed, max_steps) -> tuple[MissionRecord, dict]:
    """An env episode as the core's :class:`MissionRecord`, so that its acceptance checks apply.

    Returns the record and the infos of the last step. ``max_steps`` caps the episode.
    """
    obs, infos = env.reset(seed=seed)
    sim = env.simulation
    state = env.fleet_state
    keep = {"time": [state.time[0]], "eta": [state.eta], "nu": [state.nu], "offsets": [state.offsets]}
    keep["sigma_bd"] = [sim.barycenter_reference(state.time)[0]]
    obs_err, obs_act, min_ves, min_obs, collisions, effort = [], [], [], [], [], []
    prev = None
    hull = env.config.vessel.hull_radius
    for _ in range(max_steps):
        if not env.agents:
            break
        guidance = env.nsb_guidance()
        obs, _, _, _, infos = env.step(policy(obs))
        state, record = env.fleet_state, env.last_step_record
        ves, ob = contact_pairs(record.min_vessel_distance, record.min_obstacle_distance, hull)
        onsets = ves.sum(axis=(1, 2)) + ob.sum(axis=(1, 2))
        if prev is not None:
            onsets = (ves & ~prev[0]).sum(axis=(1, 2)) + (ob & ~prev[1]).sum(axis=(1, 2))
        prev = (ves, ob)
        keep["time"].append(state.time[0])
        keep["eta"].append(state.eta)
        keep["nu"].append(state.nu)
        keep["offsets"].append(state.offsets)
        keep["sigma_bd"].append(sim.barycenter_reference(state.time)[0])
        obs_err.append(guidance.obstacle_error)
        obs_act.append(guidance.obstacle_tasks.active.sum(axis=-1))
        min_ves.append(record.min_vessel_distance.min(axis=-1))
        min_obs.append(record.min_obstacle_distance.min(axis=-1, initial=np.inf))
        collisions.append(onsets)
        effort.append(control_effort(record.tau_mean_square))
    mission = MissionRecord(
        config=env.config,
        seeds=[seed],
        time=np.asarray(keep["time"]),
        eta=np.stack(keep["eta"]),
        nu=np.stack(keep["nu"]),
        offsets=np.stack(keep["offsets"]),
        sigma_bd=np.stack(keep["sigma_bd"]),
        obstacle_error=np.stack(obs_err),
        obstacle_active=np.stack(obs_act),
        min_vessel_distance=np.stack(min_ves),
        min_obstacle_distance=np.stack(min_obs),
        collisions=np.stack(collisions),
        control_effort=np.stack(effort),
        obstacles=sim.world.obstacles.segments[0],
    )
    return mission, next(iter(infos.values()))


@pytest.fixture(name="run_policy")
def _run_policy_fixture():
    return run_policy


@pytest.fixture(name="record_episode")
def _record_episode_fixture():
    return record_episode
