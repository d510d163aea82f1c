"""Task references of the NSB guidance: barycenter path, formation shapes, slot assignment.

- Barycenter (paper Sec. III-A, IV): a straight segment timed by the fifth-order law
  s(t) = L (10 tau^3 - 15 tau^4 + 6 tau^5) with null initial and final velocity and
  acceleration, held at the goal after ``duration``.
- Formation (Sec. III-B): zero-mean offsets sigma_f,d of each vessel from the
  barycenter. The paper assigns the slots "by an optimization algorithm that takes care
  of the instantaneous configuration"; here: minimum summed squared vessel-to-slot
  distance over the permutation (Hungarian algorithm) and, for the circle, over the
  formation's rotation. It is vectorised over episodes; only scipy's Hungarian solver
  runs once per small cost matrix.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["assign_slots", "assign_slots_batched", "formation_template", "quintic_path", "symmetric_shapes"]

symmetric_shapes = ("circle",)


def quintic_path(time: np.ndarray, start: np.ndarray, goal: np.ndarray, duration: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Desired barycenter sigma_b,d and its rate, shapes (B, 2) each.

    Args:
        time: mission time, s, shape (B,).
        start, goal: segment ends (north, east), m, shape (B, 2).
        duration: transfer time T, s, shape (B,).
    """
    tau = np.clip(time / duration, 0.0, 1.0)
    s = 10.0 * tau**3 - 15.0 * tau**4 + 6.0 * tau**5
    s_dot = (30.0 * tau**2 - 60.0 * tau**3 + 30.0 * tau**4) / duration
    s_dot = np.where(time < duration, s_dot, 0.0)
    delta = goal - start
    return start + s[:, None] * delta, s_dot[:, None] * delta


def formation_template(shape: str, n: int, size: float) -> np.ndarray:
    """Zero-mean slot offsets in the path frame (x along the path, y to starboard), (n, 2), m.

    circle: n slots on a circle of radius ``size``; line: line abreast from -size to
    +size across the path; wedge: a V whose apex leads, arms at 45 degrees, half-span
    ``size``.
    """
    if shape == "circle":
        angle = 2.0 * np.pi * np.arange(n) / n
        slots = size * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    elif shape == "line":
        slots = np.stack([np.zeros(n), np.linspace(-size, size, n)], axis=-1)
    elif shape == "wedge":
        lateral = np.linspace(-size, size, n)
        slots = np.stack([-np.abs(lateral), lateral], axis=-1)
    else:
        raise ValueError(f"unknown formation shape {shape!r}; known: circle, line, wedge")
    return slots - slots.mean(axis=0)


def _rotated(template: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``template`` (..., n, 2) rotated by ``angle`` (...) rad into NED, (..., n, 2), m.

    A matmul rather than the elementwise ``x c - y s``: BLAS fuses the multiply-adds, and
    only the matmul rounds as ``template @ rotation_2d(angle).T`` does, bit for bit.
    """
    c, s = np.cos(angle), np.sin(angle)
    rotation = np.empty((*np.shape(angle), 2, 2))
    rotation[..., 0, 0], rotation[..., 0, 1] = c, -s
    rotation[..., 1, 0], rotation[..., 1, 1] = s, c
    return np.matmul(template, np.swapaxes(rotation, -1, -2))


def _best_permutations(relative: np.ndarray, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-cost vessel-to-slot permutations of a batch of assignment problems.

    Args:
        relative: vessel positions relative to their barycenter, (..., n, 2), m.
        slots: slot offsets in NED, (..., n, 2), m.

    Returns:
        (perm (..., n): vessel i takes slot perm[i], cost (...): summed squared
        distance, m^2).
    """
    diff = relative[..., :, None, :] - slots[..., None, :, :]
    cost = np.einsum("...ijk,...ijk->...ij", diff, diff)
    n = cost.shape[-1]
    matrices = cost.reshape(-1, n, n)
    perm = np.empty(matrices.shape[:2], dtype=int)
    # scipy has no batched solver; each call costs about a microsecond for n = 8.
    for k, matrix in enumerate(matrices):
        rows, cols = linear_sum_assignment(matrix)
        perm[k, rows] = cols
    total = matrices[np.arange(len(matrices))[:, None], np.arange(n), perm].sum(axis=-1)
    return perm.reshape(cost.shape[:-1]), total.reshape(cost.shape[:-2])


def assign_slots_batched(
    relative: np.ndarray, template: np.ndarray, angles: np.ndarray, refine_rotation: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Slot offsets minimising the summed squared distance to the vessels, per episode.

    For each episode: the permutation (Hungarian algorithm) of the slots rotated by each
    candidate angle; the first candidate of least cost wins. With ``refine_rotation``
    the rotation is then re-fitted in closed form (orthogonal Procrustes) for the
    winner's permutation and the permutation re-solved; the re-fit replaces the winner
    only if it costs strictly less.

    Args:
        relative: vessel positions relative to their barycenter, (E, n, 2), m.
        template: formation slots in the path frame, (E, n, 2), m.
        angles: candidate formation rotations to try, rad, (E, A).
        refine_rotation: re-fit the rotation after the best candidate.

    Returns:
        (offsets (E, n, 2) in NED, m; rotation angles (E,), rad; costs (E,), m^2).
    """
    relative = np.asarray(relative, dtype=float)
    template = np.asarray(template, dtype=float)
    angles = np.asarray(angles, dtype=float)
    episodes = np.arange(relative.shape[0])
    slots = _rotated(template[:, None], angles)
    perms, costs = _best_permutations(relative[:, None], slots)
    # argmin keeps the first of equal costs, as a sequential strict "<" search would.
    best = np.argmin(costs, axis=1)
    cost, angle, perm = costs[episodes, best], angles[episodes, best], perms[episodes, best]
    offsets = slots[episodes, best][episodes[:, None], perm]
    if refine_rotation:
        matched = template[episodes[:, None], perm]
        dot = (matched * relative).reshape(len(episodes), -1).sum(axis=-1)
        cross = (matched[..., 0] * relative[..., 1] - matched[..., 1] * relative[..., 0]).sum(axis=-1)
        angle_fit = np.arctan2(cross, dot)
        slots_fit = _rotated(template, angle_fit)
        perm_fit, cost_fit = _best_permutations(relative, slots_fit)
        better = cost_fit < cost
        cost = np.where(better, cost_fit, cost)
        angle = np.where(better, angle_fit, angle)
        offsets = np.where(better[:, None, None], slots_fit[episodes[:, None], perm_fit], offsets)
    return offsets, angle, cost


def assign_slots(
    relative: np.ndarray, template: np.ndarray, angles: np.ndarray, refine_rotation: bool
) -> tuple[np.ndarray, float, float]:
    """Slot offsets minimising the summed squared distance to the vessels.

    The batch of one of :func:`assign_slots_batched`.

    Args:
        relative: vessel positions relative to their barycenter, (n, 2), m.
        template: formation slots in the path frame, (n, 2), m.
        angles: candidate formation rotations (rad) to try, shape (A,).
        refine_rotation: after the best candidate, re-fit the rotation in closed form
            (orthogonal Procrustes) for its permutation and re-solve the permutation.

    Returns:
        (offsets (n, 2) in NED, rotation angle, cost in m^2).
    """
    offsets, angle, cost = assign_slots_batched(
        np.asarray(relative)[None], np.asarray(template)[None], np.atleast_1d(angles)[None], refine_rotation
    )
    return offsets[0], float(angle[0]), float(cost[0])
