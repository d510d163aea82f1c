"""Run a whole mission under NSB guidance and record it (batched: B seeds at once).

:func:`run_mission` is what the ``reproduce`` command, the acceptance study and the
plots use. It records every guidance step and summarises the episode with the metrics
of :mod:`usv_formation_env.metrics`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .config import FleetConfig
from .episodes import FINAL_WINDOW_S, error_means, final_window
from .geometry import wrap_angle
from .guidance.nsb import GuidanceOutput
from .metrics import (
    EpisodeTally,
    barycenter_error,
    contact_pairs,
    control_effort,
    formation_error,
    update_tally,
    vessel_clearance,
)
from .simulation import FleetSimulation, FleetState, StepRecord, episode_seeds
from .world import World, sample_worlds

__all__ = ["FINAL_WINDOW_S", "MissionRecord", "MissionRecorder", "run_mission", "summarize"]


@dataclass(frozen=True)
class MissionRecord:
    """A recorded mission of B episodes over T guidance steps (plus the initial state).

    Attributes:
        config: the mission config.
        seeds: episode seeds, length B.
        time: s, shape (T + 1,).
        eta: poses, shape (T + 1, B, n, 3).
        nu: body velocities, shape (T + 1, B, n, 3).
        offsets: assigned formation offsets, m, shape (T + 1, B, n, 2).
        sigma_bd: desired barycenter, m, shape (T + 1, B, 2).
        obstacle_error: Fig. 5 quantity per vessel, m, shape (T, B, n).
        obstacle_active: active avoidance tasks per vessel, shape (T, B, n).
        min_vessel_distance: per vessel and step, m, shape (T, B, n).
        min_obstacle_distance: per vessel and step, m, shape (T, B, n) (+inf: no obstacle).
        collisions: contact onsets (pairs coming into contact) per step, shape (T, B).
        control_effort: per step, shape (T, B).
        obstacles: obstacle segments for drawing, shape (O, K, 2, 2) (episode 0).
        alive: the vessels not lost (faults), shape (T + 1, B, n) bool; the errors, the
            summary and the acceptance checks are the survivors'.
    """

    config: FleetConfig
    seeds: list[int | None]
    time: np.ndarray
    eta: np.ndarray
    nu: np.ndarray
    offsets: np.ndarray
    sigma_bd: np.ndarray
    obstacle_error: np.ndarray
    obstacle_active: np.ndarray
    min_vessel_distance: np.ndarray
    min_obstacle_distance: np.ndarray
    collisions: np.ndarray
    control_effort: np.ndarray
    obstacles: np.ndarray
    alive: np.ndarray

    @property
    def formation_error(self) -> np.ndarray:
        """Formation error per step, m, shape (T + 1, B)."""
        t, b, n, _ = self.eta.shape
        pos = self.eta[..., :2].reshape(t * b, n, 2)
        alive = None if self.alive.all() else self.alive.reshape(t * b, n)
        return formation_error(pos, self.offsets.reshape(t * b, n, 2), alive).reshape(t, b)

    @property
    def barycenter_error(self) -> np.ndarray:
        """Barycenter error per step, m, shape (T + 1, B)."""
        t, b, n, _ = self.eta.shape
        alive = None if self.alive.all() else self.alive.reshape(t * b, n)
        pos = self.eta[..., :2].reshape(t * b, n, 2)
        return barycenter_error(pos, self.sigma_bd.reshape(t * b, 2), alive).reshape(t, b)


class MissionRecorder:
    """Accumulates a :class:`MissionRecord` one guidance step at a time.

    ``run_mission`` drives it with NSB; any other loop over a
    :class:`~usv_formation_env.simulation.FleetSimulation` (an environment, another
    policy) can feed it the same way, so that the summaries and acceptance checks apply.

    Args:
        sim: the simulation being recorded.
        state: its initial state.
        seeds: the episode seeds, one per episode of the batch.
    """

    def __init__(self, sim: FleetSimulation, state: FleetState, seeds: Sequence[int | None]) -> None:
        self._sim = sim
        self._seeds = list(seeds)
        self._hull = sim.config.vessel.hull_radius
        self._safe_distance = sim.config.guidance.safe_distance
        self._tally = EpisodeTally.empty(len(self._seeds), sim.config.n_vessels, sim.world.obstacles.num_obstacles)
        self._rows: dict[str, list[Any]] = {name: [] for name in _STATE_FIELDS + _STEP_FIELDS}
        self._add_state(state)

    def _add_state(self, state: FleetState) -> None:
        rows = self._rows
        rows["time"].append(state.time[0])
        rows["eta"].append(state.eta)
        rows["nu"].append(state.nu)
        rows["offsets"].append(state.offsets)
        rows["sigma_bd"].append(self._sim.barycenter_reference(state.time)[0])
        rows["alive"].append(np.ones(state.eta.shape[:2], dtype=bool) if state.faults is None else state.faults.alive)

    def add(self, guidance: GuidanceOutput, state: FleetState, record: StepRecord) -> None:
        """Record one step: the guidance computed before it, the state after it, what happened in it."""
        alive = None if state.faults is None else state.faults.alive
        ves, obs = contact_pairs(record.min_vessel_distance, record.min_obstacle_distance, self._hull, alive)
        effort = control_effort(record.tau_mean_square, alive)
        clearance = vessel_clearance(record.min_vessel_distance, record.min_obstacle_distance, alive)
        tally = update_tally(self._tally, ves, obs, clearance, self._safe_distance, effort)
        onsets = tally.collisions - self._tally.collisions  # pairs coming into contact, not steps in contact
        self._tally = tally
        self._add_state(state)
        rows = self._rows
        rows["obstacle_error"].append(guidance.obstacle_error)
        rows["obstacle_active"].append(guidance.obstacle_tasks.active.sum(axis=-1))
        rows["min_vessel_distance"].append(record.min_vessel_distance.min(axis=-1))
        min_obstacle = record.min_obstacle_distance.min(axis=-1, initial=np.inf)
        rows["min_obstacle_distance"].append(min_obstacle if alive is None else np.where(alive, min_obstacle, np.inf))
        rows["collisions"].append(onsets)
        rows["control_effort"].append(effort)

    def finish(self) -> MissionRecord:
        """The record of everything added so far."""
        arrays = {name: np.asarray(rows) if name == "time" else np.stack(rows) for name, rows in self._rows.items()}
        return MissionRecord(
            config=self._sim.config, seeds=self._seeds, obstacles=self._sim.world.obstacles.segments[0], **arrays
        )


_STATE_FIELDS = ["time", "eta", "nu", "offsets", "sigma_bd", "alive"]
_STEP_FIELDS = [
    "obstacle_error",
    "obstacle_active",
    "min_vessel_distance",
    "min_obstacle_distance",
    "collisions",
    "control_effort",
]


def run_mission(
    config: FleetConfig,
    seed: int | Sequence[int | None] | None = 0,
    batch_size: int | None = None,
    progress: Callable[[int, int], Any] | None = None,
) -> MissionRecord:
    """Simulate the whole mission under NSB guidance.

    Args:
        config: the mission; with a ``world_sampler`` (a procedural scenario) each
            episode's world is drawn from its seed, as the environments draw it.
        seed: episode seeds (a sequence) or a first seed (an int, see
            :func:`~usv_formation_env.simulation.episode_seeds`).
        batch_size: number of episodes when ``seed`` is an int (default 1).
        progress: called as ``progress(step, total)`` after every guidance step.
    """
    if batch_size is None:
        batch_size = 1 if seed is None or isinstance(seed, int | np.integer) else len(seed)  # type: ignore[arg-type]
    seeds = episode_seeds(seed, batch_size)
    if config.world_sampler is None:
        sim = FleetSimulation(config, batch_size=batch_size)
    else:  # a procedural scenario: each seed meets the world the environments give it
        sim = FleetSimulation(config, world=World.stack(sample_worlds(config.world_sampler, config, seeds)))
    state = sim.reset(seeds)
    recorder = MissionRecorder(sim, state, seeds)
    steps = config.simulation.guidance_steps
    for k in range(steps):
        guidance = sim.guidance(state)
        state, record = sim.step(state, guidance.velocity)
        recorder.add(guidance, state, record)
        if progress is not None:
            progress(k + 1, steps)
    return recorder.finish()


def summarize(record: MissionRecord, episode: int = 0) -> dict[str, Any]:
    """Episode summary: the keys of ``metrics.json``.

    The ``final_*`` quantities are taken over the final window of the episodes module
    (:func:`~usv_formation_env.episodes.final_window`: the states after the last 10 s
    of steps), the final errors by its :func:`~usv_formation_env.episodes.error_means`;
    after a vessel loss they are the survivors' (the vessels alive at the end), and
    ``survivors`` counts them.
    """
    b = episode
    steps = len(record.time) - 1
    window = np.arange(1 + final_window(steps, record.config.simulation.guidance_dt).start, steps + 1)  # state indices
    survivors = record.alive[-1, b]
    pos = record.eta[window, b][:, survivors, :2]
    psi = record.eta[window, b][:, survivors, 2]
    r = record.nu[window, b][:, survivors, 2]
    current = np.asarray(record.config.current)
    into_current = float(np.arctan2(-current[1], -current[0]))
    mean_heading = np.angle(np.mean(np.exp(1j * psi), axis=0))  # per vessel, rad
    fleet_heading = float(np.angle(np.mean(np.exp(1j * psi))))
    offset = (pos.mean(axis=1) - record.sigma_bd[window, b]).mean(axis=0)
    min_obstacle = float(np.min(record.min_obstacle_distance[:, b]))
    errors = error_means(record.formation_error[1:, b], record.barycenter_error[1:, b], record.config.simulation.guidance_dt)
    fault_keys = {"survivors": int(survivors.sum())} if record.config.faults.active else {}
    return {
        "seed": record.seeds[b],
        "collisions": int(record.collisions[:, b].sum()),
        "min_vessel_distance_m": float(np.min(record.min_vessel_distance[:, b])),
        "min_obstacle_distance_m": min_obstacle if np.isfinite(min_obstacle) else None,
        "final_formation_error_m": errors["final_formation_error_m"],
        "final_barycenter_error_m": errors["final_barycenter_error_m"],
        "final_barycenter_offset_m": [float(offset[0]), float(offset[1])],
        "final_heading_deg": float(np.degrees(fleet_heading)),
        "final_heading_error_deg": float(np.degrees(np.max(np.abs(wrap_angle(mean_heading - into_current))))),
        "final_max_yaw_rate_rad_s": float(np.max(np.mean(np.abs(r), axis=0))),
        "final_peak_yaw_rate_rad_s": float(np.max(np.abs(r))),
        "obstacle_task_active_fraction": float(np.mean(record.obstacle_active[:, b] > 0)),
        "control_effort": float(np.mean(record.control_effort[:, b])),
        **fault_keys,
    }
