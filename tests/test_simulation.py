"""The fleet simulation: station keeping against the analytic offset, batch parity, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usv_formation_env.config import FleetConfig, GuidanceConfig
from usv_formation_env.geometry import wrap_angle
from usv_formation_env.guidance.tasks import formation_template
from usv_formation_env.metrics import formation_error
from usv_formation_env.scenarios import make_config
from usv_formation_env.simulation import FleetSimulation, FleetState

CURRENT = (-10.0, -30.0)


def _station_keeping_run(position_noise_m: float, heading_noise_deg: float, duration_s: float = 60.0):
    """8 vessels on their circle slots at the path goal, at rest, facing into w, after the transfer.

    Returns the config, and per guidance step the barycenter offset p_b - sigma_b,d (m), the
    formation error (m), the headings (rad) and the yaw rates (rad/s).
    """
    config = FleetConfig(n_vessels=8, current=CURRENT, obstacles=(), guidance=GuidanceConfig(reassign_period=0.0))
    sim = FleetSimulation(config)
    rng = np.random.default_rng(0)
    n = config.n_vessels
    into_current = float(np.arctan2(-CURRENT[1], -CURRENT[0]))
    eta = np.zeros((1, n, 3))
    eta[0, :, :2] = np.asarray(config.path.goal) + formation_template("circle", n, config.formation.size)
    eta[0, :, :2] += rng.normal(0.0, position_noise_m, (n, 2)) if position_noise_m else 0.0
    eta[0, :, 2] = into_current + np.radians(rng.normal(0.0, heading_noise_deg, n) if heading_noise_deg else 0.0)
    state = sim.reset(eta=eta)
    state = dataclasses.replace(state, time=np.array([config.path.duration + 20.0]))
    offsets, form_err, psi, r = [], [], [], []
    for _ in range(int(round(duration_s / config.simulation.guidance_dt))):
        state, _ = sim.step(state, sim.guidance(state).velocity)
        sigma_bd, _ = sim.barycenter_reference(state.time)
        offsets.append(state.positions.mean(axis=1)[0] - sigma_bd[0])
        form_err.append(formation_error(state.positions, state.offsets)[0])
        psi.append(state.eta[0, :, 2].copy())
        r.append(state.nu[0, :, 2].copy())
    return config, np.array(offsets), np.array(form_err), np.array(psi), np.array(r)


def _check_station_keeping(config, offsets, form_err, psi, r, offset_tol: float, formation_tol: float) -> None:
    w = np.asarray(config.current)
    expected = np.linalg.norm(w) / (config.controller.k_p1 * config.guidance.lambda_b)
    assert expected == pytest.approx(0.79, abs=0.005)
    last = slice(-100, None)  # the last 10 s
    offset = offsets[last].mean(axis=0)
    assert np.linalg.norm(offset) == pytest.approx(expected, rel=offset_tol), (
        f"offset {offset} m, expected {expected:.3f} m along w"
    )
    cosine = offset @ w / (np.linalg.norm(offset) * np.linalg.norm(w))
    assert cosine > 0.99, f"offset {offset} m is not along w = {w} N (cosine {cosine:.4f})"
    assert form_err[last].max() < formation_tol
    heading_error = np.degrees(np.abs(wrap_angle(psi[last] - np.arctan2(-w[1], -w[0]))))
    assert heading_error.max() < 10.0, f"headings up to {heading_error.max():.1f} deg from facing into w"
    assert np.abs(r[last]).max() < 0.05, f"yaw rates up to {np.abs(r[last]).max():.3f} rad/s: spinning at the set-point"


def test_station_keeping_offset_matches_the_analytic_value() -> None:
    """k_i1 = 0: the barycenter settles |w| / (k_p1 lambda_b) = 0.79 m downstream, formation error -> 0."""
    config, offsets, form_err, psi, r = _station_keeping_run(0.0, 0.0)
    _check_station_keeping(config, offsets, form_err, psi, r, offset_tol=0.10, formation_tol=1e-3)


def test_station_keeping_settles_from_a_perturbed_start() -> None:
    """From 2 m and 20 deg off the slots the set-point attracts: no spin (|r| < 0.05 rad/s), headings into w."""
    config, offsets, form_err, psi, r = _station_keeping_run(2.0, 20.0)
    _check_station_keeping(config, offsets, form_err, psi, r, offset_tol=0.25, formation_tol=0.5)


def _assert_states_equal(batched: FleetState, b: int, single: FleetState) -> None:
    for name in ("time", "eta", "nu", "offsets", "formation_angle", "assignment_time"):
        np.testing.assert_array_equal(getattr(batched, name)[b], getattr(single, name)[0], err_msg=name)
    for name in ("surge_integral", "yaw_integral", "course_command"):
        np.testing.assert_array_equal(getattr(batched.controller, name)[b], getattr(single.controller, name)[0], err_msg=name)


def test_batch_of_one_equals_slice_of_a_batch() -> None:
    """Same seeds: slice b of a batch of k runs bit for bit like the batch of one (np.array_equal)."""
    config = make_config("paper2006")
    seeds = [3, 11, 42, 7]
    batch = FleetSimulation(config, batch_size=len(seeds))
    singles = [FleetSimulation(config) for _ in seeds]
    state = batch.reset(seeds)
    states = [sim.reset([seed]) for sim, seed in zip(singles, seeds)]
    active_seen = False
    for _ in range(50):
        out = batch.guidance(state)
        active_seen |= bool(out.obstacle_tasks.active.any())
        state, record = batch.step(state, out.velocity)
        for b, sim in enumerate(singles):
            out_b = sim.guidance(states[b])
            np.testing.assert_array_equal(out.velocity[b], out_b.velocity[0])
            states[b], record_b = sim.step(states[b], out_b.velocity)
            np.testing.assert_array_equal(record.min_vessel_distance[b], record_b.min_vessel_distance[0])
            np.testing.assert_array_equal(record.tau_mean_square[b], record_b.tau_mean_square[0])
    for b in range(len(seeds)):
        _assert_states_equal(state, b, states[b])
    assert active_seen, "no obstacle task was active: the parity test would miss the avoidance path"


def test_same_seed_same_trajectory() -> None:
    config = make_config("paper2006")
    runs = []
    for _ in range(2):
        sim = FleetSimulation(config, batch_size=2)
        state = sim.reset(5)
        for _ in range(20):
            state, _ = sim.step(state, sim.guidance(state).velocity)
        runs.append(state)
    _assert_states_equal(runs[0], 0, runs[1])
    np.testing.assert_array_equal(runs[0].eta, runs[1].eta)
    assert not np.array_equal(runs[0].eta[0], runs[0].eta[1]), "seeds 5 and 6 gave the same episode"


def test_zero_thrust_without_current_stays_at_rest() -> None:
    config = FleetConfig(n_vessels=3, current=(0.0, 0.0))
    sim = FleetSimulation(config, batch_size=2)
    state = sim.reset(0)
    eta0 = state.eta.copy()
    for _ in range(5):
        state, _ = sim.step_thrust(state, np.zeros((2, 3, 2)))
    np.testing.assert_array_equal(state.eta, eta0)
    np.testing.assert_array_equal(state.nu, 0.0)
    np.testing.assert_allclose(state.time, 5 * config.simulation.guidance_dt)


def test_shape_errors_name_the_expected_shape() -> None:
    sim = FleetSimulation(FleetConfig(n_vessels=3), batch_size=2)
    with pytest.raises(ValueError, match=r"expected \(2, 3, 3\)"):
        sim.reset(eta=np.zeros((1, 3, 3)))
    state = sim.reset(0)
    with pytest.raises(ValueError, match=r"expected \(2, 3, 2\)"):
        sim.step(state, np.zeros((2, 3)))


def test_formation_closer_than_safe_distance_is_rejected():
    from usv_formation_env.config import ConfigError

    with pytest.raises(ConfigError, match=r"formation slots are 8\.57 m apart.*safe_distance=15"):
        FleetSimulation(make_config("paper2006", formation={"shape": "line", "size": 30.0}))
    FleetSimulation(make_config("paper2006", formation={"shape": "line", "size": 60.0}))  # 17.1 m apart: fine


def test_lead_gain_fades_for_vanishing_commands():
    from usv_formation_env.config import ControllerConfig
    from usv_formation_env.control import controller_gains, course_speed_control

    gains = controller_gains(ControllerConfig())
    # Heading north, drifting to starboard (east) at 0.05 m/s, commanded 0.1 m/s north: the
    # lead gain is 3 * 0.1 / 0.5 = 0.6, so the course command is the direction of
    # (0.1, 0) + 0.6 ((0.1, 0) - (0, 0.05)) = (0.16, -0.03), not of (0.4, -0.15) with k_v = 3.
    out = course_speed_control(gains, 0.0, 0.0, 0.05, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.01)
    assert out[4] == pytest.approx(np.arctan2(-0.03, 0.16), abs=1e-12)
    fast = course_speed_control(gains, 0.0, 0.0, 0.05, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.01)
    assert fast[4] == pytest.approx(np.arctan2(-0.15, 4.0), abs=1e-12)  # full k_v = 3 above 0.5 m/s
