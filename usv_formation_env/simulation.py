"""The fleet simulation: a batch of B episodes of n vessels, advanced one guidance step at a time.

One guidance (decision) step of ``guidance_dt`` holds a command (an NED velocity per
vessel, or thrusts) constant; inside it the maneuvering controller runs every
``control_dt`` and RK4 integrates the dynamics every ``dt``. Every environment
adapter, the reproduction and the benchmark go through :class:`FleetSimulation`; the
single episode is the batch of one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from . import faults
from .backend import NumpyBackend, resolve_backend
from .config import ConfigError, FleetConfig
from .control import ControllerState, initial_controller_state
from .dynamics import VesselModel
from .guidance.nsb import GuidanceOutput
from .guidance.tasks import assign_slots_batched, formation_template, quintic_path
from .observation import Layout
from .state import FleetState, StepRecord
from .world import World

__all__ = ["FleetSimulation", "FleetState", "StepRecord", "episode_seeds", "make_backend", "resolve_backend"]


def make_backend(config: FleetConfig) -> NumpyBackend:
    """The backend that ``config.simulation.backend`` selects; numba is imported only for the compiled one."""
    if resolve_backend(config.simulation.backend) == "numba":
        from .kernels import NumbaBackend

        return NumbaBackend(config)
    return NumpyBackend(config)


def episode_seeds(seed: int | Sequence[int | None] | None, batch_size: int) -> list[int | None]:
    """Per-episode seeds: a sequence of B seeds, or an int s meaning [s, s+1, ..., s+B-1]."""
    if seed is None or isinstance(seed, int | np.integer):
        if seed is not None and isinstance(seed, bool):
            raise TypeError("seed must be an int, a sequence of ints or None, not a bool")
        return [None if seed is None else int(seed) + b for b in range(batch_size)]
    seeds = list(seed)
    if len(seeds) != batch_size:
        raise ValueError(f"got {len(seeds)} seeds for a batch of {batch_size} episodes")
    return [None if s is None else int(s) for s in seeds]


def _check_slot_spacing(template: np.ndarray, safe_distance: float) -> None:
    """Formation slots closer than the safe distance can never be reached by NSB.

    Each vessel's avoidance task (highest priority) keeps its neighbours ``safe_distance``
    away, so such a formation never forms and the fleet circles for ever.
    """
    diff = template[:, :, None, :] - template[:, None, :, :]
    dist = np.sqrt(np.einsum("bijc,bijc->bij", diff, diff))
    n = template.shape[1]
    dist[:, np.arange(n), np.arange(n)] = np.inf
    closest = float(dist.min())
    if closest < safe_distance:
        raise ConfigError(
            f"formation slots are {closest:.2f} m apart, closer than guidance.safe_distance={safe_distance} m: the "
            "obstacle-avoidance task keeps vessels that far apart, so the formation could never form; enlarge "
            "formation.size, use fewer vessels or lower safe_distance"
        )


class FleetSimulation:
    """Physics, maneuvering control and NSB guidance of a batch of episodes.

    Args:
        config: the mission.
        world: per-episode world; default: the config's, repeated ``batch_size`` times.
        batch_size: B, used when ``world`` is not given.
    """

    def __init__(self, config: FleetConfig, world: World | None = None, batch_size: int = 1) -> None:
        self.config = config
        self.world = world if world is not None else World.from_config(config, batch_size)
        if self.world.template.shape[1] != config.n_vessels:
            raise ValueError(f"world has {self.world.template.shape[1]} vessels, config has n_vessels={config.n_vessels}")
        _check_slot_spacing(self.world.template, config.guidance.safe_distance)
        self.model = VesselModel.from_config(config.vessel)
        self.batch_size = self.world.batch_size
        self.n_vessels = config.n_vessels
        self.backend = make_backend(config)
        self._reference_table: tuple[np.ndarray, ...] | None = None
        self._inverse_guidance_dt = 1.0 / config.simulation.guidance_dt
        self.faults_active = config.faults.active
        """Some fault model is on: the states carry a :class:`~usv_formation_env.faults.FaultState`."""

    # ----------------------------------------------------------------- reset
    def sample_initial_poses(self, seeds: Sequence[int | None], episodes: Sequence[int] | None = None) -> np.ndarray:
        """Random initial poses, shape (len(seeds), n, 3): see :class:`~usv_formation_env.config.InitialConfig`.

        ``seeds[k]`` draws the poses of episode ``episodes[k]`` (default: episode k) round
        that episode's path start.
        """
        init = self.config.initial
        episodes = range(len(seeds)) if episodes is None else episodes
        eta = np.zeros((len(seeds), self.n_vessels, 3))
        for b, (episode, seed) in enumerate(zip(episodes, seeds)):
            rng = np.random.default_rng(seed)
            centre = self.world.path_start[episode]
            placed: list[np.ndarray] = []
            attempts = 0
            while len(placed) < self.n_vessels:
                attempts += 1
                if attempts > 100_000:
                    raise RuntimeError(
                        f"cannot place {self.n_vessels} vessels {init.min_separation} m apart in a square of "
                        f"half-width {init.spread} m; increase InitialConfig.spread or lower min_separation"
                    )
                cand = centre + rng.uniform(-init.spread, init.spread, size=2)
                if all(np.hypot(*(cand - q)) >= init.min_separation for q in placed):
                    placed.append(cand)
            eta[b, :, :2] = placed
            eta[b, :, 2] = rng.uniform(-np.pi, np.pi, size=self.n_vessels)
        return eta

    def reset(self, seed: int | Sequence[int | None] | None = None, eta: np.ndarray | None = None) -> FleetState:
        """Initial state: random poses from the episode seeds, or the given poses ``eta`` (B, n, 3)."""
        seeds = episode_seeds(seed, self.batch_size)
        if eta is None:
            eta = self.sample_initial_poses(seeds)
        eta = np.array(eta, dtype=float)
        expected = (self.batch_size, self.n_vessels, 3)
        if eta.shape != expected:
            raise ValueError(f"eta has shape {eta.shape}, expected {expected}")
        time = np.zeros(self.batch_size)
        nu = np.zeros_like(eta)
        state = FleetState(
            time=time,
            eta=eta,
            nu=nu,
            controller=initial_controller_state(eta),
            offsets=np.zeros((self.batch_size, self.n_vessels, 2)),
            formation_angle=self.world.path_angle.copy(),
            assignment_time=time.copy(),
            faults=self._fault_events(faults.draw_faults(self.config, seeds, eta, nu), time) if self.faults_active else None,
        )
        return self.assign_slots(state, np.ones(self.batch_size, dtype=bool), full_search=True)

    def _fault_events(self, fault_state: faults.FaultState, time: np.ndarray) -> faults.FaultState:
        return faults.apply_events(self.config, fault_state, time)[0]

    def reset_episodes(
        self, state: FleetState, episodes: Sequence[int], seeds: Sequence[int | None], eta: np.ndarray | None = None
    ) -> FleetState:
        """``state`` with the episodes at indices ``episodes`` restarted and the others unchanged.

        Episode ``episodes[k]`` starts exactly as :meth:`reset` starts it: from the poses
        drawn from ``seeds[k]``, or from ``eta[k]`` when ``eta`` (len(episodes), n, 3) is given.
        """
        index = np.asarray(episodes, dtype=np.int64)
        if eta is None:
            eta = self.sample_initial_poses(seeds, index)
        fresh_eta = np.array(eta, dtype=float)
        if fresh_eta.shape != (len(index), self.n_vessels, 3):
            raise ValueError(f"eta has shape {fresh_eta.shape}, expected {(len(index), self.n_vessels, 3)}")
        fresh_ctrl = initial_controller_state(fresh_eta)
        ctrl = state.controller
        fault_state = state.faults
        if fault_state is not None:
            fresh = faults.draw_faults(self.config, seeds, fresh_eta, np.zeros_like(fresh_eta))
            fault_state = faults.restart_faults(fault_state, index, self._fault_events(fresh, np.zeros(len(index))))

        def put(old: np.ndarray, new: np.ndarray | float) -> np.ndarray:
            out = old.copy()
            out[index] = new
            return out

        restarted = FleetState(
            time=put(state.time, 0.0),
            eta=put(state.eta, fresh_eta),
            nu=put(state.nu, 0.0),
            controller=ControllerState(
                surge_integral=put(ctrl.surge_integral, fresh_ctrl.surge_integral),
                yaw_integral=put(ctrl.yaw_integral, fresh_ctrl.yaw_integral),
                course_command=put(ctrl.course_command, fresh_ctrl.course_command),
            ),
            offsets=put(state.offsets, 0.0),
            formation_angle=put(state.formation_angle, self.world.path_angle[index]),
            assignment_time=put(state.assignment_time, 0.0),
            faults=fault_state,
        )
        which = np.zeros(self.batch_size, dtype=bool)
        which[index] = True
        return self.assign_slots(restarted, which, full_search=True)

    # ---------------------------------------------------------- slot assignment
    def assign_slots(self, state: FleetState, which: np.ndarray, full_search: bool = False) -> FleetState:
        """(Re)assign formation slots for the episodes in ``which`` (B,) bool.

        A full search tries ``rotation_samples`` rotations of a circle over one symmetry
        sector; a re-run starts from the current rotation. A re-run replaces the current
        slots only if it lowers their summed squared distance by more than
        ``reassign_hysteresis`` (paper: "an optimization algorithm that takes care of
        the instantaneous configuration"; the hysteresis keeps sigma_dot_f,d = 0 between
        rare jumps). The episodes in ``which`` with the same number of vessels in the
        formation are solved in one
        :func:`~usv_formation_env.guidance.tasks.assign_slots_batched` call; after a
        vessel loss the survivors share a template of their own number of slots
        (``state.faults``), and a lost vessel's offset is 0.
        """
        offsets = state.offsets.copy()
        angles = state.formation_angle.copy()
        assigned = state.assignment_time.copy()
        episodes = np.flatnonzero(which)
        alive = None if state.faults is None else state.faults.alive[episodes]
        survivors = np.full(episodes.size, self.n_vessels) if alive is None else alive.sum(axis=1)
        for count in np.unique(survivors):
            group = survivors == count
            mask = None if count == self.n_vessels else alive[group]
            chosen, new_offsets, new_angle = self._assign_group(state, episodes[group], mask, int(count), full_search)
            if mask is not None:  # scatter the survivors' slots back; lost vessels have none
                scattered = np.zeros((len(chosen), self.n_vessels, 2))
                scattered[mask[np.isin(episodes[group], chosen)]] = new_offsets.reshape(-1, 2)
                new_offsets = scattered
            offsets[chosen], angles[chosen], assigned[chosen] = new_offsets, new_angle, state.time[chosen]
        return replace(state, offsets=offsets, formation_angle=angles, assignment_time=assigned)

    def _assign_group(
        self, state: FleetState, episodes: np.ndarray, mask: np.ndarray | None, count: int, full_search: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The slot assignment of ``episodes`` whose ``count`` vessels in ``mask`` (E, n) survive (None: every vessel).

        Returns the episodes whose slots change, their new offsets (E', count, 2) and angles (E',).
        """
        guidance = self.config.guidance
        positions = state.positions[episodes]
        offsets = state.offsets[episodes]
        template = self.world.template[episodes]
        if mask is not None:  # the survivors only, with a template of their number of slots
            positions = positions[mask].reshape(len(episodes), count, 2)
            offsets = offsets[mask].reshape(len(episodes), count, 2)
            shape = formation_template(self.config.formation.shape, count, self.config.formation.size)
            template = np.broadcast_to(shape, (len(episodes), count, 2))
        rel = positions - positions.mean(axis=1, keepdims=True)
        if self.world.rotate_formation:
            if full_search:
                samples = guidance.rotation_samples
                sector = 2.0 * np.pi / count
                candidates = state.formation_angle[episodes, None] + sector * np.arange(samples) / samples
            else:
                candidates = state.formation_angle[episodes, None]
        else:
            candidates = self.world.path_angle[episodes, None]
        new_offsets, new_angle, new_cost = assign_slots_batched(rel, template, candidates, self.world.rotate_formation)
        if not full_search:
            diff = rel - offsets
            current_cost = (diff * diff).reshape(len(episodes), -1).sum(axis=-1)
            better = new_cost < (1.0 - guidance.reassign_hysteresis) * current_cost
            episodes, new_offsets, new_angle = episodes[better], new_offsets[better], new_angle[better]
        return episodes, new_offsets, new_angle

    # -------------------------------------------------------------- guidance
    def barycenter_reference(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """sigma_b,d and its rate at ``time`` (B,), each (B, 2).

        When every episode follows the same path, the values at the mission's step times
        (0, dt, dt + dt, ... as the steps accumulate them) come from a table of the same
        :func:`~usv_formation_env.guidance.tasks.quintic_path` values (a test holds them
        bit for bit equal); other times are computed.
        """
        if self._reference_table is None:
            self._reference_table = self._build_reference_table()
        if self._reference_table:
            times, sigma, rate = self._reference_table
            if time.shape == (1,):  # one episode: the same lookup in scalar arithmetic, a few numpy calls fewer
                k = int(float(time[0]) * self._inverse_guidance_dt + 0.5)
                if k < len(times) and times[k] == time[0]:
                    return sigma[k : k + 1].copy(), rate[k : k + 1].copy()
            else:
                index = (time * self._inverse_guidance_dt + 0.5).astype(np.intp)
                if index.max(initial=0) < len(times) and (times[index] == time).all():
                    return sigma[index], rate[index]
        return quintic_path(time, self.world.path_start, self.world.path_goal, self.world.path_duration)

    def _build_reference_table(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | tuple[()]:
        world = self.world
        if not all(np.all(x == x[:1]) for x in (world.path_start, world.path_goal, world.path_duration)):
            return ()
        step, times = self.config.simulation.guidance_dt, [0.0]
        for _ in range(self.config.simulation.guidance_steps + 1):
            times.append(times[-1] + step)  # as FleetSimulation.step advances the time
        t = np.array(times)
        k = len(t)
        rep = lambda x: np.repeat(x[:1], k, axis=0)  # noqa: E731
        sigma, rate = quintic_path(t, rep(world.path_start), rep(world.path_goal), rep(world.path_duration))
        return t, sigma, rate

    def guidance(self, state: FleetState, reference: tuple[np.ndarray, np.ndarray] | None = None) -> GuidanceOutput:
        """The NSB velocity command for the current state (``reference``: its :meth:`barycenter_reference`, if known)."""
        sigma_bd, sigma_dot_bd = self.barycenter_reference(state.time) if reference is None else reference
        if state.faults is None:
            return self.backend.nsb(state, sigma_bd, sigma_dot_bd, self.world.obstacles)
        view = faults.fleet_view(state, self.config.faults, sigma_bd, sigma_dot_bd, self.world.obstacles)
        return view.guidance(self.backend.nsb(view.state, view.sigma_bd, view.sigma_dot_bd, view.field))

    def observations(
        self,
        layout: Layout,
        state: FleetState,
        reference: tuple[np.ndarray, np.ndarray],
        nsb_velocity: np.ndarray | None = None,
    ) -> np.ndarray:
        """The observations of ``state``, float32 (B, n, D), by the backend (:func:`~usv_formation_env.observation.build_observations`).

        ``reference``: its :meth:`barycenter_reference`; ``nsb_velocity``: the NSB
        command (B, n, 2) for the residual mode's fields, or None. With faults each
        vessel observes its picture of the fleet (:func:`~usv_formation_env.faults.fleet_view`)
        and a lost vessel's row is zero.
        """
        sigma_bd, sigma_dot_bd = reference
        if state.faults is None:
            return self.backend.observations(layout, state, sigma_bd, sigma_dot_bd, self.world.obstacles, nsb_velocity)
        view = faults.fleet_view(state, self.config.faults, sigma_bd, sigma_dot_bd, self.world.obstacles)
        command = None if nsb_velocity is None else np.repeat(nsb_velocity, view.observers, axis=0)
        seen = view.own(self.backend.observations(layout, view.state, view.sigma_bd, view.sigma_dot_bd, view.field, command))
        return np.where(view.alive[..., None], seen, np.float32(0.0))

    # ------------------------------------------------------------------ step
    def current(self, state: FleetState) -> np.ndarray:
        """The current force w of each episode in ``state``, N, (B, 2): the world's, varied by a fault model."""
        if state.faults is None or not self.config.faults.varying_current:
            return self.world.current
        return faults.current_force(self.world.current, state.faults)

    def step(self, state: FleetState, velocity_command: np.ndarray) -> tuple[FleetState, StepRecord]:
        """Advance one guidance step with an NED velocity command (B, n, 2), m/s."""
        return self._advance(state, np.asarray(velocity_command, dtype=float), thrust=False)

    def step_thrust(self, state: FleetState, tau: np.ndarray) -> tuple[FleetState, StepRecord]:
        """Advance one guidance step with direct forces [tau1 (N), tau3 (N m)], (B, n, 2).

        The maneuvering controller is bypassed; its state is kept unchanged.
        """
        return self._advance(state, np.asarray(tau, dtype=float), thrust=True)

    def _advance(self, state: FleetState, command: np.ndarray, thrust: bool) -> tuple[FleetState, StepRecord]:
        expected = (self.batch_size, self.n_vessels, 2)
        if command.shape != expected:
            raise ValueError(f"command has shape {command.shape}, expected {expected}")
        world = self.world
        fault_state = state.faults
        current = self.current(state)
        tau_limit = None if fault_state is None else fault_state.tau_limit
        eta, nu, ctrl, tau_sq, min_ves, min_obs = self.backend.advance(
            state, command, thrust, current, world.obstacles, tau_limit
        )
        new_state = FleetState(
            time=state.time + self.config.simulation.guidance_dt, eta=eta, nu=nu, controller=ctrl, offsets=state.offsets,
            formation_angle=state.formation_angle, assignment_time=state.assignment_time, faults=fault_state,
        )  # fmt: skip
        if fault_state is not None:
            stepped = faults.step_faults(self.config, fault_state, eta, nu)
            stepped, lost_now = faults.apply_events(self.config, stepped, new_state.time)
            new_state = replace(new_state, faults=stepped)
            if lost_now.any():  # the survivors re-form: a full assignment over their n - k slots
                new_state = self.assign_slots(new_state, lost_now, full_search=True)
        n_ctrl = self.config.simulation.control_steps_per_guidance
        period = self.config.guidance.reassign_period
        if period > 0.0:
            due = new_state.time - new_state.assignment_time >= period - 1e-9
            if np.any(due):
                new_state = self.assign_slots(
                    replace(new_state, assignment_time=np.where(due, new_state.time, new_state.assignment_time)), due
                )
        record = StepRecord(tau_mean_square=tau_sq / n_ctrl, min_vessel_distance=min_ves, min_obstacle_distance=min_obs)
        return new_state, record
