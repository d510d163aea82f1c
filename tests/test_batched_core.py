"""Core pieces of the batched env: restarting some episodes, replacing their worlds, the reference table."""

import json

import numpy as np
import pytest

import usv_formation_env as usv
from usv_formation_env.cli import main
from usv_formation_env.config import PointObstacle
from usv_formation_env.guidance.tasks import quintic_path
from usv_formation_env.metrics import EpisodeTally
from usv_formation_env.simulation import FleetSimulation
from usv_formation_env.world import World


def test_reset_episodes_starts_them_exactly_as_reset():
    sim = FleetSimulation(usv.make_config("paper2006"), batch_size=3)
    state = sim.reset([1, 2, 3])
    for _ in range(25):  # past a slot re-assignment
        state, _ = sim.step(state, sim.guidance(state).velocity)
    restarted = sim.reset_episodes(state, [0, 2], [7, 8])
    fresh = sim.reset([7, 2, 8])
    for name in ("time", "eta", "nu", "offsets", "formation_angle", "assignment_time"):
        assert np.array_equal(getattr(restarted, name)[[0, 2]], getattr(fresh, name)[[0, 2]]), name
        assert np.array_equal(getattr(restarted, name)[1], getattr(state, name)[1]), name
    assert np.array_equal(restarted.controller.course_command[[0, 2]], fresh.controller.course_command[[0, 2]])


def test_replace_episodes_pads_the_obstacle_field():
    config = usv.make_config("paper2006")
    world = World.from_config(config, 3)
    more = World.from_config(usv.make_config("paper2006", obstacles=[*config.obstacles, PointObstacle(position=(50.0, 5.0))]))
    none = World.from_config(usv.make_config("paper2006", obstacles=[]))
    out = world.replace_episodes([1], [more]).replace_episodes([2], [none])
    assert out.obstacles.num_obstacles == 3
    assert out.obstacles.valid.tolist() == [[True, True, False], [True, True, True], [False, False, False]]
    assert np.array_equal(out.obstacles.segments[1], more.obstacles.segments[0])
    tally = EpisodeTally.empty(3, 8, 2).restart(np.array([1]), 3)
    assert tally.obstacle_contact.shape == (3, 8, 3)


@pytest.mark.parametrize("batch", [1, 2])  # one episode takes a scalar path of its own
def test_reference_table_equals_the_quintic_bit_for_bit(batch):
    sim = FleetSimulation(usv.make_config("paper2006"), batch_size=batch)
    state = sim.reset(list(range(batch)))
    times = [state.time]
    for _ in range(sim.config.simulation.guidance_steps + 3):
        state, _ = sim.step(state, np.zeros((batch, 8, 2)))
        times.append(state.time)
    world = sim.world
    for time in [*times, np.array([3.05, 0.1])[:batch], np.array([1e6, 0.0])[:batch]]:
        direct = quintic_path(time, world.path_start, world.path_goal, world.path_duration)
        table = sim.barycenter_reference(time)
        assert all(np.array_equal(a, b) for a, b in zip(direct, table))


def test_benchmark_command_quick(tmp_path, capsys):
    path = tmp_path / "bench.json"
    args = ["benchmark", "--quick", "--no-competitors", "--seconds", "0.01", "--json", str(path)]
    assert main([*args, "--set", "env.k_nearest_vessels=2"]) == 0
    report = json.loads(path.read_text())
    assert report["plan"]["overrides"] == ["env.k_nearest_vessels=2"]
    assert report["command"].endswith("--set env.k_nearest_vessels=2")
    names = {(r["name"], r["batch"], r["agents"]) for r in report["results"]}
    assert {
        ("pettingzoo", 1, 8),
        ("pettingzoo_nsb", 1, 8),
        ("batched", 64, 8),
        ("batched_nsb", 1, 8),
        ("pettingzoo", 1, 4),
    } <= names
    assert all(
        r["env_steps_per_s"] > 0 and r["vessel_steps_per_s"] == r["env_steps_per_s"] * r["agents"] for r in report["results"]
    )
    assert report["machine"]["cores"] and "pettingzoo: NSB step cost / random step cost - 1" in report["ratios"]
    assert "PettingZoo env, random" in capsys.readouterr().out


def test_restart_starts_new_episodes_where_asked_and_leaves_the_others_alone():
    env = usv.batched_env(scenario="open_water", num_envs=3, action_mode="velocity")
    env.reset(seed=[10, 11, 12])
    zeros = np.zeros((3, env.n_vessels, 2), np.float32)
    for _ in range(4):
        env.step(zeros)
    before = env.fleet_state
    observations = env.restart([1])
    assert env.episode_steps.tolist() == [4, 0, 4]
    assert env.episode_seeds[[0, 2]].tolist() == [10, 12] and env.episode_seeds[1] != 11
    after = env.fleet_state
    assert np.array_equal(after.eta[[0, 2]], before.eta[[0, 2]]) and not np.array_equal(after.eta[1], before.eta[1])
    assert np.array_equal(observations, env.observations())
    for bad in ([3], [-1], [0, 0], [[0]], [0.5]):
        with pytest.raises(ValueError, match=r"episode indices in \[0, 3\)"):
            env.restart(bad)
    env.step(zeros)  # still usable
    assert env.episode_steps.tolist() == [5, 1, 5]
