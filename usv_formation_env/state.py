"""The arrays of a fleet simulation: the state of a batch of episodes and the record of one step.

Plain containers of batch-first arrays, below every layer that reads them (the
simulation, the backends, observations, reward and metrics).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .control import ControllerState

if TYPE_CHECKING:
    from .faults import FaultState

__all__ = ["FleetState", "StepRecord"]


@dataclass(frozen=True)
class FleetState:
    """State of a batch of episodes. Arrays lead with the batch axis B.

    Attributes:
        time: mission time, s, shape (B,).
        eta: poses [n, e, psi] (m, m, rad; psi not wrapped), shape (B, n, 3).
        nu: body velocities [u, v, r] (m/s, m/s, rad/s), shape (B, n, 3).
        controller: maneuvering-controller states.
        offsets: assigned formation offsets sigma_f,d from the barycenter, m, (B, n, 2).
        formation_angle: rotation of the formation template, rad, shape (B,).
        assignment_time: time of the last slot (re)assignment, s, shape (B,).
        faults: the faults of the episodes (:class:`~usv_formation_env.faults.FaultState`),
            None when the config's fault models are all off. With a lost vessel,
            ``offsets`` are the survivors' slots from the survivors' barycenter (0 for
            the lost vessels).
    """

    time: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    controller: ControllerState
    offsets: np.ndarray
    formation_angle: np.ndarray
    assignment_time: np.ndarray
    faults: FaultState | None = None

    @property
    def positions(self) -> np.ndarray:
        """Vessel positions (north, east), m, shape (B, n, 2)."""
        return self.eta[..., :2]


@dataclass(frozen=True)
class StepRecord:
    """What happened inside one guidance step, sampled at every control step.

    Attributes:
        tau_mean_square: mean of tau^2 over the step, [N^2, (N m)^2], shape (B, n, 2).
        min_vessel_distance: smallest centre distance to each other vessel, m,
            shape (B, n, n) (+inf on the diagonal).
        min_obstacle_distance: smallest signed distance to each obstacle, m, (B, n, O).
    """

    tau_mean_square: np.ndarray
    min_vessel_distance: np.ndarray
    min_obstacle_distance: np.ndarray
