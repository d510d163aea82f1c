"""Faults of the fleet and an uncertain sea: what :class:`~usv_formation_env.config.FaultConfig` switches on.

The models (every one off by default; ``docs/faults.md`` has the whole story):

- **Vessel loss.** At its loss time a vessel's actuator limits drop to zero for good:
  it drifts with the current, a hull that the others keep avoiding (their
  vessel-avoidance task sees it as before, a moving disc at its position), and it
  leaves the formation: the slots are re-assigned over the survivors with a template of
  n - k slots, and the barycenter and formation tasks run over the survivors.
- **Degraded actuators.** At its time a vessel's surge force and yaw moment limits drop
  to fractions of their nominal values.
- **Degraded sensing.** Every vessel perceives the fleet through a picture of its own:
  its own state with noise, every other vessel's state ``neighbour_delay_steps``
  guidance steps late, with noise, and held (the last value received) when that link's
  update is dropped. The NSB guidance and the observations of the learned policies read
  the same pictures (one code path): the comparison of controllers under faults is who
  degrades more gracefully on the same information. The maneuvering controller and
  the physics use the true state (the onboard inner loop), and the reward and metrics
  score the truth.
- **Varying current.** The current's magnitude and direction each follow a first-order
  Gauss-Markov process about the constant current (Fossen, Handbook of Marine Craft
  Hydrodynamics and Motion Control, 2011, sec. 8.3: V_dot + mu V = w, w white noise).

Survivors' formation in the core's coordinates: the NSB tasks, the observations and the
score take the barycenter of all n vessels. With the survivors' barycenter p_s, the
barycenter of all hulls p_a and Delta = p_s - p_a, the survivors' slot offsets d_i
(zero mean over the survivors) and the reference sigma_b,d enter the core as

    d'_i = d_i + Delta (survivor),   d'_j = p_j - p_a (lost),   sigma'_b,d = sigma_b,d - Delta,

so that the slot error d'_i - (p_i - p_a) = d_i - (p_i - p_s) of a survivor is its
error in the survivors' formation, a lost vessel's is zero, the offsets d' have zero
mean over all n (J_b's null space, as eq. 10 needs), and the barycenter error
sigma'_b,d - p_a = sigma_b,d - p_s is the survivors'. Eq. (6) with these inputs is
exactly the survivors' NSB (:func:`fleet_frame`); the lost vessels' commands are
discarded. With the strict-priority (augmented) composition the barycenter constraint
stays the mean over every hull, a small difference only while a survivor's avoidance
task is active.

Randomness: each episode draws from its own generator, :func:`episode_fault_rng` of the
episode seed, a stream apart from those of the initial poses and of the world; the
per-step draws (noise, drops, the current's white noise) advance it, so stepping the
same state twice draws different noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from .config import FaultConfig, FleetConfig
from .guidance.nsb import GuidanceOutput, ObstacleTasks
from .obstacles import ObstacleField
from .state import FleetState

__all__ = [
    "FAULT_STREAM",
    "FaultState",
    "FleetView",
    "actuator_limits",
    "apply_events",
    "barycenter_shift",
    "current_force",
    "draw_faults",
    "episode_fault_rng",
    "fleet_frame",
    "fleet_view",
    "restart_faults",
    "step_faults",
]

FAULT_STREAM = 2
"""Spawn key of the fault stream of an episode seed (the world sampler's is 1, the initial poses use the seed itself)."""
PICTURE_FIELDS = 6
"""A perceived vessel state: [n (m), e (m), psi (rad), u (m/s), v (m/s), r (rad/s)]."""
_NOISY_POSITION = (0, 1)
_NOISY_VELOCITY = (3, 4)


def episode_fault_rng(seed: int | None) -> np.random.Generator:
    """The generator of episode seed ``seed``'s faults (fresh entropy for None): spawn key :data:`FAULT_STREAM`."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(FAULT_STREAM,)))


@dataclass(frozen=True)
class FaultState:
    """The faults of a batch of B episodes of n vessels; part of :class:`~usv_formation_env.state.FleetState`.

    Attributes:
        alive: vessels not lost, (B, n) bool.
        loss_vessel: the vessel each episode loses, -1 for none, (B,) int.
        loss_time: when, s (+inf for none), (B,).
        actuator_vessel: the vessel whose actuators degrade, -1 for none, (B,) int.
        actuator_time: when, s (+inf for none), (B,).
        tau_limit: the present actuator limits [|tau1| (N), |tau3| (N m)] of each vessel,
            +inf for none, 0 for a lost vessel, (B, n, 2).
        current_deviation: the Gauss-Markov states [magnitude (N), direction (rad)] of
            the current about the world's constant current, (B, 2).
        history: the true states of the last ``neighbour_delay_steps`` + 1 guidance
            steps, oldest first, (B, k + 1, n, 6) in the fields of
            :data:`PICTURE_FIELDS`; (B, 0, n, 6) without degraded sensing.
        picture: what vessel i perceives of vessel j, (B, n, n, 6) (row i: observer i);
            (B, 0, n, 6) without degraded sensing.
        rngs: each episode's generator (:func:`episode_fault_rng`), advanced by the
            per-step draws.

    The dataclass is frozen but ``rngs`` is not a value: it is the one mutable part of
    the state. The per-step draws (:func:`step_faults`: the sensing noise and drops, the
    current's white noise) advance the generators in place, and the states that
    :func:`step_faults`, :func:`apply_events`, :func:`restart_faults` and
    :func:`dataclasses.replace` return share them with the state they came from. A
    ``FaultState`` is therefore a snapshot of its arrays but not of its random streams:
    stepping the same state twice draws different noise, and an older state, stepped
    again, does not replay its step. To replay, step a ``copy.deepcopy`` of the state
    (it copies the generators).
    """

    alive: np.ndarray
    loss_vessel: np.ndarray
    loss_time: np.ndarray
    actuator_vessel: np.ndarray
    actuator_time: np.ndarray
    tau_limit: np.ndarray
    current_deviation: np.ndarray
    history: np.ndarray
    picture: np.ndarray
    rngs: tuple[np.random.Generator, ...]


def _draw_event(rng: np.random.Generator, vessel, time, probability: float, n: int) -> tuple[int, float]:
    """(vessel index, time) of one fault of one episode, or (-1, inf) when it is off or does not strike."""
    if vessel is None or probability <= 0.0:
        return -1, np.inf
    strikes = probability >= 1.0 or rng.random() < probability
    index = int(rng.integers(n)) if vessel == "random" else int(vessel)
    when = float(rng.uniform(time[0], time[1])) if isinstance(time, tuple) else float(time)
    return (index, when) if strikes else (-1, np.inf)


def _true_states(eta: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """The fields of :data:`PICTURE_FIELDS` of every vessel, (B, n, 6)."""
    return np.concatenate([eta, nu], axis=-1)


def _received(faults: FaultConfig, rngs: Sequence[np.random.Generator], history: np.ndarray, held: np.ndarray | None):
    """The pictures after one guidance step: the delayed states with fresh noise, or the held ones where dropped.

    ``history`` (B, k + 1, n, 6), oldest first: a vessel's own row reads the newest
    state, the others the oldest (k steps late). ``held``: the pictures before the step,
    None at reset (nothing is dropped then).
    """
    batch, _, n, _ = history.shape
    eye = np.eye(n, dtype=bool)
    fresh = np.where(eye[None, :, :, None], history[:, -1, None, :, :], history[:, 0, None, :, :])
    noise = np.zeros((batch, n, n, PICTURE_FIELDS))
    drop = np.zeros((batch, n, n), dtype=bool)
    for b, rng in enumerate(rngs):  # one draw per episode from its own stream
        draws = rng.standard_normal((n, n, 4))
        noise[b][..., _NOISY_POSITION] = faults.position_noise * draws[..., :2]
        noise[b][..., _NOISY_VELOCITY] = faults.velocity_noise * draws[..., 2:]
        if held is not None and faults.neighbour_drop_probability > 0.0:
            drop[b] = rng.random((n, n)) < faults.neighbour_drop_probability
    drop &= ~eye
    picture = fresh + noise
    return picture if held is None else np.where(drop[..., None], held, picture)


def actuator_limits(config: FleetConfig, alive: np.ndarray, degraded: np.ndarray) -> np.ndarray:
    """The actuator limits [N, N m] of each vessel, (B, n, 2): +inf, degraded fractions, or 0 when lost.

    The nominal limits are ``ControllerConfig.max_surge_force`` / ``max_yaw_moment``, or
    when unlimited the thrust action's full scale ``EnvConfig.thrust_surge_limit`` /
    ``thrust_yaw_limit``.
    """
    ctrl, env, faults = config.controller, config.env, config.faults
    nominal = np.array(
        [
            env.thrust_surge_limit if ctrl.max_surge_force is None else ctrl.max_surge_force,
            env.thrust_yaw_limit if ctrl.max_yaw_moment is None else ctrl.max_yaw_moment,
        ]
    )
    fraction = np.array([faults.surge_limit_fraction, faults.yaw_limit_fraction])
    limit = np.where(degraded[..., None], fraction * nominal, np.inf)
    return np.where(alive[..., None], limit, 0.0)


def draw_faults(config: FleetConfig, seeds: Sequence[int | None], eta: np.ndarray, nu: np.ndarray) -> FaultState:
    """The faults of new episodes, one per seed, starting at ``eta``, ``nu`` (len(seeds), n, 3)."""
    faults = config.faults
    n = config.n_vessels
    rngs = tuple(episode_fault_rng(seed) for seed in seeds)
    events = [
        (
            _draw_event(rng, faults.loss_vessel, faults.loss_time, faults.loss_probability, n),
            _draw_event(rng, faults.actuator_vessel, faults.actuator_time, faults.actuator_probability, n),
        )
        for rng in rngs
    ]
    batch = len(seeds)
    alive = np.ones((batch, n), dtype=bool)
    sensing = faults.degraded_sensing
    history = np.repeat(_true_states(eta, nu)[:, None], faults.neighbour_delay_steps + 1 if sensing else 0, axis=1)
    picture = _received(faults, rngs, history, None) if sensing else np.zeros((batch, 0, n, PICTURE_FIELDS))
    return FaultState(
        alive=alive,
        loss_vessel=np.array([loss[0] for loss, _ in events], dtype=np.int64),
        loss_time=np.array([loss[1] for loss, _ in events]),
        actuator_vessel=np.array([act[0] for _, act in events], dtype=np.int64),
        actuator_time=np.array([act[1] for _, act in events]),
        tau_limit=actuator_limits(config, alive, np.zeros((batch, n), dtype=bool)),
        current_deviation=np.zeros((batch, 2)),
        history=history,
        picture=picture,
        rngs=rngs,
    )


def restart_faults(state: FaultState, episodes: np.ndarray, fresh: FaultState) -> FaultState:
    """``state`` with the rows ``episodes`` replaced by ``fresh`` (a :class:`FaultState` of len(episodes) rows)."""

    def put(old: np.ndarray, new: np.ndarray) -> np.ndarray:
        out = old.copy()
        out[episodes] = new
        return out

    rngs = list(state.rngs)
    for k, b in enumerate(episodes):
        rngs[int(b)] = fresh.rngs[k]
    arrays = {
        name: put(getattr(state, name), getattr(fresh, name))
        for name in ("alive", "loss_vessel", "loss_time", "actuator_vessel", "actuator_time", "tau_limit")
    }
    arrays.update(
        current_deviation=put(state.current_deviation, fresh.current_deviation),
        history=put(state.history, fresh.history),
        picture=put(state.picture, fresh.picture),
    )
    return FaultState(**arrays, rngs=tuple(rngs))


def apply_events(config: FleetConfig, state: FaultState, time: np.ndarray) -> tuple[FaultState, np.ndarray]:
    """The faults after the events due at ``time`` (B,), s, and the episodes that lost a vessel just now (B,) bool.

    A fault strikes at the first guidance step boundary at or after its time.
    """
    n = state.alive.shape[1]
    vessel = np.arange(n)
    due = time + 1e-9 >= state.loss_time
    alive = state.alive & ~(due[:, None] & (vessel == state.loss_vessel[:, None]))
    degraded = (time + 1e-9 >= state.actuator_time)[:, None] & (vessel == state.actuator_vessel[:, None])
    lost_now = (alive != state.alive).any(axis=1)
    limits = actuator_limits(config, alive, degraded)
    if not lost_now.any() and np.array_equal(limits, state.tau_limit):
        return state, lost_now
    return replace(state, alive=alive, tau_limit=limits), lost_now


def current_force(current: np.ndarray, state: FaultState) -> np.ndarray:
    """The current force w of each episode now, N, (B, 2): the world's ``current`` (B, 2) varied by the Gauss-Markov states."""
    magnitude = np.maximum(np.hypot(current[:, 0], current[:, 1]) + state.current_deviation[:, 0], 0.0)
    direction = np.arctan2(current[:, 1], current[:, 0]) + state.current_deviation[:, 1]
    return np.stack([magnitude * np.cos(direction), magnitude * np.sin(direction)], axis=-1)


def _gauss_markov(faults: FaultConfig, deviation: np.ndarray, rngs: Sequence[np.random.Generator], dt: float) -> np.ndarray:
    """One exact step of dx/dt = -x / T + white noise over dt, s, with stationary standard deviations sigma.

    x_{k+1} = a x_k + sigma sqrt(1 - a^2) xi, a = exp(-dt / T), xi ~ N(0, 1): the
    first-order Gauss-Markov process V_dot + mu V = w of Fossen (2011, sec. 8.3),
    mu = 1 / T, sampled without discretisation error.
    """
    a = np.exp(-dt / faults.current_time_constant)
    sigma = np.array([faults.current_magnitude_std, faults.current_direction_std])
    xi = np.stack([rng.standard_normal(2) for rng in rngs]) if rngs else np.zeros((0, 2))
    return a * deviation + sigma * np.sqrt(1.0 - a * a) * xi


def step_faults(config: FleetConfig, state: FaultState, eta: np.ndarray, nu: np.ndarray) -> FaultState:
    """The faults one guidance step later, the fleet having reached ``eta``, ``nu`` (B, n, 3)."""
    faults = config.faults
    changes: dict[str, np.ndarray] = {}
    if faults.varying_current:
        changes["current_deviation"] = _gauss_markov(faults, state.current_deviation, state.rngs, config.simulation.guidance_dt)
    if faults.degraded_sensing:
        history = np.concatenate([state.history[:, 1:], _true_states(eta, nu)[:, None]], axis=1)
        changes.update(history=history, picture=_received(faults, state.rngs, history, state.picture))
    return replace(state, **changes) if changes else state


def _fleet_means(positions: np.ndarray, alive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Barycenter of every hull and of the survivors, m, each (B, 2)."""
    weight = alive[..., None].astype(float)
    survivors = (positions * weight).sum(axis=1) / np.maximum(weight.sum(axis=1), 1.0)
    return positions.mean(axis=1), survivors


def barycenter_shift(positions: np.ndarray, alive: np.ndarray) -> np.ndarray:
    """Delta = p_s - p_a, the survivors' barycenter minus that of every hull, m, (B, 2)."""
    every, survivors = _fleet_means(positions, alive)
    return survivors - every


def fleet_frame(
    positions: np.ndarray, offsets: np.ndarray, alive: np.ndarray, sigma_bd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The survivors' formation in the core's all-vessel coordinates: (d', sigma'_b,d) of the module docstring.

    Args:
        positions: (B, n, 2), m.
        offsets: the survivors' slot offsets from their barycenter (0 for a lost vessel), (B, n, 2), m.
        alive: (B, n) bool.
        sigma_bd: the desired barycenter, (B, 2), m.
    """
    every, survivors = _fleet_means(positions, alive)
    delta = survivors - every
    effective = np.where(alive[..., None], offsets + delta[:, None, :], positions - every[:, None, :])
    return effective, sigma_bd - delta


def _repeat_field(field: ObstacleField, n: int) -> ObstacleField:
    return ObstacleField(
        segments=np.repeat(field.segments, n, axis=0),
        valid=np.repeat(field.valid, n, axis=0),
        orientation=np.repeat(field.orientation, n, axis=0),
    )


@dataclass(frozen=True)
class FleetView:
    """What the guidance and the observations read of a faulted fleet: the core's inputs and how to read its outputs.

    Without degraded sensing the batch is the fleet's (B); with it the batch is B n, row
    b n + i the picture of vessel i of episode b, and :meth:`own` keeps each vessel's
    row of its own picture.

    Attributes:
        state: the fleet state that the core reads (eta, nu and offsets as seen), batch B or B n.
        sigma_bd: the desired barycenter in the core's coordinates, (B, 2) or (B n, 2), m.
        sigma_dot_bd: its rate, m/s, same batch.
        field: the obstacles, same batch.
        observers: n when each row is one vessel's picture, else 1.
        alive: (B, n) bool.
    """

    state: FleetState
    sigma_bd: np.ndarray
    sigma_dot_bd: np.ndarray
    field: ObstacleField
    observers: int
    alive: np.ndarray

    def own(self, values: np.ndarray) -> np.ndarray:
        """Each vessel's entry of its own picture: (B n, n, ...) -> (B, n, ...); (B, n, ...) unchanged."""
        if self.observers == 1:
            return values
        n = self.observers
        rows = values.reshape(-1, n, n, *values.shape[2:])
        return rows[:, np.arange(n), np.arange(n)]

    def guidance(self, out: GuidanceOutput) -> GuidanceOutput:
        """The NSB output of this view as the fleet's: own rows, lost vessels commanded to rest.

        With degraded sensing each vessel computes its own barycenter velocity; the
        output holds their mean over the survivors.
        """
        velocity = np.where(self.alive[..., None], self.own(out.velocity), 0.0)
        v_b = out.barycenter_velocity
        if self.observers > 1:
            weight = self.alive[..., None].astype(float)
            v_b = (v_b.reshape(-1, self.observers, 2) * weight).sum(axis=1) / np.maximum(weight.sum(axis=1), 1.0)
        tasks = out.obstacle_tasks
        own_tasks = ObstacleTasks(**{name: self.own(getattr(tasks, name)) for name in ObstacleTasks.__dataclass_fields__})
        return GuidanceOutput(
            velocity=velocity,
            barycenter_velocity=v_b,
            formation_velocity=self.own(out.formation_velocity),
            obstacle_tasks=own_tasks,
            obstacle_error=self.own(out.obstacle_error),
        )


def fleet_view(
    state: FleetState, faults: FaultConfig, sigma_bd: np.ndarray, sigma_dot_bd: np.ndarray, field: ObstacleField
) -> FleetView:
    """The :class:`FleetView` of a fleet state with faults (``state.faults`` not None)."""
    fault_state: FaultState = state.faults
    alive = fault_state.alive
    if not faults.degraded_sensing:
        offsets, sigma = fleet_frame(state.positions, state.offsets, alive, sigma_bd)
        return FleetView(replace(state, offsets=offsets), sigma, sigma_dot_bd, field, 1, alive)
    batch, n = alive.shape
    picture = fault_state.picture.reshape(batch * n, n, PICTURE_FIELDS)
    eta = np.ascontiguousarray(picture[..., :3])
    known = np.repeat(alive, n, axis=0)  # every vessel knows who is lost
    offsets, sigma = fleet_frame(eta[..., :2], np.repeat(state.offsets, n, axis=0), known, np.repeat(sigma_bd, n, axis=0))
    seen = replace(
        state,
        time=np.repeat(state.time, n),
        eta=eta,
        nu=np.ascontiguousarray(picture[..., 3:]),
        offsets=offsets,
        faults=None,
    )
    return FleetView(seen, sigma, np.repeat(sigma_dot_bd, n, axis=0), _repeat_field(field, n), n, alive)
