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

__all__ = ["advance_kernel", "available"]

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
