"""Vessel dynamics (paper eqs. 7-8) and the fixed-step RK4 integrator, without any guidance."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from usv_formation_env.config import VesselConfig
from usv_formation_env.dynamics import VesselModel, rk4_step, state_derivative

VESSEL = VesselConfig()
M = np.asarray(VESSEL.mass_matrix)
N = np.asarray(VESSEL.damping_matrix)
MODEL = VesselModel.from_config(VESSEL)


def integrate(eta, nu, tau, current, dt: float, duration: float, every: int | None = None):
    """RK4 from (eta, nu) for ``duration`` s; optionally record nu every ``every`` steps."""
    steps = int(round(duration / dt))
    samples = []
    for k in range(steps):
        eta, nu = rk4_step(MODEL, eta, nu, tau, current, dt)
        if every is not None and (k + 1) % every == 0:
            samples.append(nu.copy())
    return eta, nu, samples


def test_model_matrices_solve_eq_8() -> None:
    np.testing.assert_allclose(MODEL.m_inv @ M, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(MODEL.a_matrix, np.linalg.solve(M, N), atol=1e-14)
    np.testing.assert_allclose(MODEL.b_tau, np.linalg.inv(M)[:, [0, 2]], atol=1e-14)


def test_derivative_matches_eq_8_written_out() -> None:
    rng = np.random.default_rng(0)
    eta, nu = rng.normal(size=(2, 3, 3)), rng.normal(size=(2, 3, 3))
    tau, current = rng.normal(size=(2, 3, 2)), rng.normal(size=(2, 2))
    eta_dot, nu_dot = state_derivative(MODEL, eta, nu, tau, current)
    for b in range(2):
        for i in range(3):
            psi = eta[b, i, 2]
            rot = np.array([[np.cos(psi), -np.sin(psi), 0.0], [np.sin(psi), np.cos(psi), 0.0], [0.0, 0.0, 1.0]])
            force = np.array([tau[b, i, 0], 0.0, tau[b, i, 1]]) + rot.T @ np.array([*current[b], 0.0])
            np.testing.assert_allclose(eta_dot[b, i], rot @ nu[b, i], atol=1e-13)
            np.testing.assert_allclose(nu_dot[b, i], np.linalg.solve(M, force - N @ nu[b, i]), atol=1e-13)


def test_unforced_velocity_decays_as_the_damping_predicts() -> None:
    """tau = 0, w = 0: M nu_dot = -N nu, so nu(t) = expm(-M^-1 N t) nu0 whatever the heading."""
    rng = np.random.default_rng(1)
    eta0 = np.zeros((2, 3, 3))
    eta0[..., 2] = rng.uniform(-np.pi, np.pi, (2, 3))
    nu0 = rng.normal(0.0, [2.0, 0.5, 0.5], (2, 3, 3))
    dt, duration = 0.01, 10.0
    _, _, samples = integrate(eta0, nu0, np.zeros((2, 3, 2)), np.zeros((2, 2)), dt, duration, every=100)
    a_matrix = np.linalg.solve(M, N)
    for k, nu in enumerate(samples, start=1):
        expected = nu0 @ expm(-a_matrix * k).T  # t = k seconds
        np.testing.assert_allclose(nu, expected, rtol=1e-10, atol=1e-12, err_msg=f"t = {k} s")
    # Surge is decoupled: u(t) = u0 exp(-n11 t / m11).
    np.testing.assert_allclose(samples[-1][..., 0], nu0[..., 0] * np.exp(-N[0, 0] / M[0, 0] * duration), rtol=1e-10)
    speed = [np.linalg.norm(s[..., :2], axis=-1) for s in samples]
    assert np.all(np.diff(speed, axis=0) < 0.0)


def _turning_run(dt: float) -> np.ndarray:
    eta = np.array([[[0.0, 0.0, 0.3], [5.0, -3.0, -2.0]]])
    nu = np.array([[[1.0, 0.2, 0.3], [0.5, -0.1, -0.2]]])
    tau = np.array([[[20.0, 0.8], [12.0, -0.5]]])
    current = np.array([[-10.0, -30.0]])
    eta, nu, _ = integrate(eta, nu, tau, current, dt, 10.0)
    return np.concatenate([eta, nu], axis=-1)


def test_rk4_is_fourth_order_on_a_turning_trajectory() -> None:
    reference = _turning_run(0.0025)
    steps = [0.1, 0.05, 0.025]
    errors = [np.abs(_turning_run(h) - reference).max() for h in steps]
    ratios = [errors[k] / errors[k + 1] for k in range(len(errors) - 1)]
    assert errors[-1] > 1e-9, "errors too close to the reference's own error to measure an order"
    for ratio in ratios:
        assert 12.0 < ratio < 20.0, f"error ratios {ratios} (errors {errors}) are not ~16"
    # The trajectory is genuinely nonlinear: the heading turns by more than a radian.
    assert np.abs(reference[0, :, 2] - np.array([0.3, -2.0])).min() > 1.0


def test_steady_surge_speed_is_tau1_over_n11() -> None:
    tau1 = 10.0
    steady = tau1 / N[0, 0]
    tau = np.array([[[tau1, 0.0]]])
    # From rest: u(t) = tau1/n11 (1 - exp(-n11 t / m11)); sway and yaw stay zero.
    eta, nu, samples = integrate(np.zeros((1, 1, 3)), np.zeros((1, 1, 3)), tau, np.zeros((1, 2)), 0.05, 150.0, every=20)
    times = np.arange(1, len(samples) + 1) * 1.0
    u = np.array([s[0, 0, 0] for s in samples])
    np.testing.assert_allclose(u, steady * (1.0 - np.exp(-N[0, 0] / M[0, 0] * times)), rtol=1e-9, atol=1e-12)
    assert nu[0, 0, 0] == pytest.approx(steady, rel=1e-4)
    np.testing.assert_array_equal(nu[0, 0, 1:], 0.0)
    np.testing.assert_array_equal(eta[0, 0, 1:], 0.0)
    # Started at the steady speed, it stays there.
    _, nu_s, _ = integrate(np.zeros((1, 1, 3)), np.array([[[steady, 0.0, 0.0]]]), tau, np.zeros((1, 2)), 0.01, 5.0)
    np.testing.assert_allclose(nu_s[0, 0], [steady, 0.0, 0.0], rtol=1e-13, atol=1e-15)


def test_constant_thrust_at_steady_velocity_turns_on_a_circle() -> None:
    """With w = 0 and nu = N^-1 [tau1, 0, tau3] the vessel keeps nu and runs a circle of radius U / |r|."""
    tau1, tau3 = 10.0, 0.2
    nu_ss = np.linalg.solve(N, [tau1, 0.0, tau3])
    speed, rate = np.hypot(nu_ss[0], nu_ss[1]), nu_ss[2]
    eta = np.array([[[0.0, 0.0, 0.0]]])
    nu = nu_ss[None, None].copy()
    # Centre of the circle: U / r to starboard of the course (r > 0 turns from north towards east).
    course = np.arctan2(nu_ss[1], nu_ss[0])
    centre = np.array([-np.sin(course), np.cos(course)]) * speed / rate
    radii = []
    for _ in range(20):
        eta, nu, _ = integrate(eta, nu, np.array([[[tau1, tau3]]]), np.zeros((1, 2)), 0.01, 1.0)
        radii.append(np.linalg.norm(eta[0, 0, :2] - centre))
    np.testing.assert_allclose(nu[0, 0], nu_ss, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(radii, speed / rate, rtol=1e-9)
    assert eta[0, 0, 2] == pytest.approx(rate * 20.0, rel=1e-12)


def test_every_episode_and_vessel_evolves_independently() -> None:
    rng = np.random.default_rng(2)
    eta, nu = rng.normal(size=(3, 4, 3)), rng.normal(size=(3, 4, 3))
    tau, current = rng.normal(size=(3, 4, 2)), rng.normal(size=(3, 2))
    eta1, nu1 = rk4_step(MODEL, eta, nu, tau, current, 0.01)
    for b in range(3):
        for i in range(4):
            e, v = rk4_step(
                MODEL, eta[b : b + 1, i : i + 1], nu[b : b + 1, i : i + 1], tau[b : b + 1, i : i + 1], current[b : b + 1], 0.01
            )
            np.testing.assert_allclose(eta1[b, i], e[0, 0], rtol=0, atol=1e-15)
            np.testing.assert_allclose(nu1[b, i], v[0, 0], rtol=0, atol=1e-15)
