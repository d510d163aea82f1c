"""The step compiled with numba (optional): :class:`NumbaBackend`, four loops over episodes and vessels.

:class:`~usv_formation_env.backend.NumpyBackend` runs the step broadcast over the whole
batch; this module compiles the same step, per episode and per vessel, from the *same*
elementwise functions, called with scalars. The loops hold only the iteration, the
work arrays and the sums over vessels; every formula is the one of its module:

- ``_advance_loop`` (one guidance step: ``control_steps`` maneuvering-control steps,
  each integrated by ``physics_steps`` RK4 steps, and the closest distances at every
  control step): :func:`~usv_formation_env.dynamics.vessel_rk4`,
  :func:`~usv_formation_env.control.course_speed_control`,
  :func:`~usv_formation_env.obstacles.segment_offset`;
- ``_nsb_loop``: the task velocities, candidate activity, priority key, task levels and
  compositions of :mod:`usv_formation_env.guidance.nsb`, the candidates of
  :func:`~usv_formation_env.obstacles.obstacle_candidate` and
  :func:`~usv_formation_env.obstacles.vessel_candidate`, and the nearest-k selection of
  :func:`~usv_formation_env.geometry.k_smallest` by its rule
  :func:`~usv_formation_env.geometry.precedes` (``_k_smallest``: one insertion pass over
  a row, no allocation, where numpy ranks the whole batch at once);
- ``_observation_loop``: :func:`~usv_formation_env.observation.own_fields`,
  :func:`~usv_formation_env.observation.vessel_fields` and
  :func:`~usv_formation_env.observation.obstacle_fields`, placed by
  :func:`~usv_formation_env.observation.observation_offsets`, the nearest ones chosen by
  the same ``_k_smallest`` over the same candidates as the NSB loop;
- ``_score_loop``: the contact rule, onset, shortfall, effort and tally step of
  :mod:`usv_formation_env.metrics` and the weighted terms of
  :func:`~usv_formation_env.reward.weighted_terms`.

Two pieces are written as loops here because numpy writes them as array reductions:
the closest segment of an obstacle (``_obstacle_offset``, the ``argmin`` of
:func:`~usv_formation_env.obstacles.closest_obstacle_points`) and the closest approaches
of a step (tracked as squared distances, the square root taken once). Sums over vessels
run in vessel order, so the two backends agree to round-off, not bit for bit.

Two choices make the loops fast:

- the trigonometry of the dynamics and the controller is bound to
  :mod:`usv_formation_env.vecmath` (arithmetic, not C library calls), and each
  episode's vessels are held column-wise in a small work array, so that the loops over
  vessels compile to SIMD instructions (``tests/test_vecmath.py`` checks that no libm
  call is left in the advance loop);
- batches of at least :data:`PARALLEL_MIN_BATCH` episodes run on all cores: numba's prange over one chunk
  of episodes per thread, each chunk run by the serial loop (:func:`_loop_pair`).

Importing this module imports numba; the core imports it only when a simulation uses
``backend="numba"`` (or ``"auto"`` with numba installed).
"""

from __future__ import annotations

import functools
import hashlib
import sys
import types
from collections.abc import Callable, Iterable
from pathlib import Path

import numba
import numpy as np
from numba.np.unsafe.ndarray import to_fixed_tuple

from . import control, dynamics, faults, geometry, metrics, observation, obstacles, reward, vecmath
from .backend import NumpyBackend
from .config import ControllerConfig, VesselConfig
from .guidance import nsb, saturation

__all__ = ["PARALLEL_MIN_BATCH", "NumbaBackend"]

PARALLEL_MIN_BATCH = 16
"""Batches at least this large run episodes on all cores (numba prange)."""


def _select_scalar(condition, if_true, if_false):
    return if_true if condition else if_false


# error_model="numpy": a float division by zero gives inf or nan, as in the numpy backend (and as
# numba's parallel loops do anyway), rather than raising; it also lets the serial loops vectorise.
_jit = numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")


def source_fingerprint(files: Iterable[Path]) -> str:
    """A short hash of the bytes of ``files``."""
    digest = hashlib.sha256()
    for path in files:
        digest.update(Path(path).read_bytes())
    return digest.hexdigest()[:16]


INLINED_SOURCES = tuple(
    Path(module.__file__)
    for module in (
        sys.modules[__name__],
        control,
        dynamics,
        geometry,
        metrics,
        nsb,
        observation,
        obstacles,
        reward,
        saturation,
        vecmath,
    )
)
"""This module and every module whose functions the compiled loops inline."""
SOURCE_FINGERPRINT = source_fingerprint(INLINED_SOURCES)
"""Part of every compiled loop's cache stamp (see :func:`_loop_pair`)."""


def _in_chunks(chunks, *args):
    """The parallel version of a loop (bound to ``_SERIAL_LOOP`` by :func:`_loop_pair`), called with the serial loop's
    arguments after ``chunks``: its episodes ``first`` to ``last - 1`` (the last two arguments) split into ``chunks``
    chunks (one per thread), each run by the serial loop. ``chunks`` is an argument: calling
    ``numba.get_num_threads`` here would make the compiled function uncacheable (it reads a pointer of the threading
    layer)."""
    loop_args, first, count = args[:-2], args[-2], args[-1] - args[-2]
    for c in numba.prange(chunks):
        _SERIAL_LOOP(*loop_args, first + count * c // chunks, first + count * (c + 1) // chunks)  # noqa: F821


def _loop_pair(loop: Callable) -> tuple[Callable, Callable]:
    """The serial and the parallel compiled versions of ``loop``, cached on disk.

    ``loop`` runs the episodes ``first`` to ``last - 1`` (its last two arguments). The serial
    version is ``loop`` compiled; the parallel version (:func:`_in_chunks`, numba's prange over
    one chunk of episodes per thread) calls the serial one on each chunk, so that the loop's
    body is compiled once and every chunk runs the serial loop's code: compiling the body again
    inside a prange took about three times the CPU of the serial compile (188 s of CPU for the
    four loops against 51 s; an empty cache, one numba thread, 2026-12-17 beside two trainings;
    29 s for the four chunked versions).

    Two pitfalls of numba's cache are avoided here (``tests/test_kernels.py`` checks both,
    as they rely on private attributes of numba's cache):

    - The cache is keyed by the function's name, line, bytecode and argument types, not by
      the compile options or the globals: the four parallel versions, copies of one function,
      would share entries. Each is compiled from a copy with its own name (the loop's, with
      ``_parallel``).
    - numba invalidates a cached function when its own source file changes, not when a
      function it inlines (or, for a parallel version, the serial loop it calls) changes:
      after an edit of, say, ``dynamics.py`` it would load the loop compiled from the old
      physics. Adding :data:`SOURCE_FINGERPRINT` to the stamp that numba compares on loading
      makes an edit of any inlined module recompile.
    """
    options = {"cache": True, "error_model": "numpy"}  # as _jit
    serial = numba.njit(**options)(loop)
    parallel_copy = types.FunctionType(
        _in_chunks.__code__, {**_in_chunks.__globals__, "_SERIAL_LOOP": serial}, loop.__name__ + "_parallel"
    )
    parallel_copy.__qualname__ = loop.__qualname__ + "_parallel"
    pair = serial, numba.njit(parallel=True, **options)(parallel_copy)
    for dispatcher in pair:
        # Private numba attributes: with a numba that lacks them the loops still work, with
        # numba's own (weaker) invalidation, and tests/test_kernels.py fails to say so.
        cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
        if cache_file is not None and hasattr(cache_file, "_source_stamp"):
            cache_file._source_stamp = (cache_file._source_stamp, SOURCE_FINGERPRINT)
    return pair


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
_sin_cos = _compile(vecmath.sin_cos)
_sin = _compile(vecmath.sin, sin_cos=_sin_cos)
_cos = _compile(vecmath.cos, sin_cos=_sin_cos)
_arctan2 = _compile(vecmath.arctan2, select=_select)
_hypot = _compile(vecmath.hypot)
_derivative = _compile(dynamics.vessel_derivative, cos=_cos, sin=_sin)
_rk4 = _compile(dynamics.vessel_rk4, vessel_derivative=_derivative)
_control = _compile(
    control.course_speed_control, select=_select, wrap_angle=_wrap, cos=_cos, sin=_sin, arctan2=_arctan2, hypot=_hypot
)
_offset = _compile(obstacles.segment_offset, select=_select)
_project = _compile(nsb.project)


@_jit
def _obstacle_offset(p_n, p_e, segments, orientation, b, o):
    """Offset of p from the closest point of obstacle o of episode b, and whether p is inside it.

    The loop of :func:`~usv_formation_env.obstacles.closest_obstacle_points` for one
    vessel and one obstacle: the first closest segment wins ties, as ``np.argmin`` does;
    inside means every edge of a convex polygon sees p on its inner side.
    """
    best = np.inf
    off_n = 0.0
    off_e = 0.0
    inside = orientation[b, o] != 0.0
    for k in range(segments.shape[2]):
        seg = segments[b, o, k]
        d_n, d_e, cross = _offset(p_n, p_e, seg[0, 0], seg[0, 1], seg[1, 0], seg[1, 1])
        d2 = d_n * d_n + d_e * d_e
        if d2 < best:
            best, off_n, off_e = d2, d_n, d_e
        if cross * orientation[b, o] <= 0.0:
            inside = False
    return off_n, off_e, inside


_sequential = _compile(nsb.sequential_level, select=_select)
_augmented = _compile(nsb.augmented_level, select=_select, project=_project)
_augmented_projections = _compile(nsb.augmented_projections, project=_project)
_augmented_command = _compile(nsb.augmented_command, augmented_projections=_augmented_projections)
_fit_scale = _compile(saturation.fit_scale, select=_select)
_add_within_limit = _compile(saturation.add_within_limit, select=_select, fit_scale=_fit_scale)
_keep_if_fits = _compile(saturation.keep_if_fits, select=_select)
_pinv2 = _compile(geometry.pinv_sym2_entries, select=_select)
_norm = _compile(geometry.norm_entries)
_unit = _compile(geometry.unit_entries, select=_select, norm_entries=_norm)
_barycenter_task = _compile(nsb.barycenter_task_velocity)
_slot_error = _compile(nsb.slot_error)
_formation_task = _compile(nsb.formation_task_velocity)
_candidate_active = _compile(nsb.candidate_active)
_vessels_first = _compile(nsb.vessels_come_first)
_priority_key = _compile(nsb.priority_key, select=_select)
_later_precedes = _compile(geometry.later_precedes)
_task_level = _compile(nsb.task_level, select=_select)
_obstacle_gain = _compile(nsb.obstacle_gain, select=_select)
_obstacle_task_error = _compile(nsb.obstacle_task_error, select=_select)
_signed_distance = _compile(obstacles.signed_distance, select=_select)
_obstacle_candidate = _compile(obstacles.obstacle_candidate, select=_select, unit_entries=_unit, signed_distance=_signed_distance)
_vessel_candidate = _compile(obstacles.vessel_candidate, select=_select, unit_entries=_unit)

# Rows of a candidate work array (one column per obstacle, then per other vessel).
_CAND_D, _CAND_RN, _CAND_RE, _CAND_PN, _CAND_PE, _CAND_KEY = range(6)
_CAND_ROWS = 6


@_jit
def _k_smallest(keys, k, order):
    """:func:`~usv_formation_env.geometry.k_smallest` of one row of keys into ``order``; returns how many (min(k, len)).

    One pass over the row keeps the first places sorted by
    :func:`~usv_formation_env.geometry.precedes` (an insertion into them where a key
    precedes the last one kept): the same order as numpy's ranks, without allocating.
    The pass meets each candidate after every one it keeps, so the rule reduces to
    :func:`~usv_formation_env.geometry.later_precedes`.
    """
    limit = min(k, keys.shape[0])
    count = 0
    for c in range(keys.shape[0]):
        key = keys[c]
        if count < limit:
            place = count
            count += 1
        elif limit > 0 and _later_precedes(key, keys[order[limit - 1]]):
            place = limit - 1
        else:
            continue
        while place > 0 and _later_precedes(key, keys[order[place - 1]]):
            order[place] = order[place - 1]
            place -= 1
        order[place] = c
    return count


@_jit
def _fleet_mean(positions, b):
    """Barycenter (north, east) of episode b of positions (B, n, >= 2), m: summed in vessel order, divided by n."""
    n = positions.shape[1]
    mean_n = 0.0
    mean_e = 0.0
    for i in range(n):
        mean_n += positions[b, i, 0]
        mean_e += positions[b, i, 1]
    return mean_n / n, mean_e / n


@_jit
def _obstacle_candidates(p_n, p_e, segments, orientation, valid, b, cand, directions):
    """Columns 0..O-1 of the candidate work array ``cand`` for a vessel at p: the obstacles of episode b.

    Each column holds what :func:`~usv_formation_env.obstacles.closest_obstacle_points`
    gives for that obstacle (:func:`~usv_formation_env.obstacles.obstacle_candidate`);
    the unit vectors (rows ``_CAND_RN``, ``_CAND_RE``) only where ``directions`` asks
    for them (the observation needs the points and distances alone).
    """
    for o in range(segments.shape[1]):
        off_n, off_e, inside = _obstacle_offset(p_n, p_e, segments, orientation, b, o)
        if directions:
            cand[_CAND_RN, o], cand[_CAND_RE, o], cand[_CAND_D, o] = _obstacle_candidate(off_n, off_e, inside, valid[b, o])
        else:
            cand[_CAND_D, o] = _signed_distance(_norm(off_n, off_e), inside, valid[b, o])
        cand[_CAND_PN, o] = p_n - off_n
        cand[_CAND_PE, o] = p_e - off_e


# Parameter tuples travel as float64 arrays (numba unboxes a tuple of floats about 30 times
# slower than an array) and become tuples again inside the compiled loops; their lengths
# come from the definitions of the tuples.
NUM_COEFFICIENTS = len(dynamics.VesselModel.from_config(VesselConfig()).coefficients)
NUM_GAINS = len(control.controller_gains(ControllerConfig()))
# Positions of the NsbParameters fields in its array (a namedtuple cannot be built inside a parallel loop).
_SAFE_DISTANCE, _LAMBDA_B, _LAMBDA_F, _LAMBDA_O, _PRIORITY_FACTOR, _LITERAL_RULE, _SET_BASED, _AUGMENTED, _MAX_SPEED = (
    nsb.NsbParameters._fields.index(name)
    for name in (
        "safe_distance", "lambda_b", "lambda_f", "lambda_o", "vessel_priority_factor", "literal_rule", "set_based",
        "augmented", "max_speed",
    )
)  # fmt: skip


# Rows of the per-episode work array of _advance_loop (one column per vessel).
_N, _E, _PSI, _U, _V, _R, _SURGE_INT, _YAW_INT, _COURSE, _CMD_N, _CMD_E, _TAU1, _TAU3, _TAU1_SQ, _TAU3_SQ = range(15)
_WORK_ROWS = 15


def _advance_loop(
    eta, nu, surge_int, yaw_int, course_cmd, command, thrust, coef_array, gains_array, current,
    segments, orientation, valid, control_steps, physics_steps, dt, control_dt, limited, tau_limit,
    tau_sq, min_ves, min_obs, first, last,
):  # fmt: skip
    n = eta.shape[1]
    num_obs = segments.shape[1]
    coef = to_fixed_tuple(coef_array, NUM_COEFFICIENTS)
    gains = to_fixed_tuple(gains_array, NUM_GAINS)
    # The work arrays are allocated once per call (per chunk of episodes), not per episode.
    # One row per quantity, one column per vessel: each loop over the vessels below
    # reads and writes consecutive memory, runs the same branch-free arithmetic (the
    # trigonometry of usv_formation_env.vecmath) and compiles to SIMD instructions.
    x = np.empty((_WORK_ROWS, n))
    ves_sq = np.empty((n, n))
    obs_sq = np.empty((n, num_obs))
    for b in range(first, last):
        w_n = current[b, 0]
        w_e = current[b, 1]
        for i in range(n):
            x[_N, i], x[_E, i], x[_PSI, i] = eta[b, i, 0], eta[b, i, 1], eta[b, i, 2]
            x[_U, i], x[_V, i], x[_R, i] = nu[b, i, 0], nu[b, i, 1], nu[b, i, 2]
            x[_SURGE_INT, i], x[_YAW_INT, i], x[_COURSE, i] = surge_int[b, i], yaw_int[b, i], course_cmd[b, i]
            x[_CMD_N, i], x[_CMD_E, i] = command[b, i, 0], command[b, i, 1]
            x[_TAU1_SQ, i] = 0.0
            x[_TAU3_SQ, i] = 0.0
        # Closest approaches, tracked as (signed) squared distances: the square root of the
        # smallest square is the smallest distance, taken once per guidance step.
        ves_sq[:] = np.inf
        obs_sq[:] = np.inf
        for _ in range(control_steps):
            if thrust:  # the command rows hold [tau1, tau3] and bypass the controller
                for i in range(n):
                    x[_TAU1, i] = x[_CMD_N, i]
                    x[_TAU3, i] = x[_CMD_E, i]
            else:
                for i in range(n):
                    x[_TAU1, i], x[_TAU3, i], x[_SURGE_INT, i], x[_YAW_INT, i], x[_COURSE, i] = _control(
                        gains, x[_PSI, i], x[_U, i], x[_V, i], x[_R, i], x[_CMD_N, i], x[_CMD_E, i],
                        x[_SURGE_INT, i], x[_YAW_INT, i], x[_COURSE, i], control_dt,
                    )  # fmt: skip
            if limited:  # per-vessel actuator limits of the fault models, as the numpy backend clips them
                for i in range(n):
                    x[_TAU1, i] = min(max(x[_TAU1, i], -tau_limit[b, i, 0]), tau_limit[b, i, 0])
                    x[_TAU3, i] = min(max(x[_TAU3, i], -tau_limit[b, i, 1]), tau_limit[b, i, 1])
            for i in range(n):
                x[_TAU1_SQ, i] += x[_TAU1, i] * x[_TAU1, i]
                x[_TAU3_SQ, i] += x[_TAU3, i] * x[_TAU3, i]
            for _p in range(physics_steps):
                for i in range(n):
                    x[_N, i], x[_E, i], x[_PSI, i], x[_U, i], x[_V, i], x[_R, i] = _rk4(
                        coef, x[_N, i], x[_E, i], x[_PSI, i], x[_U, i], x[_V, i], x[_R, i],
                        x[_TAU1, i], x[_TAU3, i], w_n, w_e, dt,
                    )  # fmt: skip
            for i in range(n):
                for j in range(n):
                    d_n = x[_N, j] - x[_N, i]
                    d_e = x[_E, j] - x[_E, i]
                    dist_sq = d_n * d_n + d_e * d_e
                    ves_sq[i, j] = dist_sq if dist_sq < ves_sq[i, j] else ves_sq[i, j]
                for o in range(num_obs):
                    if valid[b, o]:
                        off_n, off_e, inside = _obstacle_offset(x[_N, i], x[_E, i], segments, orientation, b, o)
                        dist_sq = off_n * off_n + off_e * off_e
                        if inside:
                            dist_sq = -dist_sq
                        if dist_sq < obs_sq[i, o]:
                            obs_sq[i, o] = dist_sq
        for i in range(n):
            eta[b, i, 0], eta[b, i, 1], eta[b, i, 2] = x[_N, i], x[_E, i], x[_PSI, i]
            nu[b, i, 0], nu[b, i, 1], nu[b, i, 2] = x[_U, i], x[_V, i], x[_R, i]
            surge_int[b, i], yaw_int[b, i], course_cmd[b, i] = x[_SURGE_INT, i], x[_YAW_INT, i], x[_COURSE, i]
            tau_sq[b, i, 0] = x[_TAU1_SQ, i]
            tau_sq[b, i, 1] = x[_TAU3_SQ, i]
            for j in range(n):
                min_ves[b, i, j] = np.inf if j == i else np.sqrt(ves_sq[i, j])
            for o in range(num_obs):
                d_sq = obs_sq[i, o]
                min_obs[b, i, o] = -np.sqrt(-d_sq) if d_sq < 0.0 else np.sqrt(d_sq)


_serial, _parallel = _loop_pair(_advance_loop)


@_jit
def _limited_command(comp, rows, max_speed):
    """Row 0 of ``comp``, the command (m/s), saturated at ``max_speed`` by the priority of rows 1 to rows - 1.

    The loop of :func:`~usv_formation_env.guidance.saturation.limit_speed` over the
    components, highest priority first; ``rows`` 1 (no components): the command itself.
    """
    if rows == 1:
        return comp[0, 0], comp[0, 1]
    acc_n, acc_e, left = 0.0, 0.0, True
    for row in range(1, rows):
        acc_n, acc_e, left = _add_within_limit(acc_n, acc_e, left, comp[row, 0], comp[row, 1], max_speed)
    return _keep_if_fits(comp[0, 0], comp[0, 1], acc_n, acc_e, max_speed)


def _nsb_loop(
    positions, offsets, sigma_bd, sigma_dot_bd, segments, orientation, valid, params, num_levels,
    velocity, v_b, v_f, active, distance, r_hat, point, is_vessel, source, dropped, error, first, last,
):  # fmt: skip
    safe = params[_SAFE_DISTANCE]
    lambda_b, lambda_f, lambda_o = params[_LAMBDA_B], params[_LAMBDA_F], params[_LAMBDA_O]
    factor = params[_PRIORITY_FACTOR]
    literal = params[_LITERAL_RULE] > 0.5
    set_based = params[_SET_BASED] > 0.5
    augmented = params[_AUGMENTED] > 0.5
    max_speed = params[_MAX_SPEED]
    limited = max_speed < np.inf
    n = positions.shape[1]
    num_obs = segments.shape[1]
    num_cand = num_obs + n
    # The work arrays are allocated once per call (per chunk of episodes), not per episode.
    cand = np.empty((_CAND_ROWS, num_cand))
    cand_on = np.empty(num_cand, dtype=np.bool_)
    order = np.empty(num_cand, dtype=np.int64)
    null = np.empty((n, 3))
    acc = np.empty((n, 2))
    comp = np.empty((num_levels + 3, 2))
    levels = np.empty((n if limited and augmented else 0, num_levels, 2))  # the augmented levels' own components
    for b in range(first, last):
        acc[:] = 0.0
        mean_n, mean_e = _fleet_mean(positions, b)
        v_b[b, 0] = _barycenter_task(sigma_dot_bd[b, 0], lambda_b, sigma_bd[b, 0], mean_n)
        v_b[b, 1] = _barycenter_task(sigma_dot_bd[b, 1], lambda_b, sigma_bd[b, 1], mean_e)
        err_n = 0.0
        err_e = 0.0
        for i in range(n):
            err_n += _slot_error(offsets[b, i, 0], positions[b, i, 0], mean_n)
            err_e += _slot_error(offsets[b, i, 1], positions[b, i, 1], mean_e)
        err_n /= n
        err_e /= n
        for i in range(n):
            v_f[b, i, 0] = _formation_task(lambda_f, _slot_error(offsets[b, i, 0], positions[b, i, 0], mean_n), err_n)
            v_f[b, i, 1] = _formation_task(lambda_f, _slot_error(offsets[b, i, 1], positions[b, i, 1], mean_e), err_e)
        for i in range(n):
            p_n = positions[b, i, 0]
            p_e = positions[b, i, 1]
            nom_n = v_b[b, 0] + v_f[b, i, 0]
            nom_e = v_b[b, 1] + v_f[b, i, 1]
            # Candidates: the closest point of every obstacle, then every other vessel.
            _obstacle_candidates(p_n, p_e, segments, orientation, valid, b, cand, True)
            for j in range(n):
                c = num_obs + j
                cand[_CAND_RN, c], cand[_CAND_RE, c], cand[_CAND_D, c] = _vessel_candidate(
                    p_n, p_e, positions[b, j, 0], positions[b, j, 1], j == i
                )
                cand[_CAND_PN, c] = positions[b, j, 0]
                cand[_CAND_PE, c] = positions[b, j, 1]
            closest_vessel = np.inf
            closest_obstacle = np.inf
            count = 0
            for c in range(num_cand):
                on = _candidate_active(cand[_CAND_D, c], cand[_CAND_RN, c], cand[_CAND_RE, c], nom_n, nom_e, safe, set_based)
                cand_on[c] = on
                if on:
                    count += 1
                    if c >= num_obs:
                        closest_vessel = min(closest_vessel, cand[_CAND_D, c])
                    else:
                        closest_obstacle = min(closest_obstacle, cand[_CAND_D, c])
            vessels_first = _vessels_first(closest_vessel, closest_obstacle, factor)
            for c in range(num_cand):
                cand[_CAND_KEY, c] = _priority_key(cand[_CAND_D, c], c >= num_obs, cand_on[c], literal, factor, vessels_first)
            _k_smallest(cand[_CAND_KEY], num_levels, order)
            chosen = 0
            worst = 0.0
            for level in range(num_levels):
                pick = order[level]
                on = cand_on[pick]
                chosen += on
                active[b, i, level] = on
                (
                    distance[b, i, level], r_hat[b, i, level, 0], r_hat[b, i, level, 1], point[b, i, level, 0],
                    point[b, i, level, 1], is_vessel[b, i, level], source[b, i, level],
                ) = _task_level(
                    on, cand[_CAND_D, pick], cand[_CAND_RN, pick], cand[_CAND_RE, pick], cand[_CAND_PN, pick], cand[_CAND_PE, pick], pick >= num_obs, pick,
                    p_n, p_e,
                )  # fmt: skip
                worst = max(worst, _obstacle_task_error(safe, distance[b, i, level], on))
            dropped[b, i] = count - chosen
            error[b, i] = worst
            # Composition (the elementwise levels of guidance.nsb).
            if not augmented:
                # Rows of comp: the command, then (if limited) its components of eq. (6), highest
                # priority first: each obstacle level alone (its v_o through the levels above it),
                # v_b and v_f through every level.
                rows = num_levels + 3 if limited else 1
                for row in range(rows):
                    top = row if 0 < row <= num_levels else num_levels
                    x_n, x_e = nom_n, nom_e
                    if 0 < row <= num_levels:
                        x_n, x_e = 0.0, 0.0
                    elif row == num_levels + 1:
                        x_n, x_e = v_b[b, 0], v_b[b, 1]
                    elif row == num_levels + 2:
                        x_n, x_e = v_f[b, i, 0], v_f[b, i, 1]
                    for level in range(top - 1, -1, -1):
                        on = active[b, i, level]
                        gain = _obstacle_gain(lambda_o, safe, distance[b, i, level], on)
                        gain = gain if row == 0 or row == level + 1 else 0.0
                        x_n, x_e = _sequential(x_n, x_e, r_hat[b, i, level, 0], r_hat[b, i, level, 1], gain, on)
                    comp[row, 0], comp[row, 1] = x_n, x_e
                velocity[b, i, 0], velocity[b, i, 1] = _limited_command(comp, rows, max_speed)
            else:
                a_n, a_e, p00, p01, p11 = 0.0, 0.0, 1.0, 0.0, 1.0
                for level in range(num_levels):
                    on = active[b, i, level]
                    gain = _obstacle_gain(lambda_o, safe, distance[b, i, level], on)
                    a_n, a_e, p00, p01, p11, level_n, level_e = _augmented(
                        a_n, a_e, p00, p01, p11, r_hat[b, i, level, 0], r_hat[b, i, level, 1], gain, on
                    )
                    if limited:
                        levels[i, level, 0] = level_n
                        levels[i, level, 1] = level_e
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
            i00, i01, i11 = _pinv2(s00, s01, s11)
            c_n, c_e = _project(i00, i01, i11, sf_n, sf_e)
            for i in range(n):
                f_n, f_e = _project(null[i, 0], null[i, 1], null[i, 2], v_f[b, i, 0], v_f[b, i, 1])
                comp[0, 0], comp[0, 1] = _augmented_command(
                    acc[i, 0], acc[i, 1], null[i, 0], null[i, 1], null[i, 2], f_n, f_e, v_b[b, 0], v_b[b, 1], c_n, c_e
                )
                if limited:
                    for level in range(num_levels):
                        comp[level + 1, 0], comp[level + 1, 1] = levels[i, level, 0], levels[i, level, 1]
                    b_n, b_e, cb_n, cb_e = _augmented_projections(
                        null[i, 0], null[i, 1], null[i, 2], v_b[b, 0], v_b[b, 1], c_n, c_e
                    )
                    comp[num_levels + 1, 0], comp[num_levels + 1, 1] = b_n, b_e
                    comp[num_levels + 2, 0], comp[num_levels + 2, 1] = f_n - cb_n, f_e - cb_e
                velocity[b, i, 0], velocity[b, i, 1] = _limited_command(comp, num_levels + 3 if limited else 1, max_speed)


_nsb_serial, _nsb_parallel = _loop_pair(_nsb_loop)


# --------------------------------------------------------------------------- observations
_heading = _compile(observation.heading_frame)
_ned_vel = _compile(observation.ned_velocity)
_own_fields = _compile(observation.own_fields, heading_frame=_heading)
_vessel_fields = _compile(observation.vessel_fields, heading_frame=_heading, select=_select)
_obstacle_fields = _compile(observation.obstacle_fields, heading_frame=_heading, select=_select)
_observed = _compile(observation.observed)
_VESSEL_WIDTH = observation.VESSEL_FIELDS.width
_OBSTACLE_WIDTH = observation.OBSTACLE_FIELDS.width
# Rows of the per-episode vessel work array of _observation_loop (one column per vessel).
_COS, _SIN, _VEL_N, _VEL_E, _KEY = range(5)
_VESSEL_ROWS = 5


@_jit
def _put(out, b, i, col, fields, low, high):
    """Write the values ``fields`` (a tuple) of vessel i of episode b from column ``col`` on, clipped to the bounds, as float32."""
    for f in range(len(fields)):
        out[b, i, col + f] = np.float32(min(max(fields[f], low[col + f]), high[col + f]))


def _observation_loop(
    eta, nu, offsets, sigma_bd, sigma_dot_bd, nsb, has_nsb, segments, orientation, valid, k_v, k_o,
    vessels_col, obstacles_col, nsb_col, low, high, out, first, last,
):  # fmt: skip
    n = eta.shape[1]
    num_obs = segments.shape[1]
    # The work arrays are allocated once per call (per chunk of episodes), not per episode.
    ves = np.empty((_VESSEL_ROWS, n))
    cand = np.empty((_CAND_ROWS, num_obs))
    order = np.empty(max(n, num_obs), dtype=np.int64)
    for b in range(first, last):
        mean_n, mean_e = _fleet_mean(eta, b)
        for i in range(n):
            ves[_COS, i] = np.cos(eta[b, i, 2])
            ves[_SIN, i] = np.sin(eta[b, i, 2])
            ves[_VEL_N, i], ves[_VEL_E, i] = _ned_vel(ves[_COS, i], ves[_SIN, i], nu[b, i, 0], nu[b, i, 1])
        for i in range(n):
            c = ves[_COS, i]
            s = ves[_SIN, i]
            p_n = eta[b, i, 0]
            p_e = eta[b, i, 1]
            own = _own_fields(
                nu[b, i, 0], nu[b, i, 1], nu[b, i, 2], c, s, mean_n + offsets[b, i, 0] - p_n,
                mean_e + offsets[b, i, 1] - p_e, sigma_bd[b, 0] - mean_n, sigma_bd[b, 1] - mean_e,
                sigma_dot_bd[b, 0], sigma_dot_bd[b, 1],
            )  # fmt: skip
            _put(out, b, i, 0, own, low, high)
            # The k_v nearest other vessels (squared distance as the sort key), as the numpy builder selects them.
            for j in range(n):
                d_n = eta[b, j, 0] - p_n
                d_e = eta[b, j, 1] - p_e
                ves[_KEY, j] = np.inf if j == i else d_n * d_n + d_e * d_e
            count = _k_smallest(ves[_KEY], k_v, order)
            for slot in range(k_v):
                chosen = slot < count
                pick = order[slot] if chosen else i
                near = _vessel_fields(
                    c, s, eta[b, pick, 0] - p_n, eta[b, pick, 1] - p_e, ves[_VEL_N, pick] - ves[_VEL_N, i],
                    ves[_VEL_E, pick] - ves[_VEL_E, i], chosen and _observed(ves[_KEY, pick]),
                )  # fmt: skip
                _put(out, b, i, vessels_col + slot * _VESSEL_WIDTH, near, low, high)
            # The k_o nearest obstacles by signed distance, from the candidates of the NSB loop.
            _obstacle_candidates(p_n, p_e, segments, orientation, valid, b, cand, False)
            count = _k_smallest(cand[_CAND_D], k_o, order)
            for slot in range(k_o):
                chosen = slot < count
                pick = order[slot] if chosen else 0
                rel_n = cand[_CAND_PN, pick] - p_n if chosen else 0.0
                rel_e = cand[_CAND_PE, pick] - p_e if chosen else 0.0
                near = _obstacle_fields(c, s, rel_n, rel_e, chosen and _observed(cand[_CAND_D, pick]))
                _put(out, b, i, obstacles_col + slot * _OBSTACLE_WIDTH, near, low, high)
            if has_nsb:
                _put(out, b, i, nsb_col, _heading(c, s, nsb[b, i, 0], nsb[b, i, 1]), low, high)


_observation_serial, _observation_parallel = _loop_pair(_observation_loop)


# --------------------------------------------------------------------------- reward and tally
_effort = _compile(metrics.vessel_effort)
_shortfall = _compile(metrics.clearance_shortfall)
_vessels_touch = _compile(metrics.vessels_in_contact)
_obstacle_touch = _compile(metrics.touches_obstacle)
_onset = _compile(metrics.contact_onset)
_tally_step = _compile(metrics.tally_step)
_weighted_terms = _compile(reward.weighted_terms)


def _score_loop(
    positions, offsets, sigma_bd, tau_ms, min_ves, min_obs, safe, hull, weights, alive,
    prev_vessel, prev_obstacle, collisions, violations, min_clearance, effort_sum,
    fe, be, clearance, violation, vessel_contact, obstacle_contact, contacts, effort, terms, rewards, first, last,
):  # fmt: skip
    n = positions.shape[1]
    num_obs = min_obs.shape[2]
    for b in range(first, last):
        mean_n, mean_e = _fleet_mean(positions, b)
        sq = 0.0
        short = 0.0
        eff = 0.0
        fleet_clearance = np.inf
        count = 0
        onset = 0
        survivors = 0
        for i in range(n):
            # After a vessel loss the survivors are scored (team_reward): a lost hull's
            # clearance, effort and obstacle contacts do not count, its contacts with a survivor do.
            # (The contact tests come first: rarely true, they spare the mask's loads.)
            here = alive[b, i]
            if here:
                survivors += 1
                e_n = _slot_error(offsets[b, i, 0], positions[b, i, 0], mean_n)
                e_e = _slot_error(offsets[b, i, 1], positions[b, i, 1], mean_e)
                sq += e_n * e_n + e_e * e_e
            c = np.inf
            for j in range(n):
                c = min(c, min_ves[b, i, j])
                touch = j > i and _vessels_touch(min_ves[b, i, j], hull) and (here or alive[b, j])
                vessel_contact[b, i, j] = touch
                count += touch
                onset += _onset(touch, prev_vessel[b, i, j])
            for o in range(num_obs):
                c = min(c, min_obs[b, i, o])
                touch = _obstacle_touch(min_obs[b, i, o], hull) and here
                obstacle_contact[b, i, o] = touch
                count += touch
                onset += _onset(touch, prev_obstacle[b, i, o])
            if here:
                clearance[b, i] = c
                fleet_clearance = min(fleet_clearance, c)
                short += _shortfall(c, safe)
                eff += _effort(tau_ms[b, i, 0], tau_ms[b, i, 1])
            else:
                clearance[b, i] = np.inf
        counted = max(survivors, 1)
        fe[b] = np.sqrt(sq / counted)
        be[b] = _hypot(sigma_bd[b, 0] - mean_n, sigma_bd[b, 1] - mean_e)
        violation[b] = short / counted
        effort[b] = eff / counted
        contacts[b] = count
        weighted = _weighted_terms(weights, fe[b], be[b], violation[b], float(count), effort[b])
        for k in range(terms.shape[0]):
            terms[k, b] = weighted[k]
        rewards[b] = weighted[terms.shape[0]]
        collisions[b], violations[b], min_clearance[b], effort_sum[b] = _tally_step(
            collisions[b], violations[b], min_clearance[b], effort_sum[b], onset, fleet_clearance, safe, effort[b]
        )


_score_serial, _score_parallel = _loop_pair(_score_loop)


def _loop(pair: tuple[Callable, Callable], batch: int) -> Callable:
    """The serial or the parallel version of a loop, by batch size; both are called with the loop's arguments.

    The parallel one is bound to its number of chunks (the threads, at most ``batch``). The
    serial one is returned as it is: at a batch of one, every microsecond of the Python call
    around the compiled loop counts (repacking the arguments into a tuple cost about 1.2 us
    per call here, 1 % of a PettingZoo step).
    """
    if batch >= PARALLEL_MIN_BATCH:
        return functools.partial(pair[1], min(batch, numba.get_num_threads()))
    return pair[0]


class NumbaBackend(NumpyBackend):
    """The step compiled: the interface of :class:`~usv_formation_env.backend.NumpyBackend` over the loops above.

    Every array handed to a loop is C-contiguous float64 (bool for flags); the loops write
    their outputs into arrays allocated here.
    """

    name = "numba"

    def __init__(self, config) -> None:
        super().__init__(config)
        self._coefficients = np.array(self.model.coefficients, dtype=float)
        self._gains = np.array(control.controller_gains(config.controller), dtype=float)
        self._nsb_params = np.array(nsb.NsbParameters.from_config(config.guidance), dtype=float)
        self._term_weights = reward.term_weights(config.reward)
        self._checked_layout: tuple = (None, None, None)
        self._no_limit = np.zeros((0, 0, 2))  # the tau_limit argument when no limits apply (never read)
        self._alive = np.ones((0, 0), dtype=np.bool_)

    def _every_vessel(self, batch: int, n: int) -> np.ndarray:
        """An all-True (batch, n) mask, kept between calls."""
        if self._alive.shape != (batch, n):
            self._alive = np.ones((batch, n), dtype=np.bool_)
        return self._alive

    def advance(self, state, command, thrust, current, field, tau_limit=None):
        sim = self.config.simulation
        eta, nu = np.array(state.eta, order="C"), np.array(state.nu, order="C")
        ctrl = state.controller
        surge, yaw, course = (
            np.array(x, dtype=float, order="C") for x in (ctrl.surge_integral, ctrl.yaw_integral, ctrl.course_command)
        )
        batch, n = eta.shape[:2]
        tau_sq = np.empty((batch, n, 2))  # the loop writes every entry
        min_ves = np.empty((batch, n, n))
        min_obs = np.empty((batch, n, field.num_obstacles))
        _loop((_serial, _parallel), batch)(
            eta, nu, surge, yaw, course, np.ascontiguousarray(command), thrust, self._coefficients, self._gains,
            np.ascontiguousarray(current), np.ascontiguousarray(field.segments), np.ascontiguousarray(field.orientation),
            np.ascontiguousarray(field.valid), sim.control_steps_per_guidance, sim.physics_steps_per_control, sim.dt,
            sim.control_dt, tau_limit is not None, self._no_limit if tau_limit is None else np.ascontiguousarray(tau_limit),
            tau_sq, min_ves, min_obs, 0, batch,
        )  # fmt: skip
        if not thrust:
            ctrl = control.ControllerState(surge_integral=surge, yaw_integral=yaw, course_command=course)
        return eta, nu, ctrl, tau_sq, min_ves, min_obs

    def nsb(self, state, sigma_bd, sigma_dot_bd, field):
        positions, offsets = state.positions, state.offsets
        batch, n = positions.shape[:2]
        num_levels = min(self.config.guidance.max_obstacle_tasks, field.num_obstacles + n)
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
        _loop((_nsb_serial, _nsb_parallel), batch)(
            np.ascontiguousarray(positions), np.ascontiguousarray(offsets), sigma_bd, sigma_dot_bd,
            np.ascontiguousarray(field.segments), np.ascontiguousarray(field.orientation), np.ascontiguousarray(field.valid),
            self._nsb_params, num_levels, velocity, v_b, v_f, active, distance, r_hat, point, is_vessel, source, dropped,
            error, 0, batch,
        )  # fmt: skip
        tasks = nsb.ObstacleTasks(
            active=active, distance=distance, r_hat=r_hat, point=point, is_vessel=is_vessel, source=source, dropped=dropped
        )
        return nsb.GuidanceOutput(
            velocity=velocity, barycenter_velocity=v_b, formation_velocity=v_f, obstacle_tasks=tasks, obstacle_error=error
        )

    def observations(self, layout, state, sigma_bd, sigma_dot_bd, field, nsb_velocity):
        env = self.config.env
        has_nsb = nsb_velocity is not None
        if self._checked_layout[0] is not layout or self._checked_layout[1] != has_nsb:  # checked once per layout
            self._checked_layout = (layout, has_nsb, observation.check_layout(layout, env, nsb_velocity))
        cols = self._checked_layout[2]
        eta = state.eta
        batch, n = eta.shape[:2]
        out = np.empty((batch, n, layout.size), dtype=np.float32)
        nsb_command = np.ascontiguousarray(nsb_velocity) if has_nsb else np.zeros((batch, n, 2))
        _loop((_observation_serial, _observation_parallel), batch)(
            np.ascontiguousarray(eta), np.ascontiguousarray(state.nu), np.ascontiguousarray(state.offsets),
            np.ascontiguousarray(sigma_bd), np.ascontiguousarray(sigma_dot_bd), nsb_command, has_nsb,
            field.segments, field.orientation, field.valid, env.k_nearest_vessels, env.k_nearest_obstacles,
            cols.vessels, cols.obstacles, cols.nsb, layout.low, layout.high, out, 0, batch,
        )  # fmt: skip
        return out

    def score(self, state, record, sigma_bd, tally):
        config = self.config
        positions = np.ascontiguousarray(state.eta[..., :2])
        batch, n = positions.shape[:2]
        offsets = state.offsets
        if state.faults is None:
            alive = self._every_vessel(batch, n)
        else:  # the survivors' formation in the loop's all-vessel coordinates
            alive = np.ascontiguousarray(state.faults.alive)
            offsets, sigma_bd = faults.fleet_frame(positions, offsets, alive, sigma_bd)
        num_obs = record.min_obstacle_distance.shape[2]
        if tally.obstacle_contact.shape[2] != num_obs:
            raise ValueError(f"tally has {tally.obstacle_contact.shape[2]} obstacle slots, the step record {num_obs}")
        rows = np.empty((4, batch))
        fe, be, violation, effort = rows
        terms = np.empty((len(reward.REWARD_TERMS), batch))
        rewards = np.empty(batch)
        contacts = np.empty(batch, dtype=np.int64)
        clearance = np.empty((batch, n))
        vessel_contact = np.empty((batch, n, n), dtype=np.bool_)
        obstacle_contact = np.empty((batch, n, num_obs), dtype=np.bool_)
        totals = (
            tally.collisions.copy(), tally.clearance_violations.copy(), tally.min_clearance_m.copy(),
            tally.control_effort_sum.copy(),
        )  # fmt: skip
        _loop((_score_serial, _score_parallel), batch)(
            positions, np.ascontiguousarray(offsets), np.ascontiguousarray(sigma_bd), record.tau_mean_square,
            record.min_vessel_distance, record.min_obstacle_distance, config.guidance.safe_distance,
            config.vessel.hull_radius, self._term_weights, alive, tally.vessel_contact, tally.obstacle_contact, *totals,
            fe, be, clearance, violation, vessel_contact, obstacle_contact, contacts, effort, terms, rewards, 0, batch,
        )  # fmt: skip
        out = reward.reward_output(
            config.reward, fe, be, clearance, violation, vessel_contact, obstacle_contact, contacts, effort,
            weighted=(terms, rewards),
        )  # fmt: skip
        return out, tally.after_step(totals, vessel_contact, obstacle_contact)
