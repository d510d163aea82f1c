"""Compiled inner loop of a guidance step (optional; needs numba).

One guidance step holds the command for ``control_steps`` maneuvering-control steps,
each integrated by ``physics_steps`` RK4 steps, and tracks the closest distances at
every control step. :meth:`FleetSimulation.step` runs that loop in numpy over the whole
batch; this module compiles the same loop with numba, per episode and vessel, from the
*same* elementwise functions (:func:`~usv_formation_env.dynamics.vessel_rk4`,
:func:`~usv_formation_env.control.course_speed_control`,
:func:`~usv_formation_env.obstacles.segment_offset`): only the loops are written here,
no physics or control law. Importing this module imports numba; the core imports it
only when a simulation uses ``backend="numba"`` (or ``"auto"`` with numba installed).
"""

from __future__ import annotations

import types
from collections.abc import Callable

import numba
import numpy as np

from . import control, dynamics, geometry, obstacles
from .guidance import nsb

__all__ = ["advance_kernel", "available", "nsb_kernel"]

PARALLEL_MIN_BATCH = 16
"""Batches at least this large run episodes on all cores (numba prange)."""


def available() -> bool:
    """True: this module imported, so numba is installed."""
    return True


def _select_scalar(condition, if_true, if_false):
    return if_true if condition else if_false


_jit = numba.njit(cache=True, fastmath=False, inline="always")


def _compile(func: Callable, **replace: Callable) -> Callable:
    """numba-compile ``func`` with some of its global names bound to compiled functions."""
    scope = dict(func.__globals__)
    scope.update(replace)
    clone = types.FunctionType(func.__code__, scope, func.__name__, func.__defaults__, func.__closure__)
    clone.__qualname__ = func.__qualname__
    clone.__module__ = func.__module__
    return _jit(clone)


_select = _jit(_select_scalar)
_wrap = _compile(geometry.wrap_angle)
_derivative = _compile(dynamics.vessel_derivative)
_rk4 = _compile(dynamics.vessel_rk4, vessel_derivative=_derivative)
_control = _compile(control.course_speed_control, select=_select, wrap_angle=_wrap)
_offset = _compile(obstacles.segment_offset, select=_select)
_project = _compile(nsb.project)
_sequential = _compile(nsb.sequential_level, select=_select)
_augmented = _compile(nsb.augmented_level, select=_select, project=_project)
_pinv2 = _compile(geometry.pinv_sym2_entries, select=_select)

_UNIT_EPS = 1e-9  # as geometry.unit_or_default: a shorter offset maps to north
_GROUP_OFFSET = nsb._GROUP_OFFSET


def _advance_loop(
    eta, nu, surge_int, yaw_int, course_cmd, command, thrust, coef, gains, current,
    segments, orientation, valid, control_steps, physics_steps, dt, control_dt,
    tau_sq, min_ves, min_obs,
):  # fmt: skip
    batch, n = eta.shape[0], eta.shape[1]
    num_obs, num_seg = segments.shape[1], segments.shape[2]
    for b in numba.prange(batch):
        w_n = current[b, 0]
        w_e = current[b, 1]
        for _ in range(control_steps):
            for i in range(n):
                if thrust:
                    tau1 = command[b, i, 0]
                    tau3 = command[b, i, 1]
                else:
                    tau1, tau3, s_int, y_int, c_cmd = _control(
                        gains, eta[b, i, 2], nu[b, i, 0], nu[b, i, 1], nu[b, i, 2], command[b, i, 0], command[b, i, 1],
                        surge_int[b, i], yaw_int[b, i], course_cmd[b, i], control_dt,
                    )  # fmt: skip
                    surge_int[b, i] = s_int
                    yaw_int[b, i] = y_int
                    course_cmd[b, i] = c_cmd
                tau_sq[b, i, 0] += tau1 * tau1
                tau_sq[b, i, 1] += tau3 * tau3
                x0, x1, x2 = eta[b, i, 0], eta[b, i, 1], eta[b, i, 2]
                x3, x4, x5 = nu[b, i, 0], nu[b, i, 1], nu[b, i, 2]
                for _p in range(physics_steps):
                    x0, x1, x2, x3, x4, x5 = _rk4(coef, x0, x1, x2, x3, x4, x5, tau1, tau3, w_n, w_e, dt)
                eta[b, i, 0], eta[b, i, 1], eta[b, i, 2] = x0, x1, x2
                nu[b, i, 0], nu[b, i, 1], nu[b, i, 2] = x3, x4, x5
            for i in range(n):
                for j in range(i + 1, n):
                    dist = np.hypot(eta[b, i, 0] - eta[b, j, 0], eta[b, i, 1] - eta[b, j, 1])
                    if dist < min_ves[b, i, j]:
                        min_ves[b, i, j] = dist
                        min_ves[b, j, i] = dist
                for o in range(num_obs):
                    if not valid[b, o]:
                        continue
                    best = np.inf
                    inside = orientation[b, o] != 0.0
                    for k in range(num_seg):
                        d_n, d_e, cross = _offset(
                            eta[b, i, 0], eta[b, i, 1], segments[b, o, k, 0, 0], segments[b, o, k, 0, 1],
                            segments[b, o, k, 1, 0], segments[b, o, k, 1, 1],
                        )  # fmt: skip
                        best = min(best, d_n * d_n + d_e * d_e)
                        if cross * orientation[b, o] <= 0.0:
                            inside = False
                    dist = np.sqrt(best)
                    if inside:
                        dist = -dist
                    if dist < min_obs[b, i, o]:
                        min_obs[b, i, o] = dist


_serial = numba.njit(cache=True)(_advance_loop)
_parallel = numba.njit(cache=True, parallel=True)(_advance_loop)


def advance_kernel(
    eta: np.ndarray,
    nu: np.ndarray,
    surge_int: np.ndarray,
    yaw_int: np.ndarray,
    course_cmd: np.ndarray,
    command: np.ndarray,
    thrust: bool,
    coef: tuple[float, ...],
    gains: tuple[float, ...],
    current: np.ndarray,
    segments: np.ndarray,
    orientation: np.ndarray,
    valid: np.ndarray,
    control_steps: int,
    physics_steps: int,
    dt: float,
    control_dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Advance the arrays in place over one guidance step; returns (tau_sq_sum, min_ves, min_obs).

    Shapes as in :class:`~usv_formation_env.simulation.FleetState` and
    :class:`~usv_formation_env.obstacles.ObstacleField`; every array must be C-contiguous
    float64 (bool for ``valid``) and is modified in place.
    """
    batch, n = eta.shape[:2]
    tau_sq = np.zeros((batch, n, 2))
    min_ves = np.full((batch, n, n), np.inf)
    min_obs = np.full((batch, n, segments.shape[1]), np.inf)
    loop = _parallel if batch >= PARALLEL_MIN_BATCH else _serial
    loop(
        eta, nu, surge_int, yaw_int, course_cmd, command, thrust, coef, gains, current,
        segments, orientation, valid, control_steps, physics_steps, dt, control_dt,
        tau_sq, min_ves, min_obs,
    )  # fmt: skip
    return tau_sq, min_ves, min_obs


def _nsb_loop(
    positions, offsets, sigma_bd, sigma_dot_bd, segments, orientation, valid, params, num_levels,
    velocity, v_b, v_f, active, distance, r_hat, point, is_vessel, source, dropped, error,
):  # fmt: skip
    safe, lam_b, lam_f, lam_o, factor, literal, set_based, augmented = params
    batch, n = positions.shape[0], positions.shape[1]
    num_obs, num_seg = segments.shape[1], segments.shape[2]
    num_cand = num_obs + n
    for b in numba.prange(batch):
        cand_d = np.empty(num_cand)
        cand_rn = np.empty(num_cand)
        cand_re = np.empty(num_cand)
        cand_pn = np.empty(num_cand)
        cand_pe = np.empty(num_cand)
        cand_key = np.empty(num_cand)
        taken = np.zeros(num_cand, dtype=np.bool_)
        null = np.empty((n, 3))
        acc = np.zeros((n, 2))
        # Eq. (9) and eq. (12) in closed form.
        mean_n = 0.0
        mean_e = 0.0
        for i in range(n):
            mean_n += positions[b, i, 0]
            mean_e += positions[b, i, 1]
        mean_n /= n
        mean_e /= n
        v_b[b, 0] = sigma_dot_bd[b, 0] + lam_b * (sigma_bd[b, 0] - mean_n)
        v_b[b, 1] = sigma_dot_bd[b, 1] + lam_b * (sigma_bd[b, 1] - mean_e)
        err_n = 0.0
        err_e = 0.0
        for i in range(n):
            err_n += offsets[b, i, 0] - (positions[b, i, 0] - mean_n)
            err_e += offsets[b, i, 1] - (positions[b, i, 1] - mean_e)
        err_n /= n
        err_e /= n
        for i in range(n):
            v_f[b, i, 0] = lam_f * (offsets[b, i, 0] - (positions[b, i, 0] - mean_n) - err_n)
            v_f[b, i, 1] = lam_f * (offsets[b, i, 1] - (positions[b, i, 1] - mean_e) - err_e)
        for i in range(n):
            p_n = positions[b, i, 0]
            p_e = positions[b, i, 1]
            nom_n = v_b[b, 0] + v_f[b, i, 0]
            nom_e = v_b[b, 1] + v_f[b, i, 1]
            # Candidates: the closest point of every obstacle, then every other vessel.
            for o in range(num_obs):
                best = np.inf
                off_n = 0.0
                off_e = 0.0
                inside = orientation[b, o] != 0.0
                for k in range(num_seg):
                    d_n, d_e, cross = _offset(
                        p_n,
                        p_e,
                        segments[b, o, k, 0, 0],
                        segments[b, o, k, 0, 1],
                        segments[b, o, k, 1, 0],
                        segments[b, o, k, 1, 1],
                    )
                    d2 = d_n * d_n + d_e * d_e
                    if d2 < best:
                        best, off_n, off_e = d2, d_n, d_e
                    if cross * orientation[b, o] <= 0.0:
                        inside = False
                norm = np.sqrt(off_n * off_n + off_e * off_e)
                rn, re = (off_n / norm, off_e / norm) if norm > _UNIT_EPS else (1.0, 0.0)
                cand_pn[o] = p_n - off_n
                cand_pe[o] = p_e - off_e
                if inside:
                    norm, rn, re = -norm, -rn, -re
                cand_d[o] = norm if valid[b, o] else np.inf
                cand_rn[o] = rn
                cand_re[o] = re
            for j in range(n):
                c = num_obs + j
                rel_n = p_n - positions[b, j, 0]
                rel_e = p_e - positions[b, j, 1]
                norm = np.sqrt(rel_n * rel_n + rel_e * rel_e)
                cand_rn[c], cand_re[c] = (rel_n / norm, rel_e / norm) if norm > _UNIT_EPS else (1.0, 0.0)
                cand_d[c] = np.inf if j == i else norm
                cand_pn[c] = positions[b, j, 0]
                cand_pe[c] = positions[b, j, 1]
            closest_vessel = np.inf
            closest_obstacle = np.inf
            count = 0
            for c in range(num_cand):
                on = cand_d[c] < safe
                if set_based and on:
                    on = cand_rn[c] * nom_n + cand_re[c] * nom_e < 0.0
                if on:
                    count += 1
                    if c >= num_obs:
                        closest_vessel = min(closest_vessel, cand_d[c])
                    else:
                        closest_obstacle = min(closest_obstacle, cand_d[c])
                    cand_key[c] = cand_d[c]
                else:
                    cand_key[c] = np.inf
            vessels_first = closest_vessel > factor * closest_obstacle
            for c in range(num_cand):
                if cand_key[c] < np.inf:
                    if not literal:
                        if c >= num_obs:
                            cand_key[c] = factor * cand_d[c]
                    elif (c >= num_obs) != vessels_first:
                        cand_key[c] = cand_d[c] + _GROUP_OFFSET
                taken[c] = False
            # The num_levels smallest keys, ties to the lower index (a stable sort).
            chosen = 0
            for level in range(num_levels):
                pick = -1
                best = np.inf
                for c in range(num_cand):
                    if not taken[c] and cand_key[c] < best:
                        best = cand_key[c]
                        pick = c
                if pick < 0:
                    active[b, i, level] = False
                    distance[b, i, level] = np.inf
                    r_hat[b, i, level, 0] = 0.0
                    r_hat[b, i, level, 1] = 0.0
                    point[b, i, level, 0] = p_n
                    point[b, i, level, 1] = p_e
                    is_vessel[b, i, level] = False
                    source[b, i, level] = -1
                else:
                    taken[pick] = True
                    chosen += 1
                    active[b, i, level] = True
                    distance[b, i, level] = cand_d[pick]
                    r_hat[b, i, level, 0] = cand_rn[pick]
                    r_hat[b, i, level, 1] = cand_re[pick]
                    point[b, i, level, 0] = cand_pn[pick]
                    point[b, i, level, 1] = cand_pe[pick]
                    is_vessel[b, i, level] = pick >= num_obs
                    source[b, i, level] = pick
            dropped[b, i] = count - chosen
            worst = 0.0
            for level in range(num_levels):
                if active[b, i, level]:
                    worst = max(worst, safe - distance[b, i, level])
            error[b, i] = worst
            # Composition (the elementwise levels of guidance.nsb).
            if not augmented:
                x_n, x_e = nom_n, nom_e
                for level in range(num_levels - 1, -1, -1):
                    on = active[b, i, level]
                    gain = lam_o * (safe - distance[b, i, level]) if on else lam_o * safe
                    x_n, x_e = _sequential(x_n, x_e, r_hat[b, i, level, 0], r_hat[b, i, level, 1], gain, on)
                velocity[b, i, 0] = x_n
                velocity[b, i, 1] = x_e
            else:
                a_n, a_e, p00, p01, p11 = 0.0, 0.0, 1.0, 0.0, 1.0
                for level in range(num_levels):
                    on = active[b, i, level]
                    gain = lam_o * (safe - distance[b, i, level]) if on else lam_o * safe
                    a_n, a_e, p00, p01, p11 = _augmented(
                        a_n, a_e, p00, p01, p11, r_hat[b, i, level, 0], r_hat[b, i, level, 1], gain, on
                    )
                acc[i, 0] = a_n
                acc[i, 1] = a_e
                null[i, 0] = p00
                null[i, 1] = p01
                null[i, 2] = p11
        if augmented:
            s00 = 0.0
            s01 = 0.0
            s11 = 0.0
            sf_n = 0.0
            sf_e = 0.0
            for i in range(n):
                s00 += null[i, 0]
                s01 += null[i, 1]
                s11 += null[i, 2]
                f_n, f_e = _project(null[i, 0], null[i, 1], null[i, 2], v_f[b, i, 0], v_f[b, i, 1])
                sf_n += f_n
                sf_e += f_e
            i00, i01, i11 = _pinv2(s00, s01, s11, 1e-9)
            c_n, c_e = _project(i00, i01, i11, sf_n, sf_e)
            for i in range(n):
                f_n, f_e = _project(null[i, 0], null[i, 1], null[i, 2], v_f[b, i, 0], v_f[b, i, 1])
                cb_n, cb_e = _project(null[i, 0], null[i, 1], null[i, 2], c_n, c_e)
                vb_n, vb_e = _project(null[i, 0], null[i, 1], null[i, 2], v_b[b, 0], v_b[b, 1])
                velocity[b, i, 0] = acc[i, 0] + vb_n + f_n - cb_n
                velocity[b, i, 1] = acc[i, 1] + vb_e + f_e - cb_e


_nsb_serial = numba.njit(cache=True)(_nsb_loop)
_nsb_parallel = numba.njit(cache=True, parallel=True)(_nsb_loop)


def nsb_kernel(
    params: tuple,
    num_levels: int,
    positions: np.ndarray,
    offsets: np.ndarray,
    sigma_bd: np.ndarray,
    sigma_dot_bd: np.ndarray,
    segments: np.ndarray,
    orientation: np.ndarray,
    valid: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """NSB command and obstacle tasks, compiled (the loops of :func:`~usv_formation_env.guidance.nsb.nsb_velocity`).

    ``params`` = (safe_distance, lambda_b, lambda_f, lambda_o, vessel_priority_factor,
    literal rule, set-based activation, augmented projection). Returns (velocity, v_b,
    v_f, active, distance, r_hat, point, is_vessel, source, dropped, obstacle_error).
    """
    batch, n = positions.shape[:2]
    velocity = np.empty((batch, n, 2))
    v_b = np.empty((batch, 2))
    v_f = np.empty((batch, n, 2))
    active = np.empty((batch, n, num_levels), dtype=np.bool_)
    distance = np.empty((batch, n, num_levels))
    r_hat = np.empty((batch, n, num_levels, 2))
    point = np.empty((batch, n, num_levels, 2))
    is_vessel = np.empty((batch, n, num_levels), dtype=np.bool_)
    source = np.empty((batch, n, num_levels), dtype=np.int64)
    dropped = np.empty((batch, n), dtype=np.int64)
    error = np.empty((batch, n))
    loop = _nsb_parallel if batch >= PARALLEL_MIN_BATCH else _nsb_serial
    loop(
        positions, offsets, sigma_bd, sigma_dot_bd, segments, orientation, valid, params, num_levels,
        velocity, v_b, v_f, active, distance, r_hat, point, is_vessel, source, dropped, error,
    )  # fmt: skip
    return velocity, v_b, v_f, active, distance, r_hat, point, is_vessel, source, dropped, error
