"""The fault models in the core: vessel loss, degraded actuators, degraded sensing, a varying current.

Physics and guidance without an env where possible; both backends against each other;
the survivors' NSB against NSB run on the survivors alone.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from usv_formation_env import faults
from usv_formation_env.config import FaultConfig, FleetConfig
from usv_formation_env.dynamics import rk4_step
from usv_formation_env.guidance.nsb import nsb_velocity
from usv_formation_env.metrics import EpisodeTally, formation_error
from usv_formation_env.obstacles import obstacle_field
from usv_formation_env.reward import team_reward
from usv_formation_env.rollout import run_mission
from usv_formation_env.scenarios import make_config
from usv_formation_env.simulation import FleetSimulation
from usv_formation_env.state import StepRecord


def _config(backend: str = "numpy", scenario: str = "paper2006", **fault_fields) -> FleetConfig:
    base = make_config(scenario)
    return dataclasses.replace(
        base,
        faults=FaultConfig(**fault_fields),
        simulation=dataclasses.replace(base.simulation, backend=backend),
    )


def _run_nsb(sim: FleetSimulation, seed, steps: int):
    state = sim.reset(seed)
    records = []
    for _ in range(steps):
        state, record = sim.step(state, sim.guidance(state).velocity)
        records.append(record)
    return state, records


EVERY_FAULT = {
    "loss_vessel": "random",
    "loss_time": (0.5, 2.0),
    "actuator_vessel": "random",
    "actuator_time": 0.3,
    "surge_limit_fraction": 0.4,
    "yaw_limit_fraction": 0.6,
    "position_noise": 0.5,
    "velocity_noise": 0.1,
    "neighbour_delay_steps": 2,
    "neighbour_drop_probability": 0.3,
    "current_magnitude_std": 5.0,
    "current_direction_std": 0.3,
    "current_time_constant": 5.0,
}


def test_faults_off_carry_no_fault_state() -> None:
    sim = FleetSimulation(make_config("paper2006"))
    assert not sim.faults_active
    state = sim.reset(0)
    assert state.faults is None
    assert sim.step(state, sim.guidance(state).velocity)[0].faults is None


def test_fault_draws_leave_the_initial_poses_and_the_slots_alone() -> None:
    plain = FleetSimulation(_config(), batch_size=2).reset([4, 5])
    faulty = FleetSimulation(_config(**EVERY_FAULT), batch_size=2).reset([4, 5])
    assert np.array_equal(plain.eta, faulty.eta)
    assert np.array_equal(plain.offsets, faulty.offsets)


def test_random_faults_come_from_the_episode_seed() -> None:
    config = _config(loss_vessel="random", loss_time=(10.0, 50.0), actuator_vessel="random", actuator_time=(0.0, 9.0))
    sim = FleetSimulation(config, batch_size=3)
    first, again, other = sim.reset([1, 2, 3]).faults, sim.reset([1, 2, 3]).faults, sim.reset([7, 8, 9]).faults
    for name in ("loss_vessel", "loss_time", "actuator_vessel", "actuator_time"):
        assert np.array_equal(getattr(first, name), getattr(again, name))
    assert not np.array_equal(first.loss_time, other.loss_time)
    assert np.all((first.loss_time >= 10.0) & (first.loss_time <= 50.0))
    assert np.all((first.actuator_vessel >= 0) & (first.actuator_vessel < config.n_vessels))


def test_a_fault_with_probability_zero_never_strikes_and_one_always_does() -> None:
    never = FleetSimulation(_config(loss_vessel=1, loss_probability=0.0), batch_size=4).reset(0)
    assert never.faults is None  # a loss that cannot strike is no fault model at all
    sometimes = FleetSimulation(_config(loss_vessel=1, loss_probability=0.5, position_noise=0.1), batch_size=40).reset(0)
    struck = sometimes.faults.loss_vessel == 1
    assert 0 < struck.sum() < 40
    assert np.all(np.isinf(sometimes.faults.loss_time[~struck]))


def test_a_lost_vessel_gets_no_thrust_drifts_with_the_current_and_leaves_the_formation() -> None:
    config = _config(loss_vessel=2, loss_time=0.0)  # lost at rest: only the current moves it
    sim = FleetSimulation(config)
    state, records = _run_nsb(sim, 0, 60)
    alive = state.faults.alive[0]
    assert alive.sum() == config.n_vessels - 1 and not alive[2]
    assert np.all(records[-1].tau_mean_square[0, 2] == 0.0)
    assert np.all(records[-1].tau_mean_square[0, alive] > 0.0)
    # Unopposed, the current alone moves the hull: its motion is the unforced drift of eqs. (7)-(8).
    model, sim_config = sim.model, config.simulation
    eta, nu = sim.reset(0).eta[:, 2:3], np.zeros((1, 1, 3))
    for _ in range(60 * sim_config.control_steps_per_guidance * sim_config.physics_steps_per_control):
        eta, nu = rk4_step(model, eta, nu, np.zeros((1, 1, 2)), sim.world.current, sim_config.dt)
    assert np.allclose(state.eta[0, 2], eta[0, 0], rtol=0, atol=1e-9)
    assert np.allclose(state.nu[0, 2], nu[0, 0], rtol=0, atol=1e-9)
    assert np.hypot(*state.nu[0, 2, :2]) > 1.0
    # The survivors hold the slots of a circle of n - 1 vessels, zero mean over them; the lost vessel none.
    offsets = state.offsets[0]
    assert np.all(offsets[2] == 0.0)
    assert np.allclose(offsets[alive].mean(axis=0), 0.0, atol=1e-9)
    assert np.allclose(np.linalg.norm(offsets[alive], axis=1), config.formation.size)
    angles = np.sort(np.arctan2(offsets[alive, 1], offsets[alive, 0]))
    assert np.allclose(np.diff(angles), 2.0 * np.pi / (config.n_vessels - 1))


def test_survivors_nsb_is_nsb_of_the_survivors_alone() -> None:
    """Eq. (6) through fleet_frame on all n hulls = eq. (6) on the n - 1 survivors, for a lost hull far away."""
    config = _config(loss_vessel=0, loss_time=0.0)
    sim = FleetSimulation(config)
    state = sim.reset(3)
    eta = state.eta.copy()
    eta[0, 0, :2] = (-300.0, 400.0)  # the lost hull out of everybody's safe distance
    state = dataclasses.replace(state, eta=eta)
    state = sim.assign_slots(state, np.array([True]), full_search=True)
    sigma_bd, sigma_dot_bd = sim.barycenter_reference(state.time + 20.0)
    out = sim.guidance(state, (sigma_bd, sigma_dot_bd))
    alive = state.faults.alive[0]
    alone = nsb_velocity(
        config.guidance, state.positions[:, alive], state.offsets[:, alive], sigma_bd, sigma_dot_bd, sim.world.obstacles
    )
    assert np.allclose(out.velocity[:, alive], alone.velocity, rtol=0, atol=1e-9)
    assert np.all(out.velocity[:, ~alive] == 0.0)


def test_survivors_avoid_the_lost_hull() -> None:
    config = _config(loss_vessel=0, loss_time=0.0)
    sim = FleetSimulation(config)
    state = sim.reset(3)
    eta = state.eta.copy()
    eta[0, 0, :2] = eta[0, 1, :2] + (5.0, 0.0)  # the lost hull 5 m from vessel 1
    out = sim.guidance(dataclasses.replace(state, eta=eta))
    tasks = out.obstacle_tasks
    first = tasks.active[0, 1] & tasks.is_vessel[0, 1]
    assert first.any(), "vessel 1 has no avoidance task against the lost hull"
    assert np.allclose(tasks.point[0, 1][first][0], eta[0, 0, :2])


def test_degraded_actuators_hold_their_limits() -> None:
    config = _config(scenario="funnel", actuator_vessel=3, actuator_time=0.5, surge_limit_fraction=0.2, yaw_limit_fraction=0.1)
    sim = FleetSimulation(config)
    _, records = _run_nsb(sim, 1, 30)
    limit = np.array([0.2 * config.controller.max_surge_force, 0.1 * config.controller.max_yaw_moment])
    before, after = records[2].tau_mean_square[0, 3], records[-1].tau_mean_square[0, 3]
    assert np.any(before > limit**2), "the test needs a vessel that uses more than the degraded limit"
    assert np.all(after <= limit**2 * (1 + 1e-12))


def test_unlimited_actuators_degrade_to_fractions_of_the_thrust_action_scale() -> None:
    config = _config(actuator_vessel=0, actuator_time=0.0, surge_limit_fraction=0.5)
    limits = faults.actuator_limits(config, np.array([[True, True, False]]), np.array([[True, False, False]]))
    assert np.array_equal(limits[0, 0], [0.5 * config.env.thrust_surge_limit, config.env.thrust_yaw_limit])
    assert np.all(np.isinf(limits[0, 1])) and np.all(limits[0, 2] == 0.0)


def test_delayed_neighbour_information_is_k_steps_old_and_the_own_is_fresh() -> None:
    k = 3
    sim = FleetSimulation(_config(neighbour_delay_steps=k))
    state = sim.reset(2)
    truth = []
    for _ in range(8):
        truth.append(np.concatenate([state.eta, state.nu], axis=-1)[0])
        state, _ = sim.step(state, sim.guidance(state).velocity)
    truth.append(np.concatenate([state.eta, state.nu], axis=-1)[0])
    picture = state.faults.picture[0]  # (observer, observed, 6)
    n = picture.shape[0]
    for i in range(n):
        assert np.array_equal(picture[i, i], truth[-1][i])
        others = [j for j in range(n) if j != i]
        assert np.array_equal(picture[i, others], truth[-1 - k][others])


def test_dropped_updates_hold_the_last_value() -> None:
    sim = FleetSimulation(_config(neighbour_drop_probability=0.5))
    state = sim.reset(5)
    before = state.faults.picture.copy()
    state, _ = sim.step(state, sim.guidance(state).velocity)
    truth = np.concatenate([state.eta, state.nu], axis=-1)[0]
    after = state.faults.picture[0]
    held = np.all(after == before[0], axis=-1)
    fresh = np.all(after == truth[None], axis=-1)
    n = after.shape[0]
    off_diagonal = ~np.eye(n, dtype=bool)
    assert np.all(held | fresh)
    assert 0 < held[off_diagonal].sum() < off_diagonal.sum()
    assert np.all(fresh[np.eye(n, dtype=bool)])


def test_a_fault_state_shares_its_generators_and_a_deep_copy_replays_its_step() -> None:
    # FaultState's documented semantics: the arrays are a snapshot, the random streams are not.
    sim = FleetSimulation(_config(position_noise=0.5, current_magnitude_std=2.0))
    state = sim.reset(4)
    command = sim.guidance(state).velocity
    replay = copy.deepcopy(state)
    stepped, _ = sim.step(state, command)
    assert all(a is b for a, b in zip(stepped.faults.rngs, state.faults.rngs))
    again, _ = sim.step(state, command)  # the same state, its generators advanced: fresh noise
    assert not np.array_equal(again.faults.picture, stepped.faults.picture)
    replayed, _ = sim.step(replay, command)
    assert np.array_equal(replayed.faults.picture, stepped.faults.picture)
    assert np.array_equal(replayed.faults.current_deviation, stepped.faults.current_deviation)


def test_sensing_noise_has_the_configured_spread_on_positions_and_velocities_only() -> None:
    sim = FleetSimulation(_config(position_noise=0.7, velocity_noise=0.2), batch_size=50)
    state = sim.reset(0)
    truth = np.concatenate([state.eta, state.nu], axis=-1)
    error = state.faults.picture - truth[:, None, :, :]
    assert np.std(error[..., :2]) == pytest.approx(0.7, rel=0.05)
    assert np.std(error[..., 3:5]) == pytest.approx(0.2, rel=0.05)
    assert np.all(error[..., 2] == 0.0) and np.all(error[..., 5] == 0.0)


def test_nsb_and_the_observations_read_the_degraded_picture() -> None:
    exact = FleetSimulation(_config())
    noisy = FleetSimulation(_config(position_noise=2.0))
    state_exact, state_noisy = exact.reset(1), noisy.reset(1)
    assert np.array_equal(state_exact.eta, state_noisy.eta)
    assert not np.allclose(exact.guidance(state_exact).velocity, noisy.guidance(state_noisy).velocity)
    # Without noise, delay or drops the per-vessel pictures give exactly the fleet's NSB.
    clean = FleetSimulation(_config(neighbour_delay_steps=1))
    state_clean = clean.reset(1)
    assert np.allclose(clean.guidance(state_clean).velocity, exact.guidance(state_exact).velocity, rtol=0, atol=1e-12)


def test_gauss_markov_current_is_stationary_with_the_configured_spread() -> None:
    spec = FaultConfig(current_magnitude_std=4.0, current_direction_std=0.25, current_time_constant=2.0)
    rngs = [np.random.default_rng(s) for s in range(400)]
    deviation = np.zeros((400, 2))
    dt = 0.1
    for _ in range(200):  # 10 time constants
        deviation = faults._gauss_markov(spec, deviation, rngs, dt)
    assert np.std(deviation[:, 0]) == pytest.approx(4.0, rel=0.1)
    assert np.std(deviation[:, 1]) == pytest.approx(0.25, rel=0.1)
    # One step keeps exp(-dt / T) of the deviation on average (the first-order process).
    following = faults._gauss_markov(spec, deviation, rngs, dt)
    slope = np.sum(following * deviation, axis=0) / np.sum(deviation * deviation, axis=0)
    assert np.allclose(slope, np.exp(-dt / 2.0), atol=0.02)


def test_the_varying_current_pushes_the_fleet() -> None:
    config = _config(current_magnitude_std=10.0, current_direction_std=0.5, current_time_constant=1.0)
    sim = FleetSimulation(config)
    state, _ = _run_nsb(sim, 0, 20)
    current = sim.current(state)
    assert not np.allclose(current, sim.world.current)
    magnitude = np.hypot(*sim.world.current[0]) + state.faults.current_deviation[0, 0]
    assert np.hypot(*current[0]) == pytest.approx(max(magnitude, 0.0))
    plain, _ = _run_nsb(FleetSimulation(_config()), 0, 20)
    assert not np.allclose(plain.eta, state.eta)


def test_numpy_and_numba_agree_under_every_fault() -> None:
    pytest.importorskip("numba")
    states = []
    for backend in ("numpy", "numba"):
        sim = FleetSimulation(_config(backend, scenario="funnel", **EVERY_FAULT), batch_size=2)
        state, records = _run_nsb(sim, [6, 7], 40)
        reward = team_reward(sim.config, state, records[-1], sim.barycenter_reference(state.time)[0])
        states.append((state, reward.reward))
    (a, reward_a), (b, reward_b) = states
    assert np.array_equal(a.faults.alive, b.faults.alive) and not a.faults.alive.all()
    assert np.allclose(a.eta, b.eta, rtol=0, atol=1e-6)
    assert np.allclose(reward_a, reward_b, rtol=1e-9)


def test_batch_of_one_replays_an_episode_of_a_batch_under_faults() -> None:
    config = _config(**EVERY_FAULT)
    batch, _ = _run_nsb(FleetSimulation(config, batch_size=3), [11, 12, 13], 25)
    single, _ = _run_nsb(FleetSimulation(config), [12], 25)
    assert np.array_equal(batch.eta[1], single.eta[0])
    assert np.array_equal(batch.faults.picture[1], single.faults.picture[0])


def test_restarted_episodes_draw_fresh_faults_and_others_keep_theirs() -> None:
    config = _config(loss_vessel="random", loss_time=(0.0, 0.0), position_noise=0.3)
    sim = FleetSimulation(config, batch_size=2)
    state, _ = _run_nsb(sim, [1, 2], 3)
    restarted = sim.reset_episodes(state, [1], [2])
    fresh = FleetSimulation(config).reset([2])
    assert np.array_equal(restarted.faults.alive[1], fresh.faults.alive[0])
    assert np.array_equal(restarted.faults.picture[1], fresh.faults.picture[0])
    assert np.array_equal(restarted.faults.picture[0], state.faults.picture[0])
    assert restarted.faults.rngs[0] is state.faults.rngs[0]


def test_the_team_reward_scores_the_survivors() -> None:
    config = _config(loss_vessel=0, loss_time=0.0)
    sim = FleetSimulation(config)
    state = sim.reset(3)
    n = config.n_vessels
    alive = state.faults.alive
    hull = config.vessel.hull_radius
    min_ves = np.full((1, n, n), 50.0)
    np.fill_diagonal(min_ves[0], np.inf)
    min_ves[0, 0, 1] = min_ves[0, 1, 0] = 0.5 * hull  # a survivor touching the lost hull: a contact
    min_obs = np.full((1, n, 2), 40.0)
    min_obs[0, 0, 0] = 0.0  # the lost hull on a wall: no contact, no clearance shortfall
    record = StepRecord(tau_mean_square=np.ones((1, n, 2)), min_vessel_distance=min_ves, min_obstacle_distance=min_obs)
    sigma_bd = sim.barycenter_reference(state.time)[0]
    out = team_reward(config, state, record, sigma_bd)
    assert out.contacts[0] == 1
    assert np.isinf(out.clearance_m[0, 0]) and out.clearance_m[0, 1] == 0.5 * hull
    survivors = state.positions[:, alive[0]]
    assert out.formation_error_m[0] == pytest.approx(formation_error(survivors, state.offsets[:, alive[0]])[0])
    assert out.barycenter_error_m[0] == pytest.approx(np.hypot(*(sigma_bd[0] - survivors[0].mean(axis=0))))
    shortfall = (15.0 - 0.5 * hull) / 15.0 / (n - 1)
    assert out.clearance_violation[0] == pytest.approx(shortfall)
    pytest.importorskip("numba")
    compiled_sim = FleetSimulation(_config("numba", loss_vessel=0, loss_time=0.0))
    compiled, _ = compiled_sim.backend.score(state, record, sigma_bd, EpisodeTally.empty(1, n, 2))
    for name in ("reward", "formation_error_m", "barycenter_error_m", "clearance_violation", "contacts"):
        assert np.allclose(getattr(compiled, name), getattr(out, name), rtol=1e-12), name
    assert np.array_equal(compiled.clearance_m, out.clearance_m)


def test_fleet_frame_gives_survivor_errors_and_zero_mean_offsets() -> None:
    rng = np.random.default_rng(0)
    positions = rng.normal(size=(4, 6, 2)) * 30.0
    alive = np.ones((4, 6), dtype=bool)
    alive[:, 2] = False
    alive[3, 4] = False
    offsets = rng.normal(size=(4, 6, 2)) * 10.0
    offsets[~alive] = 0.0
    for b in range(4):
        offsets[b, alive[b]] -= offsets[b, alive[b]].mean(axis=0)
    sigma_bd = rng.normal(size=(4, 2))
    effective, sigma = faults.fleet_frame(positions, offsets, alive, sigma_bd)
    every = positions.mean(axis=1, keepdims=True)
    assert np.allclose(effective.sum(axis=1), 0.0, atol=1e-9)
    error = effective - (positions - every)
    for b in range(4):
        survivors = positions[b, alive[b]]
        assert np.allclose(error[b, alive[b]], offsets[b, alive[b]] - (survivors - survivors.mean(axis=0)))
        assert np.allclose(error[b, ~alive[b]], 0.0, atol=1e-12)
        assert np.allclose(sigma[b] - every[b, 0], sigma_bd[b] - survivors.mean(axis=0))


def test_an_obstacle_field_repeats_per_observer() -> None:
    field = obstacle_field(make_config("paper2006").obstacles, 2)
    repeated = faults._repeat_field(field, 3)
    assert repeated.segments.shape[0] == 6 and np.array_equal(repeated.segments[3], field.segments[1])


@pytest.mark.slow
def test_paper2006_vessel_loss_passes_the_acceptance_on_20_seeds() -> None:
    """NSB, 20 seeds: no collision (the drifting hull included), the 7 survivors re-form, hold station, no spin."""
    from usv_formation_env.acceptance import check_mission

    results = check_mission(run_mission(make_config("paper2006_vessel_loss"), list(range(20))))
    failed = {r["seed"]: [k for k, ok in r["checks"].items() if not ok] for r in results if not r["passed"]}
    assert not failed, f"acceptance failed: {failed}"
    assert {r["survivors"] for r in results} == {7}
    assert all(r["final_formation_error_m"] < 0.5 for r in results)
