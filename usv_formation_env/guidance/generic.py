"""Generic NSB composition from explicit Jacobians and ``numpy.linalg.pinv``: the test oracle.

This module recomputes the NSB command of :func:`~usv_formation_env.guidance.nsb.nsb_velocity`
for one episode without any of its closed forms. The configuration of n vessels is the
stacked position vector p = [n_1, e_1, n_2, e_2, ..., n_n, e_n] (m), so a task with an
m-dimensional task variable has an (m, 2n) Jacobian. Each task velocity follows the
CLIK law of eq. (5),

    v_k = J_k^+ (sigma_dot_k,d + Lambda_k sigma_tilde_k),

with J^+ from an SVD (``numpy.linalg.pinv``), and the task velocities are composed in
either projection mode:

- ``"sequential"``: eq. (6) nested to any depth, v = v_1 + N_1 (v_2 + N_2 (v_3 + ...)),
  N_k = I - J_k^+ J_k (each task in the null space of the one just above it);
- ``"augmented"``: strict priority, v = sum_k N^A_{k-1} v_k, where N^A_{k-1} is the null
  projector of the stacked Jacobians [J_1; ...; J_{k-1}] of all tasks above task k.

The tasks are those of the paper's Section III: the barycenter (eq. 9, J_b = (1/n)(1^T
kron I2)), the rigid formation (eqs. 10-12, J_f = A kron I2 in this stacking) and the
obstacle avoidance (eq. 13). The obstacle tasks of all vessels at one priority level k
form one task whose rows are e_i^T kron r_hat_ik^T, one per vessel i whose level-k task
is active; a vessel without a level-k task contributes no row. *Which* tasks are active
and their order come from :func:`~usv_formation_env.guidance.nsb.select_obstacle_tasks`:
the selection is shared with the fast path, only the algebra here is independent.
With ``GuidanceConfig.max_speed`` the composed velocity is saturated from the tasks'
components of :func:`task_components` (the projected task velocities, not the closed
forms' per-vessel chains).

Nothing here is meant to be fast: it is dense linear algebra of size 2n per episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np

from ..config import GuidanceConfig
from ..obstacles import ObstacleField
from .nsb import ObstacleTasks, select_obstacle_tasks
from .saturation import limit_speed

__all__ = [
    "DEFAULT_RCOND",
    "EpisodeScene",
    "Task",
    "barycenter_jacobian",
    "barycenter_task",
    "compose",
    "episode_obstacle_tasks",
    "formation_jacobian",
    "formation_task",
    "generic_compose",
    "generic_nsb_command",
    "nsb_task_stack",
    "null_projector",
    "obstacle_level_tasks",
    "stack_positions",
    "task_components",
    "task_velocity",
]

DEFAULT_RCOND = 1e-10
"""Relative cutoff of the singular values in ``pinv``. J_f has two exact zero singular
values that an SVD returns at about 1e-16; numpy's own default (1e-15) is too close to
that for an oracle."""

ProjectionMode = Literal["sequential", "augmented"]


class Task(NamedTuple):
    """One task of the stack: its Jacobian J (m, 2n) and its task velocity v = J^+ (...) (2n,)."""

    jacobian: np.ndarray
    velocity: np.ndarray


def stack_positions(positions: np.ndarray) -> np.ndarray:
    """p = [n_1, e_1, ..., n_n, e_n] (2n,) from positions (n, 2), m."""
    return np.asarray(positions, dtype=float).reshape(-1)


def barycenter_jacobian(n: int) -> np.ndarray:
    """J_b = (1/n)(1^T kron I2), shape (2, 2n) (paper Sec. III-A)."""
    return np.kron(np.ones((1, n)), np.eye(2)) / n


def formation_jacobian(n: int) -> np.ndarray:
    """J_f = A kron I2, A = I_n - (1/n) 1 1^T (paper eqs. 10-11 in per-vessel stacking), (2n, 2n)."""
    a_matrix = np.eye(n) - np.ones((n, n)) / n
    return np.kron(a_matrix, np.eye(2))


def task_velocity(
    jacobian: np.ndarray, sigma_dot_d: np.ndarray, gain: np.ndarray, sigma_tilde: np.ndarray, rcond: float = DEFAULT_RCOND
) -> np.ndarray:
    """Eq. (5): v = J^+ (sigma_dot_d + Lambda sigma_tilde), shape (2n,).

    Args:
        jacobian: J, shape (m, 2n).
        sigma_dot_d: desired task rate, shape (m,).
        gain: Lambda, shape (m, m).
        sigma_tilde: task error sigma_d - sigma, shape (m,).
        rcond: relative singular-value cutoff of the pseudo-inverse.
    """
    return np.linalg.pinv(jacobian, rcond=rcond) @ (sigma_dot_d + gain @ sigma_tilde)


def null_projector(jacobian: np.ndarray, rcond: float = DEFAULT_RCOND) -> np.ndarray:
    """N = I - J^+ J, the orthogonal projector onto the null space of J (m, 2n), shape (2n, 2n)."""
    dim = jacobian.shape[1]
    if jacobian.shape[0] == 0:
        return np.eye(dim)
    return np.eye(dim) - np.linalg.pinv(jacobian, rcond=rcond) @ jacobian


def barycenter_task(
    config: GuidanceConfig,
    positions: np.ndarray,
    sigma_bd: np.ndarray,
    sigma_dot_bd: np.ndarray,
    rcond: float = DEFAULT_RCOND,
) -> Task:
    """Barycenter task, eq. (9): v_b = J_b^+ (sigma_dot_b,d + Lambda_b (sigma_b,d - J_b p)).

    Args:
        config: guidance gains (Lambda_b = lambda_b I2).
        positions: vessel positions (north, east), m, shape (n, 2).
        sigma_bd: desired barycenter, m, shape (2,).
        sigma_dot_bd: its rate, m/s, shape (2,).
    """
    n = positions.shape[0]
    jac = barycenter_jacobian(n)
    sigma_b = jac @ stack_positions(positions)
    velocity = task_velocity(
        jac, np.asarray(sigma_dot_bd, dtype=float), config.lambda_b * np.eye(2), np.asarray(sigma_bd) - sigma_b, rcond
    )
    return Task(jac, velocity)


def formation_task(config: GuidanceConfig, positions: np.ndarray, offsets: np.ndarray, rcond: float = DEFAULT_RCOND) -> Task:
    """Rigid formation task, eq. (12): v_f = J_f^+ Lambda_f (sigma_f,d - J_f p), sigma_dot_f,d = 0.

    Args:
        config: guidance gains (Lambda_f = lambda_f I).
        positions: vessel positions (north, east), m, shape (n, 2).
        offsets: desired offsets sigma_f,d of the vessels from the barycenter, m, (n, 2).
    """
    n = positions.shape[0]
    jac = formation_jacobian(n)
    sigma_f = jac @ stack_positions(positions)  # [p_i - p_b]_i
    sigma_tilde = stack_positions(offsets) - sigma_f
    velocity = task_velocity(jac, np.zeros(2 * n), config.lambda_f * np.eye(2 * n), sigma_tilde, rcond)
    return Task(jac, velocity)


def episode_obstacle_tasks(tasks: ObstacleTasks, episode: int | None = None) -> ObstacleTasks:
    """The tasks of one episode, arrays of shape (n, K) (r_hat, point: (n, K, 2)).

    ``tasks`` may be batched ((B, n, K), then ``episode`` picks b) or already one episode
    ((n, K), then ``episode`` must be None).
    """
    if tasks.active.ndim == 2:
        if episode is not None:
            raise ValueError("tasks hold a single episode (arrays of shape (n, K)); pass episode=None")
        return tasks
    if episode is None:
        raise ValueError(f"tasks are batched (active has shape {tasks.active.shape}); pass the episode index")
    return ObstacleTasks(
        active=tasks.active[episode],
        distance=tasks.distance[episode],
        r_hat=tasks.r_hat[episode],
        point=tasks.point[episode],
        is_vessel=tasks.is_vessel[episode],
        source=tasks.source[episode],
        dropped=tasks.dropped[episode],
    )


def obstacle_level_tasks(config: GuidanceConfig, tasks: ObstacleTasks, rcond: float = DEFAULT_RCOND) -> list[Task]:
    """One task per priority level k with at least one active vessel (eq. 13).

    Level k stacks the rows e_i^T kron r_hat_ik^T of every vessel i whose level-k task is
    active; its task variable is the vector of distances sigma_o,ik (m), desired value d
    (``safe_distance``), desired rate 0 and gain Lambda_o = lambda_o I.

    Args:
        config: guidance gains and the safe distance.
        tasks: the obstacle tasks of one episode, arrays of shape (n, K).
    """
    n, num_levels = tasks.active.shape
    levels = []
    for level in range(num_levels):
        vessels = np.flatnonzero(tasks.active[:, level])
        if vessels.size == 0:
            continue
        jac = np.zeros((vessels.size, 2 * n))
        for row, i in enumerate(vessels):
            jac[row, 2 * i : 2 * i + 2] = tasks.r_hat[i, level]
        sigma_tilde = config.safe_distance - tasks.distance[vessels, level]
        velocity = task_velocity(jac, np.zeros(vessels.size), config.lambda_o * np.eye(vessels.size), sigma_tilde, rcond)
        levels.append(Task(jac, velocity))
    return levels


def compose(tasks: Sequence[tuple[np.ndarray, np.ndarray]], mode: ProjectionMode, rcond: float = DEFAULT_RCOND) -> np.ndarray:
    """Compose an ordered task stack (highest priority first) into one velocity (2n,).

    Args:
        tasks: pairs (J_k (m_k, 2n), v_k (2n,)); tasks with no rows are allowed and act as
            absent (their null projector is the identity, their velocity must be zero).
        mode: ``"sequential"``, eq. (6) nested: v = v_1 + N_1 (v_2 + N_2 (v_3 + ...)) with
            N_k = I - J_k^+ J_k; or ``"augmented"``: v = sum_k N^A_{k-1} v_k with N^A_{k-1}
            the null projector of the stacked [J_1; ...; J_{k-1}] (N^A_0 = I).
        rcond: relative singular-value cutoff of the pseudo-inverses.
    """
    if not tasks:
        raise ValueError("compose needs at least one task")
    dim = tasks[0][0].shape[1]
    for k, (jac, vel) in enumerate(tasks):
        if jac.ndim != 2 or jac.shape[1] != dim or np.shape(vel) != (dim,):
            raise ValueError(
                f"task {k}: expected J of shape (m, {dim}) and v of shape ({dim},), got {jac.shape}, {np.shape(vel)}"
            )
    if mode == "sequential":
        velocity = np.zeros(dim)
        for jac, vel in reversed(tasks):
            velocity = vel + null_projector(jac, rcond) @ velocity
        return velocity
    if mode == "augmented":
        velocity = np.zeros(dim)
        above = np.zeros((0, dim))
        for jac, vel in tasks:
            velocity = velocity + null_projector(above, rcond) @ vel
            above = np.vstack([above, jac])
        return velocity
    raise ValueError(f"mode={mode!r} is invalid: must be 'sequential' or 'augmented'")


def task_components(tasks: Sequence[Task], mode: ProjectionMode, rcond: float = DEFAULT_RCOND) -> list[np.ndarray]:
    """What each task of the stack adds to the composed velocity, highest priority first, each (2n,).

    ``"sequential"``: N_1 ... N_{k-1} v_k (eq. 6 expanded); ``"augmented"``: N^A_{k-1} v_k.
    Their sum is :func:`compose` of the stack (up to round-off); the speed limit fills its
    budget in this order (:func:`~usv_formation_env.guidance.saturation.limit_speed`).
    """
    dim = tasks[0].jacobian.shape[1]
    components = []
    above = np.zeros((0, dim))
    product = np.eye(dim)
    for jac, vel in tasks:
        components.append((product if mode == "sequential" else null_projector(above, rcond)) @ vel)
        product = product @ null_projector(jac, rcond)
        above = np.vstack([above, jac])
    return components


class EpisodeScene(NamedTuple):
    """The guidance inputs of one episode.

    Attributes:
        positions: vessel positions (north, east), m, shape (n, 2).
        offsets: desired formation offsets sigma_f,d from the barycenter, m, shape (n, 2).
        sigma_bd: desired barycenter, m, shape (2,).
        sigma_dot_bd: its rate, m/s, shape (2,).
    """

    positions: np.ndarray
    offsets: np.ndarray
    sigma_bd: np.ndarray
    sigma_dot_bd: np.ndarray


def nsb_task_stack(
    config: GuidanceConfig,
    scene: EpisodeScene,
    tasks: ObstacleTasks | None = None,
    episode: int | None = None,
    rcond: float = DEFAULT_RCOND,
) -> list[Task]:
    """The paper's task stack (Sec. IV) of one episode: obstacle levels (closest first), barycenter, formation.

    ``tasks``: active obstacle tasks (from
    :func:`~usv_formation_env.guidance.nsb.select_obstacle_tasks`), batched (then
    ``episode`` picks one) or of one episode; None = no obstacle task.
    """
    positions = np.asarray(scene.positions, dtype=float)
    stack: list[Task] = []
    if tasks is not None:
        stack.extend(obstacle_level_tasks(config, episode_obstacle_tasks(tasks, episode), rcond))
    stack.append(barycenter_task(config, positions, scene.sigma_bd, scene.sigma_dot_bd, rcond))
    stack.append(formation_task(config, positions, scene.offsets, rcond))
    return stack


def generic_compose(
    config: GuidanceConfig, stack: Sequence[Task], mode: ProjectionMode | None = None, rcond: float = DEFAULT_RCOND
) -> np.ndarray:
    """The NSB velocity of a task stack, shape (n, 2), m/s: :func:`compose`, saturated at ``config.max_speed``.

    ``mode``: ``"sequential"`` or ``"augmented"``; None = ``config.projection``.
    """
    mode = mode if mode is not None else config.projection
    velocity = compose(stack, mode, rcond).reshape(-1, 2)
    components = tuple(c.reshape(-1, 2) for c in task_components(stack, mode, rcond))
    return limit_speed(velocity, components, config.max_speed)


def generic_nsb_command(
    config: GuidanceConfig,
    scene: EpisodeScene,
    field: ObstacleField,
    episode: int = 0,
    mode: ProjectionMode | None = None,
    rcond: float = DEFAULT_RCOND,
) -> tuple[np.ndarray, ObstacleTasks]:
    """Select the obstacle tasks of one episode and compose its NSB velocity generically.

    The nominal velocity that set-based activation looks at is the obstacle-free eq. (6),
    v_b + N_b v_f, computed here from the generic tasks.

    Args:
        scene: the guidance inputs of this episode.
        field: obstacles of a batch; ``episode`` picks this episode's.

    Returns:
        (velocity (n, 2) in m/s, the episode's obstacle tasks with a batch axis of 1).
    """
    positions = np.asarray(scene.positions, dtype=float)
    v_b = barycenter_task(config, positions, scene.sigma_bd, scene.sigma_dot_bd, rcond)
    v_f = formation_task(config, positions, scene.offsets, rcond)
    nominal = compose([v_b, v_f], "sequential", rcond).reshape(positions.shape)
    one = ObstacleField(
        segments=field.segments[episode : episode + 1],
        valid=field.valid[episode : episode + 1],
        orientation=field.orientation[episode : episode + 1],
    )
    tasks = select_obstacle_tasks(config, positions[None], one, nominal[None])
    return generic_compose(config, nsb_task_stack(config, scene, tasks, 0, rcond), mode, rcond), tasks
