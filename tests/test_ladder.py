"""The ladder of learning scenarios: speed- and thrust-limited, their action units, and NSB on them.

The acceptance on 20 seeds (open_water, transit, funnel) and NSB's dead end are slow
tests; the default suite checks the configs, the limits over a stretch of mission and
the procedural worlds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import usv_formation_env as usv
from usv_formation_env import scenarios
from usv_formation_env.acceptance import check_mission
from usv_formation_env.procedural import episode_config
from usv_formation_env.rollout import run_mission
from usv_formation_env.scenarios import (
    DEAD_END_WALL,
    LADDER,
    LADDER_MAX_SPEED,
    LADDER_MAX_SURGE_FORCE,
    LADDER_MAX_YAW_MOMENT,
    LADDER_SCENARIOS,
)
from usv_formation_env.world import World, sample_worlds

PAPER_PEAK_SPEED = 200.0 * 30.0 / 16.0 / 80.0  # m/s: L * max s'(tau) / T of the quintic, 4.6875


def test_every_ladder_scenario_is_registered_limited_and_sized_to_the_limit():
    assert LADDER == ("open_water", "transit", "funnel", "dead_end")
    for name in LADDER_SCENARIOS:
        assert name in usv.SCENARIOS
        config = usv.make_config(name)
        assert config.guidance.max_speed == LADDER_MAX_SPEED
        assert config.controller.max_surge_force == LADDER_MAX_SURGE_FORCE
        assert config.controller.max_yaw_moment == LADDER_MAX_YAW_MOMENT
        assert config.env.velocity_scale == LADDER_MAX_SPEED
        assert config.env.residual_scale == 0.25 * LADDER_MAX_SPEED
        assert (config.env.thrust_surge_limit, config.env.thrust_yaw_limit) == (LADDER_MAX_SURGE_FORCE, LADDER_MAX_YAW_MOMENT)
        assert config.simulation.duration <= 120.0
    assert LADDER_MAX_SPEED >= 1.2 * PAPER_PEAK_SPEED
    assert usv.make_config("open_water").simulation.duration == 100.0


def test_the_surge_limit_holds_the_speed_limit_into_the_strongest_current_with_a_margin():
    config = usv.make_config("random_current_limited")
    drag = config.vessel.damping_matrix[0][0] * LADDER_MAX_SPEED  # N, linear surge damping at the limit
    strongest = config.world_sampler.magnitude[1]
    assert LADDER_MAX_SURGE_FORCE >= 1.9 * (drag + strongest)


def test_the_fixed_rungs_are_the_worlds_they_describe():
    paper = usv.make_config("paper2006")
    assert usv.make_config("open_water").obstacles == ()
    assert usv.make_config("open_water").path.start == usv.make_config("open_water").path.goal
    assert usv.make_config("transit").obstacles == () and usv.make_config("transit").path == paper.path
    assert usv.make_config("funnel").obstacles == paper.obstacles
    wall = usv.make_config("dead_end").obstacles
    assert wall == (DEAD_END_WALL,)
    assert wall[0].start[0] == wall[0].end[0]  # square to the path, which runs north
    for name in LADDER:
        assert usv.make_config(name).current == paper.current


@pytest.mark.parametrize("name", ["random_obstacles", "narrow_channel", "random_current"])
def test_limited_procedural_scenarios_draw_the_worlds_of_their_base_per_seed(name):
    limited = usv.make_config(f"{name}_limited")
    base = usv.make_config(name)
    assert type(limited.world_sampler) is type(base.world_sampler)
    worlds = []
    for seed in (0, 1, 2):
        a = episode_config(limited.world_sampler, limited, seed)
        b = episode_config(base.world_sampler, base, seed)
        assert (a.obstacles, a.current) == (b.obstacles, b.current)
        worlds.append((a.obstacles, a.current))
    assert worlds[0] != worlds[1] != worlds[2]


@pytest.mark.parametrize("name", ["funnel", "dead_end", "narrow_channel_limited"])
def test_nsb_commands_and_forces_stay_within_the_limits(backend_config, name):
    config = usv.make_config(name, config=backend_config)
    seeds = [0, 1, 2, 3]
    world = None
    if config.world_sampler is not None:
        world = World.stack(sample_worlds(config.world_sampler, config, seeds))
    sim = usv.FleetSimulation(dataclasses.replace(config, world_sampler=None), world=world, batch_size=len(seeds))
    state = sim.reset(seeds)
    fastest = 0.0
    strongest = np.zeros(2)
    for _ in range(400):  # 40 s: forming up and into the obstacles
        command = sim.guidance(state).velocity
        fastest = max(fastest, float(np.linalg.norm(command, axis=-1).max()))
        state, record = sim.step(state, command)
        strongest = np.maximum(strongest, np.sqrt(record.tau_mean_square).max(axis=(0, 1)))
    assert LADDER_MAX_SPEED * 0.99 < fastest <= LADDER_MAX_SPEED * (1.0 + 1e-12)
    assert strongest[0] <= LADDER_MAX_SURGE_FORCE * (1.0 + 1e-12)
    assert strongest[1] <= LADDER_MAX_YAW_MOMENT * (1.0 + 1e-12)


def _acceptance(name: str, seeds: list[int]) -> dict[int, list[str]]:
    record = run_mission(usv.make_config(name, config={"simulation": {"backend": "numba"}}), seed=seeds)
    results = check_mission(record)
    return {r["seed"]: [k for k, ok in r["checks"].items() if not ok] for r in results if not r["passed"]}


def test_nsb_passes_the_acceptance_on_the_funnel():
    pytest.importorskip("numba")
    assert not _acceptance("funnel", [5, 6])


@pytest.mark.slow
@pytest.mark.parametrize("name", ["open_water", "transit", "funnel"])
def test_nsb_passes_the_acceptance_on_twenty_seeds(name):
    pytest.importorskip("numba")
    failures = _acceptance(name, list(range(20)))
    assert not failures, f"{name}: acceptance failed on seeds {failures}"


@pytest.mark.slow
def test_nsb_parks_a_vessel_at_the_dead_end():
    """NSB's local minimum: a starboard vessel stops at the safe distance before the wall, the formation stays open."""
    pytest.importorskip("numba")
    config = usv.make_config("dead_end", config={"simulation": {"backend": "numba"}})
    seeds = list(range(10))
    record = run_mission(config, seed=seeds)
    results = check_mission(record)
    wall = config.obstacles[0]
    final = record.eta[-1, :, :, :2]
    for b, result in enumerate(results):
        behind = (final[b, :, 1] > wall.start[1]) & (final[b, :, 1] < wall.end[1]) & (final[b, :, 0] < wall.start[0])
        parked = np.abs(wall.start[0] - final[b, behind, 0])
        assert behind.any() and np.all(np.abs(parked - config.guidance.safe_distance) < 1.5), (b, parked)
        assert result["final_formation_error_m"] > 10.0 and not result["checks"]["formation_reformed"]
        assert result["collisions"] == 0
    assert scenarios.LADDER_DURATION == config.simulation.duration
