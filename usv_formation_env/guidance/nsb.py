"""Null-Space-based Behavioral guidance in closed form, batched (paper Secs. II-A, III).

Task velocities (eq. 5), for n vessels with positions p_i and barycenter p_b:

- barycenter (eq. 9): J_b = (1/n)(1^T kron I2), J_b^+ = 1 kron I2, so every vessel
  receives v_b = sigma_dot_b,d + lambda_b (sigma_b,d - p_b);
- formation (eqs. 10-12): J_f = A kron I2 with A = I - 11^T/n, a symmetric idempotent
  projector, so J_f^+ = J_f and v_f = lambda_f J_f (sigma_f,d - sigma_f);
- obstacle (eq. 13), per vessel and per active obstacle: v_o = lambda_o (d - |p - p_o|)
  r_hat, J_o = r_hat^T (unit norm), null projector I2 - r_hat r_hat^T.

Composition. ``sequential`` is eq. (6): v = v_O + N_O (v_b + N_b v_f) with N_b = J_f, so
without obstacles v = v_b + v_f; several obstacle tasks of one vessel nest in the same
way, closest first. ``augmented`` gives strict priority: each task is projected into
the null space of the stacked Jacobians of all tasks above it; for the formation this
is N_{O,b} = N_O - (J_b N_O)^+ (J_b N_O), whose per-vessel closed form needs only the
pseudo-inverse of the 2x2 matrix S = sum_i N_i.

The generic pinv implementation in :mod:`usv_formation_env.guidance.generic` computes
the same velocities from explicit Jacobians; the tests hold the two together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import GuidanceConfig
from ..geometry import pinv_sym2_entries, select, unit_or_default
from ..obstacles import ObstacleField, closest_obstacle_points

__all__ = [
    "GuidanceOutput",
    "ObstacleTasks",
    "barycenter_velocity",
    "formation_velocity",
    "nsb_velocity",
    "select_obstacle_tasks",
]

_GROUP_OFFSET = 1.0e9  # m; orders the two groups of the literal 0.3 rule without mixing them


@dataclass(frozen=True)
class ObstacleTasks:
    """Active obstacle-avoidance tasks of each vessel, highest priority first.

    Shapes (B, n, K), K = min(max_obstacle_tasks, number of candidates).

    Attributes:
        active: whether level k holds an active task.
        distance: sigma_o = |p - p_o| (signed for polygons), m.
        r_hat: unit obstacle-to-vessel direction, shape (B, n, K, 2).
        point: the obstacle point p_o, m, shape (B, n, K, 2).
        is_vessel: the obstacle is another vessel.
        source: index of the obstacle (0..O-1) or O + index of the other vessel.

    Inactive levels hold distance +inf, r_hat 0, the vessel's own position as point,
    is_vessel False and source -1.
        dropped: active tasks beyond K that were left out, shape (B, n).
    """

    active: np.ndarray
    distance: np.ndarray
    r_hat: np.ndarray
    point: np.ndarray
    is_vessel: np.ndarray
    source: np.ndarray
    dropped: np.ndarray


@dataclass(frozen=True)
class GuidanceOutput:
    """NSB command and its ingredients.

    Attributes:
        velocity: commanded NED velocity of each vessel v_d, m/s, shape (B, n, 2).
        barycenter_velocity: v_b, m/s, shape (B, 2).
        formation_velocity: v_f, m/s, shape (B, n, 2).
        obstacle_tasks: the active avoidance tasks.
        obstacle_error: largest active obstacle-task error d - sigma_o per vessel (0
            where no task is active), m, shape (B, n): the quantity of the paper's Fig. 5.
    """

    velocity: np.ndarray
    barycenter_velocity: np.ndarray
    formation_velocity: np.ndarray
    obstacle_tasks: ObstacleTasks
    obstacle_error: np.ndarray


def barycenter_velocity(
    config: GuidanceConfig, positions: np.ndarray, sigma_bd: np.ndarray, sigma_dot_bd: np.ndarray
) -> np.ndarray:
    """Eq. (9) in closed form: v_b = sigma_dot_b,d + lambda_b (sigma_b,d - p_b), (B, 2)."""
    return sigma_dot_bd + config.lambda_b * (sigma_bd - positions.mean(axis=1))


def formation_velocity(config: GuidanceConfig, positions: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Eq. (12) in closed form: v_f = lambda_f J_f (sigma_f,d - sigma_f), (B, n, 2)."""
    error = offsets - (positions - positions.mean(axis=1, keepdims=True))
    return config.lambda_f * (error - error.mean(axis=1, keepdims=True))


def project(p00, p01, p11, x_n, x_e):
    """The symmetric 2x2 matrix [[p00, p01], [p01, p11]] applied to (x_n, x_e), elementwise."""
    return p00 * x_n + p01 * x_e, p01 * x_n + p11 * x_e


def sequential_level(x_n, x_e, r_n, r_e, gain, active):
    """One obstacle level of eq. (6), elementwise: x <- v_o + (I - r_hat r_hat^T) x where active.

    ``gain`` is lambda_o (d - sigma_o), so v_o = gain r_hat (eq. 13).
    """
    dot = r_n * x_n + r_e * x_e
    return select(active, gain * r_n + x_n - r_n * dot, x_n), select(active, gain * r_e + x_e - r_e * dot, x_e)


def augmented_level(acc_n, acc_e, p00, p01, p11, r_n, r_e, gain, active):
    """One obstacle level of the strict-priority form, elementwise.

    Adds N v_o to the accumulated velocity, N the null projector of the levels above
    (entries p00, p01, p11), then removes g = N r_hat from N (Gram-Schmidt); a task
    parallel to those above (|g| ~ 0) leaves N unchanged.
    """
    g_n, g_e = project(p00, p01, p11, r_n, r_e)
    acc_n = acc_n + select(active, gain * g_n, 0.0)
    acc_e = acc_e + select(active, gain * g_e, 0.0)
    g2 = g_n * g_n + g_e * g_e
    keep = active & (g2 > 1e-12)
    inv = select(keep, 1.0 / select(keep, g2, 1.0), 0.0)
    return acc_n, acc_e, p00 - g_n * g_n * inv, p01 - g_n * g_e * inv, p11 - g_e * g_e * inv


def select_obstacle_tasks(
    config: GuidanceConfig,
    positions: np.ndarray,
    field: ObstacleField,
    nominal_velocity: np.ndarray | None = None,
) -> ObstacleTasks:
    """Active avoidance tasks of every vessel, ordered by priority (paper Secs. III-C, IV).

    Candidates are the closest point of each environmental obstacle and every other
    vessel. A candidate is active closer than ``safe_distance`` (and, with set-based
    activation, while ``nominal_velocity`` (B, n, 2) points towards it). The closest
    comes first; environmental obstacles and vessels are ordered by the
    ``priority_rule`` (see :class:`~usv_formation_env.config.GuidanceConfig`).
    """
    bsz, n, _ = positions.shape
    obs_points, obs_dist, obs_rhat = closest_obstacle_points(field, positions)
    rel = positions[:, :, None, :] - positions[:, None, :, :]  # vessel j -> vessel i
    ves_rhat, ves_dist = unit_or_default(rel)
    ves_dist = np.where(np.eye(n, dtype=bool), np.inf, ves_dist)
    ves_points = np.broadcast_to(positions[:, None, :, :], (bsz, n, n, 2))

    distance = np.concatenate([obs_dist, ves_dist], axis=-1)
    r_hat = np.concatenate([obs_rhat, ves_rhat], axis=-2)
    points = np.concatenate([obs_points, ves_points], axis=-2)
    num_obs = obs_dist.shape[-1]
    is_vessel = np.zeros(distance.shape[-1], dtype=bool)
    is_vessel[num_obs:] = True

    active = distance < config.safe_distance
    if config.activation == "set_based" and nominal_velocity is not None:
        inward = np.einsum("bnkc,bnc->bnk", r_hat, nominal_velocity) < 0.0
        active &= inward

    if config.priority_rule == "discounted":
        key = np.where(is_vessel, config.vessel_priority_factor * distance, distance)
    else:
        big = np.inf
        closest_vessel = np.where(active & is_vessel, distance, big).min(axis=-1, keepdims=True)
        closest_obstacle = np.where(active & ~is_vessel, distance, big).min(axis=-1, keepdims=True)
        vessels_first = closest_vessel > config.vessel_priority_factor * closest_obstacle
        penalty = np.where(vessels_first, ~is_vessel, is_vessel) * _GROUP_OFFSET
        key = distance + penalty
    key = np.where(active, key, np.inf)

    k = min(config.max_obstacle_tasks, distance.shape[-1])
    order = np.argsort(key, axis=-1, kind="stable")[..., :k]
    take = lambda arr: np.take_along_axis(arr, order, axis=-1)  # noqa: E731
    sel_active = take(active)
    on = sel_active[..., None]
    return ObstacleTasks(
        active=sel_active,
        distance=np.where(sel_active, take(distance), np.inf),
        r_hat=np.where(on, np.take_along_axis(r_hat, order[..., None], axis=-2), 0.0),
        point=np.where(on, np.take_along_axis(points, order[..., None], axis=-2), positions[:, :, None, :]),
        is_vessel=sel_active & take(np.broadcast_to(is_vessel, distance.shape)),
        source=np.where(sel_active, order, -1),
        dropped=active.sum(axis=-1) - sel_active.sum(axis=-1),
    )


def nsb_velocity(
    config: GuidanceConfig,
    positions: np.ndarray,
    offsets: np.ndarray,
    sigma_bd: np.ndarray,
    sigma_dot_bd: np.ndarray,
    field: ObstacleField,
) -> GuidanceOutput:
    """NSB command velocity of every vessel.

    Args:
        config: guidance gains and options.
        positions: vessel positions (north, east), m, shape (B, n, 2).
        offsets: desired formation offsets sigma_f,d from the barycenter, m, (B, n, 2).
        sigma_bd, sigma_dot_bd: desired barycenter (m) and its rate (m/s), (B, 2).
        field: environmental obstacles.
    """
    v_b = barycenter_velocity(config, positions, sigma_bd, sigma_dot_bd)
    v_f = formation_velocity(config, positions, offsets)
    nominal = v_b[:, None, :] + v_f  # eq. (6) without obstacles: N_b v_f = v_f
    tasks = select_obstacle_tasks(config, positions, field, nominal)
    # Eq. (13): v_o = lambda_o (d - sigma_o) r_hat = gain r_hat on every active level.
    gain = config.lambda_o * (config.safe_distance - np.where(tasks.active, tasks.distance, 0.0))
    num_levels = tasks.active.shape[-1]

    r_n, r_e = tasks.r_hat[..., 0], tasks.r_hat[..., 1]
    if config.projection == "sequential":
        x_n, x_e = nominal[..., 0], nominal[..., 1]
        for level in reversed(range(num_levels)):
            x_n, x_e = sequential_level(x_n, x_e, r_n[..., level], r_e[..., level], gain[..., level], tasks.active[..., level])
        velocity = np.stack([x_n, x_e], axis=-1)
    else:
        shape = positions.shape[:2]
        acc_n, acc_e = np.zeros(shape), np.zeros(shape)
        p00, p01, p11 = np.ones(shape), np.zeros(shape), np.ones(shape)
        for level in range(num_levels):
            acc_n, acc_e, p00, p01, p11 = augmented_level(
                acc_n, acc_e, p00, p01, p11, r_n[..., level], r_e[..., level], gain[..., level], tasks.active[..., level]
            )
        # N_{O,b} v_f = N_i v_f,i - N_i S^+ sum_j N_j v_f,j with S = sum_j N_j.
        f_n, f_e = project(p00, p01, p11, v_f[..., 0], v_f[..., 1])
        i00, i01, i11 = pinv_sym2_entries(p00.sum(axis=1), p01.sum(axis=1), p11.sum(axis=1))
        c_n, c_e = project(i00, i01, i11, f_n.sum(axis=1), f_e.sum(axis=1))
        cb_n, cb_e = project(p00, p01, p11, c_n[:, None], c_e[:, None])
        b_n, b_e = project(p00, p01, p11, v_b[:, None, 0], v_b[:, None, 1])
        velocity = np.stack([acc_n + b_n + f_n - cb_n, acc_e + b_e + f_e - cb_e], axis=-1)
    error = np.where(tasks.active, config.safe_distance - tasks.distance, 0.0).max(axis=-1, initial=0.0)
    return GuidanceOutput(
        velocity=velocity, barycenter_velocity=v_b, formation_velocity=v_f, obstacle_tasks=tasks, obstacle_error=error
    )
