"""Helpers shared by the environment tests."""

from __future__ import annotations

import pytest

from usv_formation_env.rollout import MissionRecord, MissionRecorder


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
    recorder = MissionRecorder(env.simulation, env.fleet_state, [seed])
    for _ in range(max_steps):
        if not env.agents:
            break
        guidance = env.nsb_guidance()
        obs, _, _, _, infos = env.step(policy(obs))
        recorder.add(guidance, env.fleet_state, env.last_step_record)
    mission = recorder.finish()
    return mission, next(iter(infos.values()))


@pytest.fixture(name="run_policy")
def _run_policy_fixture():
    return run_policy


@pytest.fixture(name="record_episode")
def _record_episode_fixture():
    return record_episode
