"""The episode runner: the final window, the summary of an episode, and the loops over both envs."""

from __future__ import annotations

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import NSBPolicy, RandomPolicy
from usv_formation_env.episodes import (
    LAST_STEP_METRICS,
    METRICS,
    drive,
    error_means,
    final_window,
    run_batch,
    run_episode,
    summarize_episode,
)
from usv_formation_env.rollout import MissionRecorder

SEEDS = [4, 9]


def test_final_window_counts_the_last_ten_seconds_in_steps():
    assert final_window(3000, 0.1) == slice(2900, 3000)
    assert final_window(40, 0.1) == slice(0, 40), "a shorter episode: all its steps"
    assert final_window(500, 0.3) == slice(467, 500)
    assert final_window(5, 20.0) == slice(4, 5), "at least the last step"


def test_error_means_and_summary_follow_their_definitions():
    rng = np.random.default_rng(0)
    formation, barycenter = rng.uniform(0.0, 3.0, 250), rng.uniform(0.0, 2.0, 250)
    means = error_means(formation, barycenter, 0.1)
    assert means["formation_error_m"] == formation.mean()
    assert means["final_formation_error_m"] == formation[-100:].mean()
    assert means["final_barycenter_error_m"] == barycenter[-100:].mean()
    last = {
        "return": -12.5,
        "episode_min_clearance_m": 3.0,
        "clearance_violations": 2,
        "collisions": 1,
        "success": False,
        "mean_control_effort": 4.0,
        "formation_error_m": formation[-1],
        "barycenter_error_m": barycenter[-1],
    }
    summary = summarize_episode(formation, barycenter, last, 0.1)
    assert list(summary) == [*METRICS, *LAST_STEP_METRICS]
    assert summary["last_formation_error_m"] == formation[-1] != summary["final_formation_error_m"]
    assert summary["success"] == 0.0 and summary["collisions"] == 1.0
    with pytest.raises(ValueError, match="formation_error_m must hold the errors of at least one step"):
        error_means(np.zeros(0), np.zeros(0), 0.1)


def test_one_episode_per_seed_in_a_batch_scores_as_one_at_a_time():
    env = usv.parallel_env("paper2006", action_mode="velocity", max_time=12.0)
    one_by_one = [run_episode(env, NSBPolicy(env), seed) for seed in SEEDS]
    batch = usv.batched_env("paper2006", num_envs=len(SEEDS), action_mode="velocity", max_time=12.0)
    batched = run_batch(batch, lambda obs: batch.nsb_action(), SEEDS)
    for single, together in zip(one_by_one, batched):
        assert set(single) == set(together)
        for name, value in single.items():
            assert together[name] == pytest.approx(value, rel=1e-9, abs=1e-12), name
    assert one_by_one[0]["last_formation_error_m"] != one_by_one[0]["final_formation_error_m"]


def test_run_episode_calls_back_and_reseeds_the_policy():
    env = usv.parallel_env("paper2006", max_time=1.0)
    policy = RandomPolicy(env)
    seen, resets = [], []
    policy.reset = lambda seed: resets.append(seed)
    run_episode(env, policy, 7, on_reset=lambda obs: seen.append(("reset", len(obs))), on_step=lambda k, _: seen.append(k))
    assert resets == [7]
    assert seen == [("reset", env.config.n_vessels), *range(1, 11)]
    assert not env.agents


def test_drive_restarts_finished_episodes_and_stops_when_asked():
    env = usv.parallel_env("paper2006", max_time=0.5)  # 5 steps per episode
    obs, _ = env.reset(seed=0)
    seeds = []

    def note_seed(steps, output):
        seeds.append(env.episode_seed)

    obs, steps = drive(env, NSBPolicy(env), 12, obs, on_step=note_seed)
    assert steps == 12 and len(set(seeds)) == 3, "two restarts in 12 steps of 5-step episodes"
    obs, steps = drive(env, NSBPolicy(env), 50, obs, on_step=lambda k, _: k == 4)
    assert steps == 4
    batch = usv.batched_env("paper2006", num_envs=2, max_time=0.5)
    zeros = np.zeros((2, batch.n_vessels, 2), dtype=np.float32)
    _, steps = drive(batch, lambda o: zeros, 7, batch.reset(seed=[1, 2]))
    assert steps == 7 and list(batch.episode_steps) == [2, 2], "the batched env restarts its episodes itself"


def test_run_batch_rejects_a_batch_it_cannot_score():
    batch = usv.batched_env("paper2006", num_envs=3, max_time=0.5)
    with pytest.raises(ValueError, match="one seed per episode"):
        run_batch(batch, lambda o: o[..., :2], SEEDS)
    fixed = usv.batched_env("paper2006", num_envs=2, max_time=0.5, autoreset=False)
    with pytest.raises(ValueError, match="autoreset=True"):
        run_batch(fixed, lambda o: o[..., :2], SEEDS)


def test_mission_recorder_counts_the_onsets_the_env_counts():
    env = usv.parallel_env("paper2006", max_time=25.0)
    policy = RandomPolicy(env, seed=1)
    obs, _ = env.reset(seed=3)
    recorder = MissionRecorder(env.simulation, env.fleet_state, [3])
    while env.agents:
        guidance = env.nsb_guidance()
        obs, _, _, _, infos = env.step(policy(obs))
        recorder.add(guidance, env.fleet_state, env.last_step_record)
    record = recorder.finish()
    collisions = infos["usv_0"]["metrics"]["collisions"]
    assert collisions > 0, "random actions should collide here; pick another seed if the env changed"
    assert int(record.collisions.sum()) == collisions
