"""The generic NSB oracle on its own: Jacobian identities of the paper and the composition rules."""

from __future__ import annotations

import numpy as np
import pytest

from usv_formation_env.config import GuidanceConfig
from usv_formation_env.guidance.generic import (
    EpisodeScene,
    Task,
    barycenter_jacobian,
    barycenter_task,
    compose,
    episode_obstacle_tasks,
    formation_jacobian,
    formation_task,
    generic_compose,
    nsb_task_stack,
    null_projector,
    obstacle_level_tasks,
)
from usv_formation_env.guidance.nsb import ObstacleTasks

FLEET_SIZES = [2, 3, 5, 8, 13]


@pytest.mark.parametrize("n", FLEET_SIZES)
def test_barycenter_pseudo_inverse_is_ones_kron_identity(n: int) -> None:
    jac_b = barycenter_jacobian(n)
    assert jac_b.shape == (2, 2 * n)
    np.testing.assert_allclose(np.linalg.pinv(jac_b), np.kron(np.ones((n, 1)), np.eye(2)), rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", FLEET_SIZES)
def test_formation_jacobian_is_an_orthogonal_projector(n: int) -> None:
    jac_f = formation_jacobian(n)
    assert jac_f.shape == (2 * n, 2 * n)
    np.testing.assert_allclose(jac_f, jac_f.T, rtol=0, atol=0)
    np.testing.assert_allclose(jac_f @ jac_f, jac_f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.pinv(jac_f), jac_f, rtol=0, atol=1e-12)  # J_f^+ = J_f
    assert np.linalg.matrix_rank(jac_f) == 2 * n - 2  # singular: never invert


@pytest.mark.parametrize("n", FLEET_SIZES)
def test_barycenter_null_space_is_the_formation_range(n: int) -> None:
    jac_b, jac_f = barycenter_jacobian(n), formation_jacobian(n)
    np.testing.assert_allclose(np.eye(2 * n) - np.linalg.pinv(jac_b) @ jac_b, jac_f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(null_projector(jac_b), jac_f, rtol=0, atol=1e-12)
    np.testing.assert_allclose(jac_b @ jac_f, 0.0, rtol=0, atol=1e-15)  # barycenter and formation never conflict


def test_obstacle_level_jacobian_rows_and_null_projector() -> None:
    rng = np.random.default_rng(0)
    n, levels = 4, 2
    angles = rng.uniform(-np.pi, np.pi, (n, levels))
    r_hat = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    active = np.array([[True, True], [False, False], [True, False], [True, True]])
    tasks = ObstacleTasks(
        active=active,
        distance=np.where(active, rng.uniform(1.0, 14.0, (n, levels)), np.inf),
        r_hat=r_hat,
        point=np.zeros((n, levels, 2)),
        is_vessel=np.zeros((n, levels), dtype=bool),
        source=np.zeros((n, levels), dtype=int),
        dropped=np.zeros(n, dtype=int),
    )
    config = GuidanceConfig(lambda_o=0.7)
    level_tasks = obstacle_level_tasks(config, tasks)
    assert [t.jacobian.shape for t in level_tasks] == [(3, 2 * n), (2, 2 * n)]
    for level, task in enumerate(level_tasks):
        jac = task.jacobian
        vessels = np.flatnonzero(active[:, level])
        np.testing.assert_allclose(jac @ jac.T, np.eye(len(vessels)), rtol=0, atol=1e-15)  # unit, orthogonal rows
        np.testing.assert_allclose(np.linalg.pinv(jac), jac.T, rtol=0, atol=1e-12)  # J_o^+ = J_o^T
        null = null_projector(jac)
        for i in range(n):
            block = null[2 * i : 2 * i + 2, 2 * i : 2 * i + 2]
            expected = np.eye(2) - np.outer(r_hat[i, level], r_hat[i, level]) if active[i, level] else np.eye(2)
            np.testing.assert_allclose(block, expected, rtol=0, atol=1e-12)
        off_diagonal = null - np.kron(np.eye(n), np.ones((2, 2))) * null
        np.testing.assert_allclose(off_diagonal, 0.0, rtol=0, atol=1e-12)  # only vessel i's own block changes
        # Eq. (13): v_o = lambda_o (d - sigma_o) r_hat for each active vessel, zero for the others.
        velocity = task.velocity.reshape(n, 2)
        gain = config.lambda_o * (config.safe_distance - tasks.distance[:, level])
        expected_v = np.where(active[:, level, None], gain[:, None] * r_hat[:, level], 0.0)
        np.testing.assert_allclose(velocity, expected_v, rtol=0, atol=1e-12)


def _random_task(rng: np.random.Generator, rows: int, dim: int) -> Task:
    jac = rng.normal(size=(rows, dim))
    return Task(jac, np.linalg.pinv(jac) @ rng.normal(size=rows))


@pytest.mark.parametrize("seed", range(5))
def test_compose_matches_the_written_out_formulas(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dim = 6
    t1, t2, t3 = _random_task(rng, 2, dim), _random_task(rng, 2, dim), _random_task(rng, 3, dim)
    eye = np.eye(dim)
    n1 = eye - np.linalg.pinv(t1.jacobian) @ t1.jacobian
    n2 = eye - np.linalg.pinv(t2.jacobian) @ t2.jacobian
    stacked = np.vstack([t1.jacobian, t2.jacobian])
    n12 = eye - np.linalg.pinv(stacked) @ stacked
    # Eq. (6) as printed for three tasks.
    sequential = t1.velocity + n1 @ (t2.velocity + n2 @ t3.velocity)
    augmented = t1.velocity + n1 @ t2.velocity + n12 @ t3.velocity
    np.testing.assert_allclose(compose([t1, t2, t3], "sequential"), sequential, rtol=0, atol=1e-12)
    np.testing.assert_allclose(compose([t1, t2, t3], "augmented"), augmented, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("mode", ["sequential", "augmented"])
def test_compose_meets_the_highest_priority_task_exactly(seed: int, mode: str) -> None:
    rng = np.random.default_rng(seed)
    dim = 8
    stack = [_random_task(rng, rows, dim) for rows in (3, 2, 2, 4)]
    velocity = compose(stack, mode)
    np.testing.assert_allclose(stack[0].jacobian @ velocity, stack[0].jacobian @ stack[0].velocity, rtol=0, atol=1e-10)
    if mode == "augmented":
        # Strict priority: no task is disturbed by the tasks below it.
        for k in range(1, len(stack)):
            partial = compose(stack[: k + 1], mode)
            np.testing.assert_allclose(stack[k].jacobian @ velocity, stack[k].jacobian @ partial, rtol=0, atol=1e-10)


@pytest.mark.parametrize("mode", ["sequential", "augmented"])
def test_compose_treats_a_task_without_rows_as_absent(mode: str) -> None:
    rng = np.random.default_rng(7)
    t1, t2 = _random_task(rng, 2, 4), _random_task(rng, 1, 4)
    empty = Task(np.zeros((0, 4)), np.zeros(4))
    np.testing.assert_allclose(compose([t1, empty, t2], mode), compose([t1, t2], mode), rtol=0, atol=1e-14)
    np.testing.assert_allclose(compose([empty, t1], mode), compose([t1], mode), rtol=0, atol=1e-14)


def test_compose_rejects_bad_input() -> None:
    task = Task(np.eye(2), np.ones(2))
    with pytest.raises(ValueError, match="mode='foo'"):
        compose([task], "foo")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="task 1"):
        compose([task, Task(np.eye(3), np.ones(3))], "sequential")
    with pytest.raises(ValueError, match="at least one task"):
        compose([], "sequential")


@pytest.mark.parametrize("mode", ["sequential", "augmented"])
def test_generic_without_obstacles_is_barycenter_plus_formation(mode: str) -> None:
    rng = np.random.default_rng(3)
    n = 6
    config = GuidanceConfig(lambda_b=0.8, lambda_f=1.7, projection=mode)
    positions = rng.uniform(-50.0, 50.0, (n, 2))
    offsets = rng.normal(0.0, 20.0, (n, 2))
    sigma_bd, sigma_dot_bd = rng.normal(size=2), rng.normal(size=2)
    v_b = barycenter_task(config, positions, sigma_bd, sigma_dot_bd).velocity
    v_f = formation_task(config, positions, offsets).velocity
    velocity = generic_compose(config, nsb_task_stack(config, EpisodeScene(positions, offsets, sigma_bd, sigma_dot_bd)))
    np.testing.assert_allclose(velocity.reshape(-1), v_b + v_f, rtol=0, atol=1e-12)
    # Every vessel receives the same barycenter velocity (J_b^+ = 1 kron I2) ...
    expected_b = sigma_dot_bd + config.lambda_b * (sigma_bd - positions.mean(axis=0))
    np.testing.assert_allclose(v_b.reshape(n, 2), np.broadcast_to(expected_b, (n, 2)), rtol=0, atol=1e-12)
    # ... and the formation velocity has zero mean (it lies in the range of J_f).
    np.testing.assert_allclose(v_f.reshape(n, 2).mean(axis=0), 0.0, rtol=0, atol=1e-12)


def test_episode_obstacle_tasks_checks_the_episode_argument() -> None:
    shape = (3, 4, 2)
    batched = ObstacleTasks(
        active=np.zeros(shape, dtype=bool),
        distance=np.full(shape, np.inf),
        r_hat=np.zeros((*shape, 2)),
        point=np.zeros((*shape, 2)),
        is_vessel=np.zeros(shape, dtype=bool),
        source=np.zeros(shape, dtype=int),
        dropped=np.zeros(shape[:2], dtype=int),
    )
    one = episode_obstacle_tasks(batched, 1)
    assert one.active.shape == (4, 2) and one.r_hat.shape == (4, 2, 2)
    assert episode_obstacle_tasks(one) is one
    with pytest.raises(ValueError, match="episode"):
        episode_obstacle_tasks(batched)
    with pytest.raises(ValueError, match="episode=None"):
        episode_obstacle_tasks(one, 0)
