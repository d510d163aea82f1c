"""StaggeredStarts: each batch episode's first run ends at its own random step, every later one runs whole."""

from __future__ import annotations

import itertools

import numpy as np

import usv_formation_env as usv
from train.shaping import StaggeredStarts


def test_first_episodes_end_at_staggered_steps_then_episodes_run_whole():
    config = usv.make_config("open_water", max_time=2.0)  # 20 guidance steps
    venv = StaggeredStarts(usv.make_vec_env(config=config, num_envs=6, action_mode="velocity", seed=3), seed=7)
    n, length = venv.n_vessels, config.simulation.guidance_steps
    obs = venv.reset()
    actions = np.zeros((venv.num_envs, 2), np.float32)
    ends: list[list[int]] = [[] for _ in range(6)]
    for step in range(1, 3 * length + 1):
        obs, _, dones, infos = venv.step(actions)
        assert obs.shape == (6 * n, venv.observation_space.shape[0])
        done = dones.reshape(6, n)
        assert (done == done[:, :1]).all(), "every vessel of an episode ends with it"
        for b in np.flatnonzero(done[:, 0]):
            ends[b].append(step)
            info = infos[b * n]
            assert info["TimeLimit.truncated"] and info["terminal_observation"].shape == obs.shape[1:]
    first = [e[0] for e in ends]
    assert all(1 <= f < length for f in first) and len(set(first)) > 1, f"first episodes end at {first}"
    for e in ends:  # after the cut, whole missions
        assert all(b - a == length for a, b in itertools.pairwise(e)), ends
    assert (venv.batch.episode_steps != venv.batch.episode_steps[0]).any(), "the episodes stay spread over the phases"
