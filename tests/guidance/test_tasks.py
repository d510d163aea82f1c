"""Task references: the quintic barycenter law (paper Sec. IV), formation shapes, slot assignment."""

from __future__ import annotations

import numpy as np
import pytest

from usv_formation_env.geometry import rotation_2d
from usv_formation_env.guidance.tasks import assign_slots, formation_template, quintic_path

LENGTH_M, DURATION_S = 200.0, 80.0


def _paper_path(time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    b = time.shape[0]
    start = np.zeros((b, 2))
    goal = np.broadcast_to([LENGTH_M, 0.0], (b, 2))
    return quintic_path(time, start, goal, np.full(b, DURATION_S))


def test_quintic_peak_speed_at_mid_time() -> None:
    time = np.linspace(0.0, DURATION_S, 8001)  # 0.01 s grid
    _, rate = _paper_path(time)
    speed = np.linalg.norm(rate, axis=-1)
    assert speed.max() == pytest.approx(4.6875, abs=1e-12)  # 30/16 L/T
    assert time[np.argmax(speed)] == pytest.approx(40.0, abs=1e-9)
    np.testing.assert_allclose(rate[:, 1], 0.0, atol=0)  # a straight segment along north


def test_quintic_starts_and_ends_at_rest_and_holds_the_goal() -> None:
    time = np.array([0.0, DURATION_S, DURATION_S + 1e-6, 90.0, 200.0])
    position, rate = _paper_path(time)
    np.testing.assert_allclose(position[0], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rate[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(rate[1], 0.0, atol=1e-12)
    np.testing.assert_allclose(position[1:], np.broadcast_to([LENGTH_M, 0.0], (4, 2)), atol=1e-12)
    np.testing.assert_array_equal(rate[2:], 0.0)


def test_quintic_peak_acceleration() -> None:
    # Analytic: |s''| peaks at tau = (3 -+ sqrt 3) / 6, i.e. 16.9 s and 63.1 s, at 10 L / (sqrt(3) T^2) = 0.180 m/s^2.
    dt = 0.001
    time = np.arange(0.0, DURATION_S + dt / 2, dt)
    _, rate = _paper_path(time)
    accel = np.gradient(rate[:, 0], dt)
    first, second = time < 40.0, time >= 40.0
    assert np.abs(accel).max() == pytest.approx(0.180, abs=5e-4)
    assert np.abs(accel).max() == pytest.approx(10.0 * LENGTH_M / (np.sqrt(3.0) * DURATION_S**2), rel=1e-5)
    assert time[first][np.argmax(accel[first])] == pytest.approx(16.9, abs=0.05)
    assert time[second][np.argmin(accel[second])] == pytest.approx(63.1, abs=0.05)
    assert accel[first].max() == pytest.approx(-accel[second].min(), rel=1e-6)


def test_quintic_rate_is_the_derivative_of_the_position() -> None:
    dt = 1e-3
    time = np.linspace(0.5, 79.5, 200)
    ahead, _ = _paper_path(time + dt)
    behind, _ = _paper_path(time - dt)
    _, rate = _paper_path(time)
    np.testing.assert_allclose((ahead - behind) / (2 * dt), rate, rtol=0, atol=1e-6)


def test_quintic_is_batched_per_episode() -> None:
    time = np.array([10.0, 40.0])
    start = np.array([[0.0, 0.0], [5.0, -5.0]])
    goal = np.array([[200.0, 0.0], [5.0, 95.0]])
    position, rate = quintic_path(time, start, goal, np.array([80.0, 40.0]))
    # Episode 1 ends at t = 40 s on its goal, episode 0 is on its way.
    np.testing.assert_allclose(position[1], goal[1], atol=1e-12)
    np.testing.assert_allclose(rate[1], 0.0, atol=1e-12)
    assert 0.0 < position[0, 0] < 200.0 and rate[0, 0] > 0.0


@pytest.mark.parametrize("shape", ["circle", "line", "wedge"])
@pytest.mark.parametrize("n", [2, 5, 8])
def test_formation_templates_are_zero_mean(shape: str, n: int) -> None:
    slots = formation_template(shape, n, 40.0)
    assert slots.shape == (n, 2)
    np.testing.assert_allclose(slots.mean(axis=0), 0.0, atol=1e-12)


def test_circle_of_eight_slots_are_farther_apart_than_the_safe_distance() -> None:
    slots = formation_template("circle", 8, 40.0)
    np.testing.assert_allclose(np.linalg.norm(slots, axis=-1), 40.0, rtol=1e-12)
    adjacent = np.linalg.norm(slots - np.roll(slots, 1, axis=0), axis=-1)
    np.testing.assert_allclose(adjacent, 2 * 40.0 * np.sin(np.pi / 8), rtol=1e-12)
    assert adjacent.min() == pytest.approx(30.6, abs=0.05)


def test_unknown_formation_shape_is_rejected() -> None:
    with pytest.raises(ValueError, match=r"'hexagon'.*circle, line, wedge"):
        formation_template("hexagon", 4, 10.0)


def test_slot_assignment_recovers_a_permuted_rotated_circle() -> None:
    rng = np.random.default_rng(0)
    n = 8
    template = formation_template("circle", n, 40.0)
    angle = 0.3
    perm = rng.permutation(n)
    relative = (template @ rotation_2d(angle).T)[perm] + rng.normal(0.0, 0.5, (n, 2))
    relative -= relative.mean(axis=0)
    sector = 2.0 * np.pi / n
    offsets, found, cost = assign_slots(relative, template, sector * np.arange(12) / 12, refine_rotation=True)
    np.testing.assert_allclose(offsets, (template @ rotation_2d(angle).T)[perm], atol=1.0)
    assert found == pytest.approx(angle, abs=0.05)
    assert cost == pytest.approx(float(np.sum((relative - offsets) ** 2)), rel=1e-9)
