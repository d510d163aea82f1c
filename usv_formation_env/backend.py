"""The two implementations of the step behind one interface: numpy (broadcast) and numba (compiled).

A :class:`~usv_formation_env.simulation.FleetSimulation` holds one backend object,
chosen once from ``SimulationConfig.backend`` by
:func:`~usv_formation_env.simulation.make_backend`; every caller on the
step path (the simulation, :class:`~usv_formation_env.batched.BatchedFleetEnv`) goes
through its methods:

- ``advance``: one guidance step of control and physics (the control steps and RK4
  steps inside it) and the closest approaches during it;
- ``nsb``: the NSB guidance of :mod:`usv_formation_env.guidance.nsb`;
- ``observations``: :func:`usv_formation_env.observation.build_observations`;
- ``score``: :func:`usv_formation_env.reward.score_step`.

:class:`NumpyBackend` defines the interface and runs the numpy functions over the whole
batch; its subclass :class:`usv_formation_env.kernels.NumbaBackend` runs compiled loops
over episodes and vessels that call the same elementwise functions with scalars. Both
take and return the same arrays; their results agree to round-off (the order of some
sums differs).
"""

from __future__ import annotations

import numpy as np

from .config import FleetConfig
from .control import ControllerState, maneuvering_control
from .dynamics import VesselModel, rk4_step
from .guidance.nsb import GuidanceOutput, nsb_velocity
from .metrics import EpisodeTally
from .observation import Layout, build_observations
from .obstacles import ObstacleField, closest_distances
from .reward import RewardOutput, score_step
from .state import FleetState, StepRecord

__all__ = ["NumpyBackend", "resolve_backend"]

Advanced = tuple[np.ndarray, np.ndarray, ControllerState, np.ndarray, np.ndarray, np.ndarray]
"""(eta, nu, controller state, summed tau^2 (B, n, 2), min vessel distance (B, n, n), min obstacle distance (B, n, O))."""


def resolve_backend(backend: str) -> str:
    """The backend that ``SimulationConfig.backend`` selects on this machine: "numpy" or "numba"."""
    if backend == "numpy":
        return "numpy"
    try:
        import numba  # noqa: F401
    except ImportError:
        if backend == "numba":
            raise ImportError(
                'SimulationConfig.backend="numba" needs numba: pip install numba (or use backend="numpy")'
            ) from None
        return "numpy"
    return "numba"


class NumpyBackend:
    """The step in numpy, broadcast over the whole batch; shapes as in :class:`~usv_formation_env.state.FleetState`.

    Args:
        config: the mission (its vessel, controller, guidance, env and reward settings).
    """

    name = "numpy"

    def __init__(self, config: FleetConfig) -> None:
        self.config = config
        self.model = VesselModel.from_config(config.vessel)

    def advance(
        self,
        state: FleetState,
        command: np.ndarray,
        thrust: bool,
        current: np.ndarray,
        field: ObstacleField,
        tau_limit: np.ndarray | None = None,
    ) -> Advanced:
        """One guidance step with ``command`` (B, n, 2) held: NED velocities (m/s), or [tau1, tau3] if ``thrust``.

        ``current``: the force w of each episode, N, (B, 2); ``field``: the obstacles;
        ``tau_limit``: per-vessel actuator limits [|tau1| (N), |tau3| (N m)] (B, n, 2)
        applied after the controller (faults: 0 for a lost vessel), or None.
        """
        sim = self.config.simulation
        eta, nu, ctrl = state.eta, state.nu, state.controller
        batch, n = eta.shape[:2]
        tau_sq = np.zeros(command.shape)
        min_ves = np.full((batch, n, n), np.inf)
        min_obs = np.full((batch, n, field.num_obstacles), np.inf)
        for _ in range(sim.control_steps_per_guidance):
            if thrust:
                tau = command
            else:
                tau, ctrl = maneuvering_control(self.config.controller, eta, nu, command, ctrl, sim.control_dt)
            if tau_limit is not None:
                tau = np.minimum(np.maximum(tau, -tau_limit), tau_limit)
            tau_sq += tau * tau
            for _ in range(sim.physics_steps_per_control):
                eta, nu = rk4_step(self.model, eta, nu, tau, current, sim.dt)
            pos = eta[..., :2]
            ves_dist, obs_dist = closest_distances(field, pos)
            np.minimum(min_ves, ves_dist, out=min_ves)
            np.minimum(min_obs, obs_dist, out=min_obs)
        return eta, nu, ctrl, tau_sq, min_ves, min_obs

    def nsb(self, state: FleetState, sigma_bd: np.ndarray, sigma_dot_bd: np.ndarray, field: ObstacleField) -> GuidanceOutput:
        """:func:`~usv_formation_env.guidance.nsb.nsb_velocity` with the config's guidance."""
        return nsb_velocity(self.config.guidance, state.positions, state.offsets, sigma_bd, sigma_dot_bd, field)

    def observations(
        self,
        layout: Layout,
        state: FleetState,
        sigma_bd: np.ndarray,
        sigma_dot_bd: np.ndarray,
        field: ObstacleField,
        nsb_velocity: np.ndarray | None,
    ) -> np.ndarray:
        """:func:`~usv_formation_env.observation.build_observations` with the config's env settings."""
        return build_observations(layout, self.config.env, state, sigma_bd, sigma_dot_bd, field, nsb_velocity)

    def score(
        self, state: FleetState, record: StepRecord, sigma_bd: np.ndarray, tally: EpisodeTally
    ) -> tuple[RewardOutput, EpisodeTally]:
        """:func:`~usv_formation_env.reward.score_step` with the config's reward weights."""
        return score_step(self.config, state, record, sigma_bd, tally)
