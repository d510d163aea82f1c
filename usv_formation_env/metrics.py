"""Mission metrics, per guidance step and per episode. Pure functions of arrays.

Per step (shape (B,) unless stated):

- ``formation_error_m``: RMS over vessels of |sigma_f,d,i - (p_i - p_b)|, the distance of
  each vessel from its slot relative to the actual barycenter (the formation task error).
- ``barycenter_error_m``: |sigma_b,d - p_b| (the barycenter task error).
- ``min_vessel_distance_m`` / ``min_obstacle_distance_m``: smallest centre distance
  between two vessels / signed distance of a vessel to an obstacle during the step
  (sampled at every control step), per vessel (B, n).
- ``contacts``: pairs in contact during the step, vessel-vessel (hull discs overlap,
  centre distance < 2 hull_radius) plus vessel-obstacle (distance < hull_radius).
- ``obstacle_active``: number of active avoidance tasks per vessel (B, n).
- ``control_effort``: mean over vessels of (tau1 / tau1_ref)^2 + (tau3 / tau3_ref)^2
  averaged over the step, with tau1_ref = |w| of the paper (31.6 N) and tau3_ref = 10 N m.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "SURGE_FORCE_REF_N",
    "YAW_MOMENT_REF_NM",
    "barycenter_error",
    "contact_pairs",
    "control_effort",
    "formation_error",
]

SURGE_FORCE_REF_N = 31.6
"""Surge force scale of the control effort, N: the thrust that holds station against the paper's w."""
YAW_MOMENT_REF_NM = 10.0
"""Yaw moment scale of the control effort, N m: k_p3 times one radian of course error."""


def formation_error(positions: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """RMS slot distance, m, (B,). positions, offsets: (B, n, 2)."""
    error = offsets - (positions - positions.mean(axis=1, keepdims=True))
    return np.sqrt(np.mean(np.einsum("bni,bni->bn", error, error), axis=1))


def barycenter_error(positions: np.ndarray, sigma_bd: np.ndarray) -> np.ndarray:
    """|sigma_b,d - p_b|, m, (B,). positions (B, n, 2), sigma_bd (B, 2)."""
    return np.linalg.norm(sigma_bd - positions.mean(axis=1), axis=-1)


def contact_pairs(
    min_vessel_distance: np.ndarray, min_obstacle_distance: np.ndarray, hull_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Contact flags: vessel pairs (B, n, n) (each pair counted once, i < j) and vessel-obstacle (B, n, O)."""
    n = min_vessel_distance.shape[-1]
    upper = np.triu(np.ones((n, n), dtype=bool), k=1)
    vessel = (min_vessel_distance < 2.0 * hull_radius) & upper
    obstacle = min_obstacle_distance < hull_radius
    return vessel, obstacle


def control_effort(tau_mean_square: np.ndarray) -> np.ndarray:
    """Normalised control effort per episode, (B,). tau_mean_square: (B, n, 2)."""
    scaled = tau_mean_square[..., 0] / SURGE_FORCE_REF_N**2 + tau_mean_square[..., 1] / YAW_MOMENT_REF_NM**2
    return scaled.mean(axis=-1)
