"""Task references of the NSB guidance: barycenter path, formation shapes, slot assignment.

- Barycenter (paper Sec. III-A, IV): a straight segment timed by the fifth-order law
  s(t) = L (10 tau^3 - 15 tau^4 + 6 tau^5) with null initial and final velocity and
  acceleration, held at the goal after ``duration``.
- Formation (Sec. III-B): zero-mean offsets sigma_f,d of each vessel from the
  barycenter. The paper assigns the slots "by an optimization algorithm that takes care
  of the instantaneous configuration"; here: minimum summed squared vessel-to-slot
  distance over the permutation (Hungarian algorithm) and, for the circle, over the
  formation's rotation.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..geometry import rotation_2d

__all__ = ["assign_slots", "formation_template", "quintic_path", "symmetric_shapes"]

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


def _best_permutation(relative: np.ndarray, slots: np.ndarray) -> tuple[np.ndarray, float]:
    diff = relative[:, None, :] - slots[None, :, :]
    cost = np.einsum("ijk,ijk->ij", diff, diff)
    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(len(rows), dtype=int)
    perm[rows] = cols
    return perm, float(cost[rows, cols].sum())


def assign_slots(
    relative: np.ndarray, template: np.ndarray, angles: np.ndarray, refine_rotation: bool
) -> tuple[np.ndarray, float, float]:
    """Slot offsets minimising the summed squared distance to the vessels.

    Args:
        relative: vessel positions relative to their barycenter, (n, 2), m.
        template: formation slots in the path frame, (n, 2), m.
        angles: candidate formation rotations (rad) to try, shape (A,).
        refine_rotation: after the best candidate, re-fit the rotation in closed form
            (orthogonal Procrustes) for its permutation and re-solve the permutation.

    Returns:
        (offsets (n, 2) in NED, rotation angle, cost in m^2).
    """
    best = (np.inf, 0.0, None)
    for angle in np.atleast_1d(angles):
        slots = template @ rotation_2d(angle).T
        perm, cost = _best_permutation(relative, slots)
        if cost < best[0]:
            best = (cost, float(angle), perm)
    cost, angle, perm = best
    if refine_rotation:
        matched = template[perm]
        dot = np.sum(matched * relative)
        cross = np.sum(matched[:, 0] * relative[:, 1] - matched[:, 1] * relative[:, 0])
        angle_fit = float(np.arctan2(cross, dot))
        slots = template @ rotation_2d(angle_fit).T
        perm_fit, cost_fit = _best_permutation(relative, slots)
        if cost_fit < cost:
            cost, angle, perm = cost_fit, angle_fit, perm_fit
    offsets = (template @ rotation_2d(angle).T)[perm]
    return offsets, angle, cost
