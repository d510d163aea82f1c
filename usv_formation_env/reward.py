"""The shared team reward and the safety cost of one guidance step. Pure, batched, numpy only.

:func:`team_reward` scores a step from the fleet state after it and the
:class:`~usv_formation_env.simulation.StepRecord` of what happened during it. It never
sees the command that produced the step, so the NSB baseline, a learned velocity or
residual policy and a thrust policy are all scored by the same function. The weights
are :class:`~usv_formation_env.config.RewardConfig`:

    reward = -(w_formation * formation_error_m
               + w_barycenter * barycenter_error_m
               + w_clearance * clearance_violation
               + w_collision * contacts
               + w_effort * control_effort)

=======================  =====================================================  ==========
term                     quantity (per episode of the batch)                    unit
=======================  =====================================================  ==========
``formation_error``      RMS slot distance after the step                       m
``barycenter_error``     |sigma_b,d - p_b| after the step                       m
``clearance_violation``  mean over vessels of max(0, d - c_i) / d, c_i the      1
                         vessel's smallest distance to an obstacle or another
                         vessel during the step, d the safe distance
``collision``            contacts during the step (vessel pairs whose hull     count
                         discs overlap, vessels touching an obstacle)
``control_effort``       :func:`~usv_formation_env.metrics.control_effort`      1
=======================  =====================================================  ==========

:attr:`RewardOutput.terms` holds each term's signed contribution ``-w_k * term_k``; the
reward is their sum. The safety cost (as in Safety-Gymnasium: a non-negative
per-step signal to be kept under a budget, separate from the reward) is the number of
contacts during the step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import FleetConfig, RewardConfig
from .metrics import (
    EpisodeTally,
    barycenter_error,
    clearance_shortfall,
    contact_pairs,
    control_effort,
    formation_error,
    survivor_mean,
    update_tally,
    vessel_clearance,
)
from .state import FleetState, StepRecord

__all__ = ["REWARD_TERMS", "RewardOutput", "reward_output", "score_step", "team_reward", "term_weights", "weighted_terms"]

REWARD_TERMS = ("formation_error", "barycenter_error", "clearance_violation", "collision", "control_effort")
"""Names of the reward terms, in the order they are summed."""


@dataclass(frozen=True)
class RewardOutput:
    """Reward, its terms, the safety cost and the step quantities they come from.

    Attributes:
        reward: team reward, (B,).
        terms: signed contribution of each term of :data:`REWARD_TERMS`, (B,) each;
            they sum to ``reward``.
        cost: safety cost, contacts during the step, (B,).
        formation_error_m: (B,).
        barycenter_error_m: (B,).
        clearance_m: per-vessel clearance during the step, m, (B, n).
        clearance_violation: the clearance term before weighting, (B,).
        vessel_contact: vessel pairs in contact during the step, (B, n, n), i < j.
        obstacle_contact: vessel-obstacle contacts during the step, (B, n, O).
        control_effort: (B,).
        contacts: contacts during the step, (B,) int.
    """

    reward: np.ndarray
    terms: dict[str, np.ndarray]
    cost: np.ndarray
    formation_error_m: np.ndarray
    barycenter_error_m: np.ndarray
    clearance_m: np.ndarray
    clearance_violation: np.ndarray
    vessel_contact: np.ndarray
    obstacle_contact: np.ndarray
    control_effort: np.ndarray
    contacts: np.ndarray


def team_reward(config: FleetConfig, state: FleetState, record: StepRecord, sigma_bd: np.ndarray) -> RewardOutput:
    """Team reward of one guidance step.

    After a vessel loss (``state.faults``) the same function scores the n - k
    survivors: the formation error is their RMS slot distance from their barycenter,
    the barycenter error that of their barycenter, the clearance shortfall and the
    control effort are means over them; a contact counts when a survivor is in it (a
    survivor touching a lost hull included), so a lost hull drifting into an obstacle
    or another lost hull costs nothing.

    Args:
        config: the mission; uses ``reward`` (weights), ``guidance.safe_distance`` and
            ``vessel.hull_radius``.
        state: fleet state after the step (batch B).
        record: what happened during the step.
        sigma_bd: desired barycenter at ``state.time``, m, (B, 2).
    """
    safe_distance = config.guidance.safe_distance
    alive = None if state.faults is None else state.faults.alive
    fe = formation_error(state.positions, state.offsets, alive)
    be = barycenter_error(state.positions, sigma_bd, alive)
    clearance = vessel_clearance(record.min_vessel_distance, record.min_obstacle_distance, alive)
    shortfall = clearance_shortfall(clearance, safe_distance)
    violation = np.mean(shortfall, axis=-1) if alive is None else survivor_mean(shortfall, alive)
    vessel_contact, obstacle_contact = contact_pairs(
        record.min_vessel_distance, record.min_obstacle_distance, config.vessel.hull_radius, alive
    )
    count = vessel_contact.sum(axis=(1, 2)) + obstacle_contact.sum(axis=(1, 2))
    effort = control_effort(record.tau_mean_square, alive)
    return reward_output(config.reward, fe, be, clearance, violation, vessel_contact, obstacle_contact, count, effort)


def term_weights(weights: RewardConfig) -> np.ndarray:
    """The weights of :data:`REWARD_TERMS`, in that order, (K,): the field of ``weights`` named after each term."""
    return np.array([getattr(weights, name) for name in REWARD_TERMS], dtype=float)


def weighted_terms(weights, formation_error, barycenter_error, clearance_violation, collision, control_effort):
    """The signed terms ``-w_k * q_k`` of :data:`REWARD_TERMS` and the reward, their sum in that order.

    Elementwise: numpy broadcasts it over a batch and the compiled score loop calls it
    with scalars. The parameters after ``weights`` are the quantities of the terms, named
    and ordered as :data:`REWARD_TERMS` (a test holds the names); ``weights`` is
    :func:`term_weights`.

    Returns:
        A flat tuple of K + 1 values shaped like the quantities: the K signed terms, then
        the reward (flat, as numba's parallel loops cannot unpack a nested tuple).
    """
    t0 = -weights[0] * formation_error
    t1 = -weights[1] * barycenter_error
    t2 = -weights[2] * clearance_violation
    t3 = -weights[3] * collision
    t4 = -weights[4] * control_effort
    return t0, t1, t2, t3, t4, ((((0.0 + t0) + t1) + t2) + t3) + t4


def reward_output(
    weights: RewardConfig,
    formation_error_m: np.ndarray,
    barycenter_error_m: np.ndarray,
    clearance_m: np.ndarray,
    clearance_violation: np.ndarray,
    vessel_contact: np.ndarray,
    obstacle_contact: np.ndarray,
    contacts: np.ndarray,
    effort: np.ndarray,
    weighted: tuple[np.ndarray, np.ndarray] | None = None,
) -> RewardOutput:
    """The weighted terms, their sum and the cost from a step's quantities (see :class:`RewardOutput`).

    Each term of :data:`REWARD_TERMS` is weighted by the field of the same name of
    ``weights`` and the terms are summed in that order (:func:`weighted_terms`).
    ``weighted``: the terms (K, B) and the reward (B,) that :func:`weighted_terms` gives
    for these quantities, when the caller has computed them already (the compiled score
    loop does).
    """
    cost = contacts.astype(float)
    if weighted is None:
        *terms, reward = weighted_terms(
            term_weights(weights), formation_error_m, barycenter_error_m, clearance_violation, cost, effort
        )
    else:
        terms, reward = weighted
    return RewardOutput(
        reward=reward,
        cost=cost,
        formation_error_m=formation_error_m,
        barycenter_error_m=barycenter_error_m,
        clearance_m=clearance_m,
        terms=dict(zip(REWARD_TERMS, terms, strict=True)),
        clearance_violation=clearance_violation,
        vessel_contact=vessel_contact,
        obstacle_contact=obstacle_contact,
        control_effort=effort,
        contacts=contacts,
    )


def score_step(
    config: FleetConfig, state: FleetState, record: StepRecord, sigma_bd: np.ndarray, tally: EpisodeTally
) -> tuple[RewardOutput, EpisodeTally]:
    """:func:`team_reward` of one step and the episode tally after it (:func:`~usv_formation_env.metrics.update_tally`).

    The simulation's backend (:mod:`usv_formation_env.backend`) computes the same with
    ``backend.score``, compiled for the numba backend.
    """
    out = team_reward(config, state, record, sigma_bd)
    new_tally = update_tally(
        tally, out.vessel_contact, out.obstacle_contact, out.clearance_m, config.guidance.safe_distance, out.control_effort
    )
    return out, new_tally
