"""The environment step for B independent episodes: actions in, observations, rewards and infos out.

:class:`BatchedFleetEnv` is the one implementation of the RL environment. It decodes
the actions (:mod:`~usv_formation_env.actions`), advances the simulation core
(:class:`~usv_formation_env.simulation.FleetSimulation`), scores the step
(:func:`~usv_formation_env.reward.score_step`, by the simulation's backend), builds the observations
(:mod:`~usv_formation_env.observation`), keeps each episode's bookkeeping and restarts
finished episodes. Every adapter runs it: the PettingZoo env ``usv_formation_v0`` is
the batch of one without automatic reset, the stable-baselines3 ``VecEnv`` and the
Gymnasium ``VectorEnv`` are batches of B with automatic reset. It imports numpy and
the core only.

Creating
--------
``usv_formation_env.batched_env(scenario=None, num_envs=B, action_mode=None,
config=None, world_sampler=None, exclude_seeds=None, autoreset=True, **overrides)``
takes the arguments of ``usv_formation_env.parallel_env``, with the same defaults:

- ``scenario``: a name of ``usv_formation_env.SCENARIOS``; None (the default) is
  ``"paper2006"`` (:data:`~usv_formation_env.scenarios.DEFAULT_SCENARIO`), and must stay
  None with a ready config;
- ``overrides``: the keyword overrides of :func:`~usv_formation_env.make_config`;
- ``config``: a ready :class:`~usv_formation_env.config.FleetConfig` instead of a scenario
  and overrides, or a nested mapping applied after the overrides;
- ``action_mode``: None keeps ``config.env.action_mode`` (default ``"velocity"``);
- ``world_sampler``: ``f(config, rng) -> World`` drawing every episode's world; None
  keeps ``config.world_sampler``, which :func:`~usv_formation_env.make_config` sets for a
  procedural scenario, so a scenario name and its ``make_config`` config draw the same
  worlds for the same seeds;

and its own:

- ``num_envs``: B, the number of episodes stepped together;
- ``exclude_seeds``: episode seeds never to run (e.g. held-out evaluation seeds); a
  seed in it is replaced by the next draw of its slot's generator;
- ``autoreset``: restart an episode in the step that finishes it (default), or leave
  it finished until :meth:`BatchedFleetEnv.reset`.

Arrays
------
=========================  ==========================  ==============================================
``reset(seed)``            returns obs (B, n, D)       float32; D and the fields as in the PettingZoo
                                                       env's observation table (32, 34 in residual mode);
                                                       ``reset_infos`` then holds the initial metrics
``step(actions)``          actions (B, n, 2)           in [-1, 1]; the PettingZoo env's action modes;
                                                       NaN, inf, a wrong shape or dtype or a value
                                                       outside [-1, 1] raise ``ValueError`` naming the
                                                       episode and vessel, and change nothing
                           returns obs (B, n, D),      reward: the team reward of each episode (float64);
                           rewards (B,),               terminated / truncated as in the PettingZoo env
                           terminated (B,),
                           truncated (B,), infos
=========================  ==========================  ==============================================

``infos`` is a dict of arrays with a leading batch axis: ``"reward_terms"`` (a dict
of the named terms, each (B,)), ``"cost"`` (B,), ``"metrics"`` (the PettingZoo env's
metrics, each (B,)) and ``"episode_seed"`` (B,), all of the step just taken. When some
episode finished in the step and ``autoreset`` is on, that episode has already been
restarted: its row of ``obs`` is the first observation of the next episode, and
``infos["final_observation"]`` (B, n, D) holds the last observation of the finished
one (rows of unfinished episodes equal ``obs``); ``infos["done"]`` marks the rows, and
``reset_infos`` holds the initial metrics of the new episodes in those rows.

With a fault model on (``config.faults``, :mod:`usv_formation_env.faults`) the slots stay
fixed: ``infos["dead"]`` (B, n) bool marks the vessels lost, whose observation rows are
zero and whose actions are ignored (their actuators give nothing); the reward scores the
survivors, and ``infos["metrics"]`` also holds :data:`FAULT_METRICS` (``survivors``).

Seeding
-------
``reset(seed=s)`` starts episode b from seed ``s + b`` (or ``seed[b]`` for a sequence of
B seeds) exactly as ``parallel_env().reset(seed=s + b)`` starts; each slot then draws the
seed of its next episode from a generator seeded by its last explicit seed, as the
PettingZoo env's ``reset()`` without a seed does. So slot b of the batch replays, step
for step, the PettingZoo env reset with seed ``s + b`` and then reset without a seed
whenever its episode ends. ``episode_seeds`` holds the seed of every slot's current
episode.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .actions import action_to_thrust, action_to_velocity, residual_to_velocity, velocity_to_action
from .config import ConfigError, FleetConfig, config_from_dict
from .guidance.nsb import GuidanceOutput
from .metrics import EpisodeTally, barycenter_error, formation_error, vessel_clearance
from .observation import Layout, build_state, observation_layout, state_layout
from .obstacles import closest_distances
from .reward import REWARD_TERMS, RewardOutput
from .scenarios import DEFAULT_SCENARIO, make_config
from .simulation import FleetSimulation, FleetState, StepRecord
from .world import World, WorldSampler, episode_world_rng, sample_worlds

__all__ = [
    "FAULT_METRICS",
    "INT_METRICS",
    "METRICS",
    "SEED_BOUND",
    "BatchedFleetEnv",
    "WorldSampler",
    "batched_env",
    "check_action_array",
    "check_seed",
    "episode_world_rng",
    "resolve_config",
]

SEED_BOUND = 2**31 - 1
"""Seeds drawn for unseeded episodes lie in [0, SEED_BOUND)."""
METRICS = (
    "time_s",
    "formation_error_m",
    "barycenter_error_m",
    "min_clearance_m",
    "episode_min_clearance_m",
    "clearance_violations",
    "contacts",
    "collisions",
    "control_effort",
    "mean_control_effort",
    "return",
    "success",
)
"""Names of ``infos["metrics"]``, documented in :mod:`usv_formation_env.env.parallel`."""
FAULT_METRICS = ("survivors",)
"""Names of ``infos["metrics"]`` after :data:`METRICS` when a fault model is on (``config.faults.active``)."""
ACTION_SIZE = 2
ACTION_SPACE = f"Box(-1.0, 1.0, ({ACTION_SIZE},), float32)"
"""The action space of one vessel in every action mode, as Gymnasium prints it."""
INT_METRICS = frozenset({"clearance_violations", "contacts", "collisions", "survivors"})
"""The integer-valued names of :data:`METRICS` (counts); ``success`` is bool, the others float."""


def resolve_config(
    scenario: str | None = None, config: FleetConfig | Mapping[str, Any] | None = None, **overrides: Any
) -> FleetConfig:
    """The mission config of an env's ``scenario``, ``config`` and keyword overrides.

    ``scenario`` None is :data:`~usv_formation_env.scenarios.DEFAULT_SCENARIO`.
    ``config`` is a ready :class:`FleetConfig` (then neither a scenario nor overrides may
    be given) or a nested mapping applied after the overrides. The result carries the
    scenario's world sampler (see :func:`~usv_formation_env.make_config`).
    """
    if isinstance(config, FleetConfig):
        if scenario is not None or overrides:
            raise ConfigError(
                "pass either config=FleetConfig(...) or a scenario name with overrides, not both; "
                "to modify a config use make_config(scenario, **overrides) or dataclasses.replace"
            )
        return config
    if scenario is not None and not isinstance(scenario, str):
        raise ConfigError(f"scenario={scenario!r} must be a scenario name (a str)")
    cfg = make_config(DEFAULT_SCENARIO if scenario is None else scenario, **overrides)
    if config is None:
        return cfg
    if not isinstance(config, Mapping):
        raise ConfigError(f"config={config!r} must be a FleetConfig, a nested mapping of config fields, or None")
    return config_from_dict(config, base=cfg)


def env_config(
    scenario: str | None,
    action_mode: str | None,
    config: FleetConfig | Mapping[str, Any] | None,
    overrides: Mapping[str, Any],
) -> FleetConfig:
    """The config that every env constructor builds from its arguments (see :func:`resolve_config`)."""
    cfg = resolve_config(scenario, config, **overrides)
    if action_mode is not None:
        cfg = replace(cfg, env=replace(cfg.env, action_mode=action_mode))
    return cfg


def check_seed(seed: Any, what: str = "seed") -> int | None:
    """``seed`` as an int, or None; anything but None or a non-negative integer raises ``ValueError``."""
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"{what}={seed!r} is invalid: must be None or a non-negative integer")
    return int(seed)


def check_action_array(actions: Any, shape: tuple[int, ...], subject: str, name: str, shape_text: str) -> np.ndarray:
    """``actions`` as a float32 array of ``shape`` with every value in [-1, 1]; else ``ValueError``.

    NaN, inf, a non-numeric dtype (bool and complex included), a wrong shape or a value
    outside [-1, 1] is rejected, not clipped. The message calls the array ``subject``
    ("action array"), writes the expected shape as ``shape_text``, and names the first
    bad action (the last axis holds one action [a0, a1]) as ``name[b, i]``, or ``name``
    for a single action.
    """
    try:
        raw = np.asarray(actions)
    except (TypeError, ValueError):  # e.g. ragged nested lists
        raw = np.asarray(None, dtype=object)
    if raw.dtype.kind not in "fiu":
        raise ValueError(
            f"{subject} has dtype {raw.dtype}: expected real numbers, a float32 array of shape {shape_text} in [-1, 1]"
        )
    if raw.shape != shape:
        raise ValueError(f"{subject} has shape {raw.shape}: expected {shape_text}")
    value = raw.astype(np.float32, copy=False)
    if not (value.min() >= -1.0 and value.max() <= 1.0):  # a NaN makes both reductions NaN
        inside = (value >= np.float32(-1.0)) & (value <= np.float32(1.0))  # False for NaN too
        index = tuple(int(k) for k in np.argwhere(~inside.all(axis=-1))[0])
        where = f"{name}[{', '.join(map(str, index))}]" if index else name
        if not np.all(np.isfinite(value[index])):
            raise ValueError(f"{where} = {raw[index]!r} is not finite (NaN or inf): expected values in [-1, 1]")
        raise ValueError(
            f"{where} = {raw[index]!r} lies outside the action space {ACTION_SPACE}: out-of-range actions are "
            "rejected, not clipped; squash the policy output into [-1, 1] (tanh or np.clip)"
        )
    return value


def batched_env(
    scenario: str | None = None,
    num_envs: int = 1,
    action_mode: str | None = None,
    config: FleetConfig | Mapping[str, Any] | None = None,
    world_sampler: WorldSampler | None = None,
    exclude_seeds: Iterable[int] | None = None,
    autoreset: bool = True,
    **overrides: Any,
) -> BatchedFleetEnv:
    """B = ``num_envs`` episodes stepped together (arguments: see the module docstring)."""
    cfg = env_config(scenario, action_mode, config, overrides)
    return BatchedFleetEnv(cfg, num_envs=num_envs, world_sampler=world_sampler, exclude_seeds=exclude_seeds, autoreset=autoreset)


def _after_reset(value):
    """``value``, which exists once the env has been reset (RuntimeError before)."""
    if value is None:
        raise RuntimeError("the env has not been reset yet: call reset(seed=...) first")
    return value


class BatchedFleetEnv:
    """B episodes of the ``usv_formation_v0`` task stepped together; build it with :func:`batched_env`.

    Args:
        config: the mission (``config.env`` holds the env settings).
        num_envs: B.
        world_sampler: draws each episode's world, ``f(config, rng) -> World`` (batch of
            one); it replaces ``config.world_sampler`` (``self.config`` then holds it).
            None: ``config.world_sampler``, or the config's fixed world if that is None.
        exclude_seeds: episode seeds never to run.
        autoreset: restart finished episodes in the step that finishes them.
    """

    def __init__(
        self,
        config: FleetConfig,
        num_envs: int = 1,
        world_sampler: WorldSampler | None = None,
        exclude_seeds: Iterable[int] | None = None,
        autoreset: bool = True,
    ) -> None:
        if not isinstance(config, FleetConfig):
            raise TypeError(f"config must be a FleetConfig, got {type(config).__name__}; build one with make_config()")
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs={num_envs!r} is invalid: must be an integer >= 1")
        if world_sampler is not None:
            if not callable(world_sampler):
                raise TypeError(f"world_sampler={world_sampler!r} must be callable as f(config, rng) -> World, or None")
            config = replace(config, world_sampler=world_sampler)
        self.config = config
        self.num_envs = int(num_envs)
        self.n_vessels = config.n_vessels
        self.action_mode = config.env.action_mode
        self.autoreset = bool(autoreset)
        self.exclude_seeds = frozenset(check_seed(s, "exclude_seeds entry") for s in (exclude_seeds or ()))
        self._world_sampler = config.world_sampler
        self.observation_layout: Layout = observation_layout(config.env, include_nsb=self.action_mode == "residual")
        self.state_layout: Layout = state_layout(config)
        self.obs_dim = self.observation_layout.size
        self.action_dim = ACTION_SIZE
        self.simulation = FleetSimulation(config, batch_size=self.num_envs)
        self._guidance_steps = config.simulation.guidance_steps
        self._terminate_on_contact = config.env.collision_handling == "terminate"
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self.episode_seeds = np.zeros(self.num_envs, dtype=np.int64)
        self._state: FleetState | None = None
        self._record: StepRecord | None = None
        self._reference: tuple[np.ndarray, np.ndarray] | None = None
        self._nsb: tuple[FleetState, GuidanceOutput, np.ndarray] | None = None
        self._tally: EpisodeTally | None = None
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._returns = np.zeros(self.num_envs)
        self._finished = np.zeros(self.num_envs, dtype=bool)
        self.reset_infos: dict[str, Any] = {}

    # ------------------------------------------------------------ accessors
    @property
    def fleet_state(self) -> FleetState:
        """The current simulation state (batch B). Privileged: for NSB and analysis."""
        return _after_reset(self._state)

    @property
    def last_step_record(self) -> StepRecord | None:
        """What happened inside the last step (forces, closest distances), None right after reset."""
        return self._record

    @property
    def tally(self) -> EpisodeTally:
        """Running totals of the current episodes."""
        return _after_reset(self._tally)

    @property
    def episode_steps(self) -> np.ndarray:
        """Steps taken in each current episode, (B,)."""
        return self._steps.copy()

    @property
    def episode_returns(self) -> np.ndarray:
        """Team reward summed over each current episode so far, (B,)."""
        return self._returns.copy()

    @property
    def finished(self) -> np.ndarray:
        """Episodes that ended and await :meth:`reset` (always False with ``autoreset``), (B,)."""
        return self._finished.copy()

    def _nsb_entry(self) -> tuple[FleetState, GuidanceOutput, np.ndarray]:
        state = self.fleet_state
        if self._nsb is None or self._nsb[0] is not state:
            guidance = self.simulation.guidance(state, self._reference)
            self._nsb = (state, guidance, velocity_to_action(guidance.velocity, self.config.env.velocity_scale))
        return self._nsb

    def nsb_guidance(self) -> GuidanceOutput:
        """NSB guidance of the current state (``simulation.guidance(fleet_state)``, cached per state)."""
        return self._nsb_entry()[1]

    def nsb_action(self) -> np.ndarray:
        """The velocity actions of the NSB baseline for the current state, float32 (B, n, 2).

        In the frame of ``EnvConfig.action_frame``: in the heading frame, the NSB command
        rotated by R(psi)^T before it is scaled and saturated.
        """
        if self.config.env.action_frame == "heading":
            return velocity_to_action(self.nsb_guidance().velocity, self.config.env.velocity_scale, self._action_headings())
        return self._nsb_entry()[2]

    def observations(self) -> np.ndarray:
        """Observations of the current state, float32 (B, n, D)."""
        nsb = None
        if self.action_mode == "residual":
            nsb = action_to_velocity(self._nsb_entry()[2], self.config.env.velocity_scale)
        sim, state = self.simulation, self.fleet_state
        reference = sim.barycenter_reference(state.time) if self._reference is None else self._reference
        return sim.observations(self.observation_layout, state, reference, nsb)

    def alive(self) -> np.ndarray:
        """The vessels not lost (faults), (B, n) bool; all True without a vessel-loss model."""
        faults = self.fleet_state.faults
        return np.ones((self.num_envs, self.n_vessels), dtype=bool) if faults is None else faults.alive.copy()

    def state(self) -> np.ndarray:
        """Global state vectors, float32 (B, S); fields in ``state_layout``."""
        sim, state = self.simulation, self.fleet_state
        sigma_bd, sigma_dot_bd = sim.barycenter_reference(state.time)
        return build_state(self.state_layout, state, sigma_bd, sigma_dot_bd, sim.current(state))

    # ------------------------------------------------------------ seeds and worlds
    def _seed_slot(self, b: int, seed: int | None) -> int:
        """Seed slot b's generator (fresh entropy for None) and return its episode seed."""
        if seed is not None:
            self._rngs[b] = np.random.default_rng(seed)
            if seed not in self.exclude_seeds:
                return seed
        return self._draw_seed(b)

    def _draw_seed(self, b: int) -> int:
        rng = self._rngs[b]
        if rng is None:
            rng = self._rngs[b] = np.random.default_rng()
        seed = int(rng.integers(SEED_BOUND))
        while seed in self.exclude_seeds:
            seed = int(rng.integers(SEED_BOUND))
        return seed

    def _requested_seeds(self, seed: Any) -> list[int | None]:
        if seed is None or isinstance(seed, int | np.integer | bool):
            first = check_seed(seed)
            return [None if first is None else first + b for b in range(self.num_envs)]
        try:
            seeds = list(seed)
        except TypeError:
            raise ValueError(
                f"seed={seed!r} is invalid: must be None, a non-negative integer or a sequence of {self.num_envs} of them"
            ) from None
        if len(seeds) != self.num_envs:
            raise ValueError(f"got {len(seeds)} seeds for num_envs={self.num_envs} episodes")
        return [check_seed(s, f"seed[{b}]") for b, s in enumerate(seeds)]

    def _sample_worlds(self, seeds: Sequence[int]) -> list[World]:
        return sample_worlds(self._world_sampler, self.config, seeds)

    # ------------------------------------------------------------ reset
    def _check_eta(self, eta: Any) -> np.ndarray | None:
        if eta is None:
            return None
        expected = (self.num_envs, self.n_vessels, 3)
        try:
            arr = np.array(eta, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"eta must be an array of poses [n, e, psi] of shape {expected}") from None
        if arr.shape != expected or not np.all(np.isfinite(arr)):
            raise ValueError(f"eta must be finite poses [n, e, psi] of shape {expected}, got shape {arr.shape}")
        return arr

    def reset(self, seed: int | Sequence[int | None] | None = None, eta: np.ndarray | None = None) -> np.ndarray:
        """Start every episode; returns the observations (B, n, D). See the module docstring for ``seed``.

        ``eta`` (B, n, 3) sets the initial poses [n, e, psi] instead of drawing them.
        ``reset_infos`` then holds the metrics of the initial state.
        """
        requested = self._requested_seeds(seed)
        eta = self._check_eta(eta)
        seeds = [self._seed_slot(b, s) for b, s in enumerate(requested)]
        if self._world_sampler is not None:
            self.simulation = FleetSimulation(self.config, world=World.stack(self._sample_worlds(seeds)))
        sim = self.simulation
        self._state = sim.reset(seed=seeds, eta=eta)
        self.episode_seeds = np.asarray(seeds, dtype=np.int64)
        self._record = None
        self._reference = sim.barycenter_reference(self._state.time)
        self._nsb = None
        self._tally = EpisodeTally.empty(self.num_envs, self.n_vessels, sim.world.obstacles.num_obstacles)
        self._steps = np.zeros(self.num_envs, dtype=np.int64)
        self._returns = np.zeros(self.num_envs)
        self._finished = np.zeros(self.num_envs, dtype=bool)
        observations = self.observations()
        self._set_reset_infos()
        return observations

    def _set_reset_infos(self) -> None:
        self.reset_infos = self._with_faults(
            {
                "reward_terms": {name: np.zeros(self.num_envs) for name in REWARD_TERMS},
                "cost": np.zeros(self.num_envs),
                "metrics": self._initial_metrics(),
                "episode_seed": self.episode_seeds.copy(),
            }
        )

    def _with_faults(self, infos: dict[str, Any]) -> dict[str, Any]:
        """``infos`` with ``"dead"`` (B, n) and the metric ``survivors`` (B,) when a fault model is on."""
        if self.simulation.faults_active:
            alive = self.alive()
            infos["dead"] = ~alive
            infos["metrics"]["survivors"] = alive.sum(axis=1)
        return infos

    def _restart(self, episodes: np.ndarray) -> None:
        """Restart the given episodes (indices) with the next seed of each slot."""
        seeds = [self._draw_seed(int(b)) for b in episodes]
        if self._world_sampler is not None:
            world = self.simulation.world.replace_episodes(episodes, self._sample_worlds(seeds))
            self.simulation = FleetSimulation(self.config, world=world)
        sim = self.simulation
        self._state = sim.reset_episodes(self.fleet_state, episodes, seeds)
        self._reference = sim.barycenter_reference(self._state.time)
        self._nsb = None
        episode_seeds = self.episode_seeds.copy()
        episode_seeds[episodes] = seeds
        self.episode_seeds = episode_seeds
        self._tally = self._tally.restart(episodes, sim.world.obstacles.num_obstacles)
        self._steps = self._steps.copy()
        self._steps[episodes] = 0
        self._returns = self._returns.copy()
        self._returns[episodes] = 0.0
        self._set_reset_infos()

    def restart(self, episodes: Sequence[int] | np.ndarray) -> np.ndarray:
        """End the given episodes now and start new ones, each with the next seed of its slot.

        What an autoreset env does to an episode that finishes, on request (a trainer that
        cuts episodes short, e.g. to spread the episodes of a batch over the mission's
        phases); the others go on untouched. Returns the observations (B, n, D);
        ``reset_infos`` then holds the initial metrics. ValueError for an index outside
        [0, B) or a repeated one.
        """
        if self._state is None:
            raise RuntimeError("restart() called before reset(): call reset(seed=...) first")
        index = np.asarray(episodes)
        if index.ndim != 1 or (index.size and not np.issubdtype(index.dtype, np.integer)):
            raise ValueError(f"episodes={episodes!r} must be a sequence of episode indices in [0, {self.num_envs})")
        index = index.astype(np.intp)
        if index.size and (index.min() < 0 or index.max() >= self.num_envs or len(set(index.tolist())) != index.size):
            raise ValueError(f"episodes={episodes!r} must be distinct episode indices in [0, {self.num_envs})")
        if index.size:
            self._restart(index)
            self._finished = self._finished.copy()
            self._finished[index] = False
        return self.observations()

    # ------------------------------------------------------------ step
    def check_actions(self, actions: Any) -> np.ndarray:
        """``actions`` as a float32 array (B, n, 2) after the checks of the module docstring."""
        expected = (self.num_envs, self.n_vessels, ACTION_SIZE)
        return check_action_array(actions, expected, "action array", "actions", f"(num_envs, n_vessels, 2) = {expected}")

    def _action_headings(self) -> np.ndarray | None:
        """Headings psi (rad, (B, n)) of the current state for heading-frame actions; None for NED actions."""
        return self.fleet_state.eta[..., 2] if self.config.env.action_frame == "heading" else None

    def _decode(self, action: np.ndarray) -> tuple[np.ndarray, bool]:
        env = self.config.env
        if self.action_mode == "velocity":
            return action_to_velocity(action, env.velocity_scale, self._action_headings()), False
        if self.action_mode == "residual":
            nsb = self._nsb_entry()[2]
            return residual_to_velocity(nsb, action, env.velocity_scale, env.residual_scale, self._action_headings()), False
        return action_to_thrust(action, env.thrust_surge_limit, env.thrust_yaw_limit), True

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One guidance step of every episode; see the module docstring."""
        if self._state is None:
            raise RuntimeError("step() called before reset(): call reset(seed=...) first")
        return self.step_checked(self.check_actions(actions))

    def step_checked(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """:meth:`step` for actions already checked: float32 (B, n, 2) in [-1, 1]."""
        if self._state is None:
            raise RuntimeError("step() called before reset(): call reset(seed=...) first")
        if self._finished.any():
            raise RuntimeError(
                f"episode(s) {np.flatnonzero(self._finished).tolist()} are over (terminated or truncated): call reset() "
                "to start new ones"
            )
        command, thrust = self._decode(action)
        sim = self.simulation
        state, record = sim.step_thrust(self._state, command) if thrust else sim.step(self._state, command)
        reference = sim.barycenter_reference(state.time)
        out, tally = sim.backend.score(state, record, reference[0], self._tally)
        steps = self._steps + 1
        returns = self._returns + out.reward
        truncated = steps >= self._guidance_steps
        terminated = out.contacts > 0 if self._terminate_on_contact else np.zeros(self.num_envs, dtype=bool)
        self._state, self._record, self._reference, self._tally = state, record, reference, tally
        self._steps, self._returns = steps, returns
        observations = self.observations()
        infos: dict[str, Any] = self._with_faults(
            {
                "reward_terms": out.terms,
                "cost": out.cost,
                "metrics": self._step_metrics(out),
                "episode_seed": self.episode_seeds,
            }
        )
        done = terminated | truncated
        if done.any():
            infos["done"] = done
            if self.autoreset:
                infos["final_observation"] = observations
                self._restart(np.flatnonzero(done))
                observations = self.observations()
            else:
                self._finished = done
        return observations, out.reward, terminated, truncated, infos

    # ------------------------------------------------------------ metrics
    def _step_metrics(self, out: RewardOutput) -> dict[str, np.ndarray]:
        tally = self._tally
        thresholds = self.config.reward
        collisions = tally.collisions
        return {
            "time_s": self._state.time,
            "formation_error_m": out.formation_error_m,
            "barycenter_error_m": out.barycenter_error_m,
            "min_clearance_m": out.clearance_m.min(axis=-1),
            "episode_min_clearance_m": tally.min_clearance_m,
            "clearance_violations": tally.clearance_violations,
            "contacts": out.contacts,
            "collisions": collisions,
            "control_effort": out.control_effort,
            "mean_control_effort": tally.mean_control_effort,
            "return": self._returns,
            "success": (collisions == 0)
            & (out.formation_error_m < thresholds.success_formation_error)
            & (out.barycenter_error_m < thresholds.success_barycenter_error),
        }

    def _initial_metrics(self) -> dict[str, np.ndarray]:
        state = self.fleet_state
        pos = state.positions
        alive = None if state.faults is None else state.faults.alive
        clearance = vessel_clearance(*closest_distances(self.simulation.world.obstacles, pos), alive).min(axis=-1)
        fe = formation_error(pos, state.offsets, alive)
        be = barycenter_error(pos, self._reference[0], alive)
        zeros = np.zeros(self.num_envs, dtype=np.int64)
        thresholds = self.config.reward
        return {
            "time_s": state.time.copy(),
            "formation_error_m": fe,
            "barycenter_error_m": be,
            "min_clearance_m": clearance,
            "episode_min_clearance_m": clearance.copy(),
            "clearance_violations": zeros,
            "contacts": zeros.copy(),
            "collisions": zeros.copy(),
            "control_effort": np.zeros(self.num_envs),
            "mean_control_effort": np.zeros(self.num_envs),
            "return": np.zeros(self.num_envs),
            "success": (fe < thresholds.success_formation_error) & (be < thresholds.success_barycenter_error),
        }

    def __repr__(self) -> str:
        return (
            f"<{type(self).__name__} num_envs={self.num_envs} n_vessels={self.n_vessels} "
            f"action_mode={self.action_mode!r} autoreset={self.autoreset}>"
        )
