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
- ``clearance``: per vessel (B, n), the smallest distance to another vessel or an
  obstacle during the step, in the distances of the obstacle task.

Per episode, :class:`EpisodeTally` keeps running totals (collision onsets, steps with a
clearance below the safe distance, the smallest clearance, the summed control effort),
advanced by the pure :func:`update_tally`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .guidance.nsb import slot_error
from .vecmath import hypot

__all__ = [
    "SURGE_FORCE_REF_N",
    "TALLY_TOTALS",
    "YAW_MOMENT_REF_NM",
    "EpisodeTally",
    "barycenter_error",
    "clearance_shortfall",
    "contact_onset",
    "contact_pairs",
    "control_effort",
    "formation_error",
    "survivor_mean",
    "tally_step",
    "touches_obstacle",
    "update_tally",
    "vessel_clearance",
    "vessel_effort",
    "vessels_in_contact",
]

SURGE_FORCE_REF_N = 31.6
"""Surge force scale of the control effort, N: the thrust that holds station against the paper's w."""
YAW_MOMENT_REF_NM = 10.0
"""Yaw moment scale of the control effort, N m: k_p3 times one radian of course error."""


def survivor_mean(values: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """Mean over the vessels in ``alive`` (B, n) bool of ``values`` (B, n, ...), (B, ...); 0 where none is."""
    weight = alive.reshape(*alive.shape, *(1,) * (values.ndim - 2)).astype(float)
    return (values * weight).sum(axis=1) / np.maximum(weight.sum(axis=1), 1.0)


def formation_error(positions: np.ndarray, offsets: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
    """RMS slot distance, m, (B,). positions, offsets: (B, n, 2).

    ``alive`` (B, n) bool: the RMS over the survivors of a vessel loss, whose offsets
    are taken from the survivors' barycenter (the lost vessels' are ignored).
    """
    if alive is None:
        error = slot_error(offsets, positions, positions.mean(axis=1, keepdims=True))
        return np.sqrt(np.mean(np.einsum("bni,bni->bn", error, error), axis=1))
    error = slot_error(offsets, positions, survivor_mean(positions, alive)[:, None, :])
    return np.sqrt(survivor_mean(np.einsum("bni,bni->bn", error, error), alive))


def barycenter_error(positions: np.ndarray, sigma_bd: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
    """|sigma_b,d - p_b|, m, (B,). positions (B, n, 2), sigma_bd (B, 2); ``alive``: p_b of the survivors."""
    error = sigma_bd - (positions.mean(axis=1) if alive is None else survivor_mean(positions, alive))
    return hypot(error[..., 0], error[..., 1])


def contact_pairs(
    min_vessel_distance: np.ndarray, min_obstacle_distance: np.ndarray, hull_radius: float, alive: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Contact flags: vessel pairs (B, n, n) (each pair counted once, i < j) and vessel-obstacle (B, n, O).

    ``alive`` (B, n) bool: after a vessel loss a survivor touching a lost hull counts,
    two lost hulls touching each other or a lost hull touching an obstacle do not.
    """
    n = min_vessel_distance.shape[-1]
    upper = np.triu(np.ones((n, n), dtype=bool), k=1)
    vessels = vessels_in_contact(min_vessel_distance, hull_radius) & upper
    obstacles = touches_obstacle(min_obstacle_distance, hull_radius)
    if alive is None:
        return vessels, obstacles
    return vessels & (alive[:, :, None] | alive[:, None, :]), obstacles & alive[..., None]


def vessels_in_contact(distance, hull_radius):
    """Two vessels touch, elementwise: their hull discs overlap (centre distance < 2 hull_radius, m)."""
    return distance < 2.0 * hull_radius


def touches_obstacle(distance, hull_radius):
    """A vessel touches an obstacle, elementwise: its signed distance (m) is below the hull radius."""
    return distance < hull_radius


def contact_onset(contact, previous):
    """A contact that begins in this step, elementwise: in contact now and not in the step before."""
    return np.logical_and(contact, np.logical_not(previous))


TALLY_TOTALS = ("collisions", "clearance_violations", "min_clearance_m", "control_effort_sum")
"""The running totals of :class:`EpisodeTally` that :func:`tally_step` returns, in its order."""


def tally_step(
    collisions, clearance_violations, min_clearance, control_effort_sum, onsets, fleet_clearance, safe_distance, effort
):
    """The running totals of :class:`EpisodeTally` after one step, elementwise per episode.

    ``onsets``: contact onsets in the step; ``fleet_clearance``: the fleet's smallest
    clearance in the step, m; ``effort``: the step's :func:`control_effort`. Returns
    the totals named by :data:`TALLY_TOTALS`, in that order.
    """
    return (
        collisions + onsets,
        clearance_violations + (fleet_clearance < safe_distance),
        np.minimum(min_clearance, fleet_clearance),
        control_effort_sum + effort,
    )


def vessel_effort(tau1_mean_square, tau3_mean_square):
    """(tau1 / tau1_ref)^2 + (tau3 / tau3_ref)^2 of one vessel, elementwise (mean squares in N^2, (N m)^2).

    The same source runs broadcast over numpy arrays and compiled by :mod:`usv_formation_env.kernels`.
    """
    return tau1_mean_square / SURGE_FORCE_REF_N**2 + tau3_mean_square / YAW_MOMENT_REF_NM**2


def clearance_shortfall(clearance, safe_distance):
    """max(0, d - c) / d capped at 1, elementwise: how far a clearance c (m) falls short of the safe distance d (m)."""
    return np.minimum(np.maximum(safe_distance - clearance, 0.0), safe_distance) / safe_distance


def control_effort(tau_mean_square: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
    """Normalised control effort per episode, (B,). tau_mean_square: (B, n, 2); ``alive``: the mean over the survivors."""
    effort = vessel_effort(tau_mean_square[..., 0], tau_mean_square[..., 1])
    return effort.mean(axis=-1) if alive is None else survivor_mean(effort, alive)


def vessel_clearance(
    min_vessel_distance: np.ndarray, min_obstacle_distance: np.ndarray, alive: np.ndarray | None = None
) -> np.ndarray:
    """Smallest distance of each vessel to another vessel or an obstacle, m, (B, n).

    The distances of the NSB obstacle task (centre to centre, centre to the closest
    obstacle point; negative inside a polygon), so that a clearance below the safe
    distance means exactly that an avoidance task is (or would be) active. Inputs are a
    :class:`~usv_formation_env.simulation.StepRecord`'s (B, n, n) and (B, n, O) minima.
    ``alive`` (B, n) bool: a lost vessel's clearance is +inf (its distance to a survivor
    stays in the survivor's clearance).
    """
    clearance = np.minimum(min_vessel_distance.min(axis=-1), min_obstacle_distance.min(axis=-1, initial=np.inf))
    return clearance if alive is None else np.where(alive, clearance, np.inf)


@dataclass(frozen=True)
class EpisodeTally:
    """Running totals of a batch of episodes, updated once per guidance step by :func:`update_tally`.

    Attributes:
        steps: guidance steps so far, (B,).
        collisions: contact onsets so far (a pair counts again only after it separated), (B,).
        clearance_violations: steps in which some vessel came closer than the safe
            distance to an obstacle or another vessel, (B,).
        min_clearance_m: smallest clearance so far, m, (B,) (+inf before the first step).
        control_effort_sum: sum of the per-step :func:`control_effort`, (B,).
        vessel_contact: vessel pairs in contact during the last step, (B, n, n).
        obstacle_contact: vessel-obstacle contacts during the last step, (B, n, O).
    """

    steps: np.ndarray
    collisions: np.ndarray
    clearance_violations: np.ndarray
    min_clearance_m: np.ndarray
    control_effort_sum: np.ndarray
    vessel_contact: np.ndarray
    obstacle_contact: np.ndarray

    @classmethod
    def empty(cls, batch_size: int, n_vessels: int, n_obstacles: int) -> EpisodeTally:
        zeros = np.zeros(batch_size, dtype=np.int64)
        return cls(
            steps=zeros,
            collisions=zeros.copy(),
            clearance_violations=zeros.copy(),
            min_clearance_m=np.full(batch_size, np.inf),
            control_effort_sum=np.zeros(batch_size),
            vessel_contact=np.zeros((batch_size, n_vessels, n_vessels), dtype=bool),
            obstacle_contact=np.zeros((batch_size, n_vessels, n_obstacles), dtype=bool),
        )

    def restart(self, episodes: np.ndarray, n_obstacles: int | None = None) -> EpisodeTally:
        """This tally with the episodes at indices ``episodes`` emptied (a new tally).

        ``n_obstacles`` widens the obstacle axis of the contacts to a grown obstacle field
        (new slots hold no contact).
        """
        contact = self.obstacle_contact
        if n_obstacles is not None and n_obstacles > contact.shape[-1]:
            contact = np.concatenate([contact, np.zeros((*contact.shape[:-1], n_obstacles - contact.shape[-1]), bool)], -1)
        else:
            contact = contact.copy()
        fields = {
            "steps": 0,
            "collisions": 0,
            "clearance_violations": 0,
            "min_clearance_m": np.inf,
            "control_effort_sum": 0.0,
            "vessel_contact": False,
        }
        out = {}
        for name, value in fields.items():
            array = getattr(self, name).copy()
            array[episodes] = value
            out[name] = array
        contact[episodes] = False
        return EpisodeTally(**out, obstacle_contact=contact)

    def after_step(
        self, totals: tuple[np.ndarray, ...], vessel_contact: np.ndarray, obstacle_contact: np.ndarray
    ) -> EpisodeTally:
        """The tally one step later: ``totals`` from :func:`tally_step`, the contacts of that step."""
        return EpisodeTally(
            steps=self.steps + 1,
            **dict(zip(TALLY_TOTALS, totals, strict=True)),
            vessel_contact=vessel_contact,
            obstacle_contact=obstacle_contact,
        )

    @property
    def mean_control_effort(self) -> np.ndarray:
        """Mean per-step control effort so far, (B,) (0 before the first step)."""
        return self.control_effort_sum / np.maximum(self.steps, 1)


def update_tally(
    tally: EpisodeTally,
    vessel_contact: np.ndarray,
    obstacle_contact: np.ndarray,
    clearance: np.ndarray,
    safe_distance: float,
    effort: np.ndarray,
) -> EpisodeTally:
    """The tally after one more step (pure: returns a new tally).

    Args:
        tally: totals before the step.
        vessel_contact, obstacle_contact: contacts during the step, from :func:`contact_pairs`.
        clearance: per-vessel clearance during the step, m, (B, n), from :func:`vessel_clearance`.
        safe_distance: the guidance's safe distance d, m.
        effort: :func:`control_effort` of the step, (B,).
    """
    onsets = contact_onset(vessel_contact, tally.vessel_contact).sum(axis=(1, 2)) + contact_onset(
        obstacle_contact, tally.obstacle_contact
    ).sum(axis=(1, 2))
    totals = tally_step(
        tally.collisions,
        tally.clearance_violations,
        tally.min_clearance_m,
        tally.control_effort_sum,
        onsets,
        clearance.min(axis=-1),
        safe_distance,
        effort,
    )
    return tally.after_step(totals, vessel_contact, obstacle_contact)
