"""Planar geometry shared by every layer: angles, rotations, closest points.

All functions are pure and batched: leading axes broadcast, the last axis holds the
coordinates (north, east) in metres or the angle in radians.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "UNIT_EPS",
    "closest_point_on_segments",
    "k_smallest",
    "later_precedes",
    "norm_entries",
    "pinv_sym2",
    "pinv_sym2_entries",
    "precedes",
    "rotation_2d",
    "unit_entries",
    "unit_or_default",
    "wrap_angle",
]

_TWO_PI = 2.0 * np.pi


def wrap_angle(angle):
    """Wrap angles (rad) to [-pi, pi). The one angle-difference function of the project."""
    return angle - _TWO_PI * np.floor((angle + np.pi) / _TWO_PI)


def select(condition, if_true, if_false):
    """Elementwise ``if_true if condition else if_false``: ``np.where`` for arrays.

    Functions written with it (and with arithmetic and numpy ufuncs only) run both
    broadcast over numpy arrays and, compiled by :mod:`usv_formation_env.kernels`, on
    scalars, where it becomes a plain branch.
    """
    return np.where(condition, if_true, if_false)


def rotation_2d(angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrices R(angle), shape (..., 2, 2), mapping body to NED axes."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def closest_point_on_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Closest points of segments [a, b] to points p (all broadcast), shape (..., 2).

    The projection parameter is clamped to [0, 1]; a degenerate segment (a == b) is the
    point a.
    """
    ab = b - a
    length_sq = np.einsum("...i,...i->...", ab, ab)
    t = np.einsum("...i,...i->...", p - a, ab) / np.where(length_sq > 0.0, length_sq, 1.0)
    t = np.clip(t, 0.0, 1.0)
    return a + t[..., None] * ab


UNIT_EPS = 1e-9
"""Length below which :func:`unit_entries` maps a vector to north, m."""


def norm_entries(x_n, x_e):
    """Euclidean norm of (x_n, x_e), elementwise; the norm of :func:`unit_entries`."""
    return np.sqrt(x_n * x_n + x_e * x_e)


def unit_entries(x_n, x_e, eps=UNIT_EPS):
    """Unit vector and norm of (x_n, x_e), elementwise: (u_n, u_e, norm); a vector shorter than eps maps to north.

    The fallback guards the obstacle task's r_hat when a vessel sits on an obstacle
    point: any fixed unit vector keeps the task well defined there.
    """
    norm = norm_entries(x_n, x_e)
    safe = norm > eps
    scale = select(safe, norm, 1.0)
    return select(safe, x_n / scale, 1.0), select(safe, x_e / scale, 0.0), norm


def unit_or_default(vec: np.ndarray, eps: float = UNIT_EPS) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors and norms of ``vec`` (..., 2), as :func:`unit_entries`: shapes (..., 2) and (...)."""
    u_n, u_e, norm = unit_entries(vec[..., 0], vec[..., 1], eps)
    return np.stack([u_n, u_e], axis=-1), norm


def pinv_sym2_entries(a, b, d, rtol=1e-9):
    """Moore-Penrose pseudo-inverse of symmetric PSD 2x2 matrices [[a, b], [b, d]], elementwise.

    Closed-form eigen-decomposition; eigenvalues below ``rtol`` times the largest (or an
    absolute 1e-12) count as zero. Returns the entries (i00, i01, i11).
    """
    half_trace = 0.5 * (a + d)
    radius = np.sqrt((0.5 * (a - d)) ** 2 + b * b)
    lam1 = half_trace + radius
    lam2 = half_trace - radius
    # Eigenvector of lam1: (b, lam1 - a) or (lam1 - d, b), the better conditioned one.
    use_alt = np.abs(lam1 - a) < np.abs(lam1 - d)
    v_n = select(use_alt, lam1 - d, b)
    v_e = select(use_alt, b, lam1 - a)
    norm = np.sqrt(v_n * v_n + v_e * v_e)
    isotropic = norm < 1e-15
    v_n = select(isotropic, 1.0, v_n / select(isotropic, 1.0, norm))
    v_e = select(isotropic, 0.0, v_e / select(isotropic, 1.0, norm))
    tol = np.maximum(rtol * np.abs(lam1), 1e-12)
    inv1 = select(lam1 > tol, 1.0 / select(lam1 > tol, lam1, 1.0), 0.0)
    inv2 = select(lam2 > tol, 1.0 / select(lam2 > tol, lam2, 1.0), 0.0)
    # Second eigenvector (-v_e, v_n).
    return inv1 * v_n * v_n + inv2 * v_e * v_e, (inv1 - inv2) * v_n * v_e, inv1 * v_e * v_e + inv2 * v_n * v_n


def pinv_sym2(mat: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    """Pseudo-inverse of symmetric PSD 2x2 matrices, shape (..., 2, 2); see :func:`pinv_sym2_entries`."""
    i00, i01, i11 = pinv_sym2_entries(mat[..., 0, 0], mat[..., 0, 1], mat[..., 1, 1], rtol)
    return np.stack([np.stack([i00, i01], axis=-1), np.stack([i01, i11], axis=-1)], axis=-2)


def later_precedes(key_later, key_earlier):
    """Whether a candidate is selected before one of a lower index, elementwise: its key is smaller, or only the other's is NaN.

    The rule of :func:`precedes` where the indices are known to be in that order: the
    compiled backend's insertion pass (``kernels._k_smallest``) meets every candidate
    after the ones it keeps, and selects with this alone.
    """
    return (key_later < key_earlier) | ((key_earlier != key_earlier) & (key_later == key_later))


def precedes(key_a, index_a, key_b, index_b):
    """Whether candidate a is selected before candidate b, elementwise: the smaller key first, the lower index among equal keys.

    The order of a stable sort (``np.argsort(kind="stable")``), NaN keys last. The one
    rule of :func:`k_smallest`, written by :func:`later_precedes`: of two distinct
    candidates exactly one precedes the other.
    """
    return select(index_a < index_b, np.logical_not(later_precedes(key_b, key_a)), later_precedes(key_a, key_b))


def k_smallest(keys, k):
    """Indices of the k smallest keys along the last axis, in the order of :func:`precedes`.

    The one selection of the nearest candidates: the NSB obstacle tasks and the observed
    vessels and obstacles. Each candidate's rank is the number of candidates that
    precede it; the candidate of rank r goes to place r.
    """
    index = np.arange(keys.shape[-1])
    rank = precedes(keys[..., :, None], index[:, None], keys[..., None, :], index).sum(axis=-2)
    order = np.empty(keys.shape, dtype=np.int64)
    np.put_along_axis(order, rank, np.broadcast_to(index, keys.shape), axis=-1)
    return order[..., :k]
