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

Speed limit. With ``GuidanceConfig.max_speed`` set, the command is split into those
components, highest priority first (the obstacle levels; the barycenter task in their
null space; the formation task in the null space of the tasks above it), and saturated
by :func:`~usv_formation_env.guidance.saturation.limit_speed`: the lower tasks give way
first, and a command within the limit is kept bit for bit.

The generic pinv implementation in :mod:`usv_formation_env.guidance.generic` computes
the same velocities from explicit Jacobians; the tests hold the two together.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..config import GuidanceConfig
from ..geometry import k_smallest, pinv_sym2_entries, select
from ..obstacles import ObstacleField, closest_obstacle_points, vessel_candidates
from .saturation import limit_speed

__all__ = [
    "GROUP_OFFSET_M",
    "GuidanceOutput",
    "NsbParameters",
    "ObstacleTasks",
    "barycenter_velocity",
    "formation_velocity",
    "nsb_velocity",
    "select_obstacle_tasks",
]

GROUP_OFFSET_M = 1.0e9
"""Added to the priority key of the group that comes second under the literal 0.3 rule, m (no distance is that large)."""


class NsbParameters(NamedTuple):
    """The numbers of :class:`~usv_formation_env.config.GuidanceConfig` that one NSB step uses, as floats.

    The compiled backend passes them as one float64 array in this field order and reads
    each field at its position in ``_fields``; the options are 1.0 (on) or 0.0 (off), and
    ``max_speed`` (m/s) is +inf for the unbounded guidance.
    """

    safe_distance: float
    lambda_b: float
    lambda_f: float
    lambda_o: float
    vessel_priority_factor: float
    literal_rule: float
    set_based: float
    augmented: float
    max_speed: float

    @classmethod
    def from_config(cls, config: GuidanceConfig) -> NsbParameters:
        return cls(
            safe_distance=config.safe_distance,
            lambda_b=config.lambda_b,
            lambda_f=config.lambda_f,
            lambda_o=config.lambda_o,
            vessel_priority_factor=config.vessel_priority_factor,
            literal_rule=float(config.priority_rule == "literal"),
            set_based=float(config.activation == "set_based"),
            augmented=float(config.projection == "augmented"),
            max_speed=np.inf if config.max_speed is None else config.max_speed,
        )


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


def barycenter_task_velocity(sigma_dot_bd, lambda_b, sigma_bd, barycenter):
    """Eq. (9), elementwise per coordinate: v_b = sigma_dot_b,d + lambda_b (sigma_b,d - p_b), m/s."""
    return sigma_dot_bd + lambda_b * (sigma_bd - barycenter)


def slot_error(offset, position, barycenter):
    """Formation task error of one vessel, elementwise per coordinate: sigma_f,d,i - (p_i - p_b), m."""
    return offset - (position - barycenter)


def formation_task_velocity(lambda_f, error, mean_error):
    """Eq. (12), elementwise per coordinate: v_f,i = lambda_f (e_i - mean_j e_j), e the :func:`slot_error`, m/s.

    J_f = A kron I2 with A = I - 11^T/n removes the fleet mean of the error.
    """
    return lambda_f * (error - mean_error)


def barycenter_velocity(
    config: GuidanceConfig, positions: np.ndarray, sigma_bd: np.ndarray, sigma_dot_bd: np.ndarray
) -> np.ndarray:
    """Eq. (9) in closed form: v_b = sigma_dot_b,d + lambda_b (sigma_b,d - p_b), (B, 2)."""
    return barycenter_task_velocity(sigma_dot_bd, config.lambda_b, sigma_bd, positions.mean(axis=1))


def formation_velocity(config: GuidanceConfig, positions: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Eq. (12) in closed form: v_f = lambda_f J_f (sigma_f,d - sigma_f), (B, n, 2)."""
    error = slot_error(offsets, positions, positions.mean(axis=1, keepdims=True))
    return formation_task_velocity(config.lambda_f, error, error.mean(axis=1, keepdims=True))


def project(p00, p01, p11, x_n, x_e):
    """The symmetric 2x2 matrix [[p00, p01], [p01, p11]] applied to (x_n, x_e), elementwise."""
    return p00 * x_n + p01 * x_e, p01 * x_n + p11 * x_e


def candidate_active(distance, r_n, r_e, nominal_n, nominal_e, safe_distance, set_based):
    """Whether an avoidance candidate is active, elementwise: closer than the safe distance d (m).

    With set-based activation (``set_based`` True) it must also lie ahead of the nominal
    velocity (m/s), i.e. the nominal velocity points towards it: r_hat . v < 0.
    """
    inward = r_n * nominal_n + r_e * nominal_e < 0.0
    return (distance < safe_distance) & (inward | (not set_based))


def vessels_come_first(closest_vessel, closest_obstacle, factor):
    """The literal 0.3 rule: vessels take priority over obstacles unless the closest vessel lies farther than factor times the closest obstacle."""
    return closest_vessel > factor * closest_obstacle


def priority_key(distance, is_vessel, active, literal, factor, vessels_first):
    """Sort key of an avoidance candidate, elementwise (smaller = higher priority; inactive = +inf).

    ``literal`` False (the discounted rule): vessels count ``factor`` times their
    distance. ``literal`` True: the group that :func:`vessels_come_first` puts second
    is shifted behind the other by :data:`GROUP_OFFSET_M`; each group is ordered by distance.
    """
    discounted = select(is_vessel, factor * distance, distance)
    grouped = distance + select(is_vessel != vessels_first, GROUP_OFFSET_M, 0.0)
    return select(active, select(literal, grouped, discounted), np.inf)


def task_level(active, distance, r_n, r_e, point_n, point_e, is_vessel, source, own_n, own_e):
    """One priority level of :class:`ObstacleTasks` from the candidate sorted there, elementwise.

    An inactive level holds distance +inf, r_hat 0, the vessel's own position as point,
    is_vessel False and source -1. Returns (distance, r_n, r_e, point_n, point_e, is_vessel, source).
    """
    return (
        select(active, distance, np.inf),
        select(active, r_n, 0.0),
        select(active, r_e, 0.0),
        select(active, point_n, own_n),
        select(active, point_e, own_e),
        active & is_vessel,
        select(active, source, -1),
    )


def obstacle_gain(lambda_o, safe_distance, distance, active):
    """Eq. (13) as a gain, elementwise: lambda_o (d - sigma_o) on an active level (lambda_o d on an inactive one), 1/s * m."""
    return lambda_o * (safe_distance - select(active, distance, 0.0))


def obstacle_task_error(safe_distance, distance, active):
    """Obstacle-task error d - sigma_o of an active level, 0 of an inactive one, m, elementwise."""
    return select(active, safe_distance - distance, 0.0)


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
    parallel to those above (|g| ~ 0) leaves N unchanged. Returns (acc, N, N v_o): the
    new sum, the new projector and the level's own component (0 where inactive).
    """
    g_n, g_e = project(p00, p01, p11, r_n, r_e)
    level_n = select(active, gain * g_n, 0.0)
    level_e = select(active, gain * g_e, 0.0)
    g2 = g_n * g_n + g_e * g_e
    keep = active & (g2 > 1e-12)
    inv = select(keep, 1.0 / select(keep, g2, 1.0), 0.0)
    return (
        acc_n + level_n, acc_e + level_e, p00 - g_n * g_n * inv, p01 - g_n * g_e * inv, p11 - g_e * g_e * inv,
        level_n, level_e,
    )  # fmt: skip


def augmented_projections(p00, p01, p11, v_b_n, v_b_e, c_n, c_e):
    """N v_b and N c of one vessel, elementwise, for the strict-priority command (m/s).

    N (p00, p01, p11): the vessel's null projector below its obstacle levels;
    c = S^+ sum_j N_j v_f,j with S = sum_j N_j (the closed form of
    N_{O,b} = N_O - (J_b N_O)^+ (J_b N_O)). The command's components are then the
    obstacle levels' sum, the barycenter task N v_b in their null space, and the
    formation task N v_f - N c in the null space of both.
    """
    b_n, b_e = project(p00, p01, p11, v_b_n, v_b_e)
    cb_n, cb_e = project(p00, p01, p11, c_n, c_e)
    return b_n, b_e, cb_n, cb_e


def augmented_command(acc_n, acc_e, p00, p01, p11, f_n, f_e, v_b_n, v_b_e, c_n, c_e):
    """The strict-priority command of one vessel, elementwise: acc + N v_b + N v_f - N S^+ sum_j N_j v_f,j.

    ``acc``: the obstacle levels' sum; f = N v_f; the other arguments as in
    :func:`augmented_projections`.
    """
    b_n, b_e, cb_n, cb_e = augmented_projections(p00, p01, p11, v_b_n, v_b_e, c_n, c_e)
    return acc_n + b_n + f_n - cb_n, acc_e + b_e + f_e - cb_e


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
    obs_points, obs_dist, obs_rhat = closest_obstacle_points(field, positions)
    ves_points, ves_dist, ves_rhat = vessel_candidates(positions)

    distance = np.concatenate([obs_dist, ves_dist], axis=-1)
    r_hat = np.concatenate([obs_rhat, ves_rhat], axis=-2)
    points = np.concatenate([obs_points, ves_points], axis=-2)
    num_obs = obs_dist.shape[-1]
    is_vessel = np.zeros(distance.shape[-1], dtype=bool)
    is_vessel[num_obs:] = True

    set_based = config.activation == "set_based" and nominal_velocity is not None
    nominal = nominal_velocity[:, :, None, :] if set_based else np.zeros(2)
    active = candidate_active(
        distance, r_hat[..., 0], r_hat[..., 1], nominal[..., 0], nominal[..., 1], config.safe_distance, set_based
    )
    literal = config.priority_rule == "literal"
    factor = config.vessel_priority_factor
    vessels_first = False
    if literal:
        closest_vessel = np.where(active & is_vessel, distance, np.inf).min(axis=-1, keepdims=True)
        closest_obstacle = np.where(active & ~is_vessel, distance, np.inf).min(axis=-1, keepdims=True)
        vessels_first = vessels_come_first(closest_vessel, closest_obstacle, factor)
    key = priority_key(distance, is_vessel, active, literal, factor, vessels_first)

    order = k_smallest(key, min(config.max_obstacle_tasks, distance.shape[-1]))
    take = lambda arr: np.take_along_axis(arr, order, axis=-1)  # noqa: E731
    sel_active = take(active)
    level = task_level(
        sel_active, take(distance), take(r_hat[..., 0]), take(r_hat[..., 1]), take(points[..., 0]), take(points[..., 1]),
        take(np.broadcast_to(is_vessel, distance.shape)), order, positions[:, :, None, 0], positions[:, :, None, 1],
    )  # fmt: skip
    return ObstacleTasks(
        active=sel_active,
        distance=level[0],
        r_hat=np.stack(level[1:3], axis=-1),
        point=np.stack(level[3:5], axis=-1),
        is_vessel=level[5],
        source=level[6],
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
    gain = obstacle_gain(config.lambda_o, config.safe_distance, tasks.distance, tasks.active)
    num_levels = tasks.active.shape[-1]

    r_n, r_e = tasks.r_hat[..., 0], tasks.r_hat[..., 1]
    limited = config.max_speed is not None
    components: list[np.ndarray] = []  # with a limit: the command's components, highest priority first
    if config.projection == "sequential":

        def chain(x: np.ndarray, gains: np.ndarray, top: int) -> np.ndarray:
            """Levels top-1, ..., 0 of eq. (6) applied to x (B, n, 2), with the gains (B, n, K)."""
            x_n, x_e = x[..., 0], x[..., 1]
            for level in reversed(range(top)):
                x_n, x_e = sequential_level(
                    x_n, x_e, r_n[..., level], r_e[..., level], gains[..., level], tasks.active[..., level]
                )
            return np.stack(np.broadcast_arrays(x_n, x_e), axis=-1)

        velocity = chain(nominal, gain, num_levels)
        if limited:
            # Level k alone: its v_o through the null projectors of the levels above it; then v_b, v_f through all.
            zero, no_gain = np.zeros_like(nominal), np.zeros_like(gain)
            components = [chain(zero, np.where(np.arange(num_levels) == k, gain, 0.0), k + 1) for k in range(num_levels)]
            components += [
                chain(np.broadcast_to(v_b[:, None, :], nominal.shape), no_gain, num_levels),
                chain(v_f, no_gain, num_levels),
            ]
    else:
        shape = positions.shape[:2]
        acc_n, acc_e = np.zeros(shape), np.zeros(shape)
        p00, p01, p11 = np.ones(shape), np.zeros(shape), np.ones(shape)
        for level in range(num_levels):
            acc_n, acc_e, p00, p01, p11, level_n, level_e = augmented_level(
                acc_n, acc_e, p00, p01, p11, r_n[..., level], r_e[..., level], gain[..., level], tasks.active[..., level]
            )
            components.append(np.stack([level_n, level_e], axis=-1))
        f_n, f_e = project(p00, p01, p11, v_f[..., 0], v_f[..., 1])
        i00, i01, i11 = pinv_sym2_entries(p00.sum(axis=1), p01.sum(axis=1), p11.sum(axis=1))
        c_n, c_e = project(i00, i01, i11, f_n.sum(axis=1), f_e.sum(axis=1))
        parts = (p00, p01, p11, v_b[:, None, 0], v_b[:, None, 1], c_n[:, None], c_e[:, None])
        velocity = np.stack(augmented_command(acc_n, acc_e, p00, p01, p11, f_n, f_e, *parts[3:]), axis=-1)
        if limited:
            b_n, b_e, cb_n, cb_e = augmented_projections(*parts)
            components += [np.stack([b_n, b_e], axis=-1), np.stack([f_n - cb_n, f_e - cb_e], axis=-1)]
    if limited:
        velocity = limit_speed(velocity, tuple(components), config.max_speed)
    error = obstacle_task_error(config.safe_distance, tasks.distance, tasks.active).max(axis=-1, initial=0.0)
    return GuidanceOutput(
        velocity=velocity, barycenter_velocity=v_b, formation_velocity=v_f, obstacle_tasks=tasks, obstacle_error=error
    )
