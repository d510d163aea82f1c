"""PettingZoo parallel environment ``usv_formation_v0``: a fleet of USVs keeping an NSB formation.

A thin adapter: every step goes through :class:`~usv_formation_env.simulation.FleetSimulation`
with a batch of one (physics, maneuvering control and NSB guidance live in the core), the
observations come from :mod:`usv_formation_env.observation`, the actions are decoded by
:mod:`usv_formation_env.actions` and the reward is :func:`usv_formation_env.reward.team_reward`.

Creating
--------
``parallel_env(scenario=None, action_mode=None, render_mode=None, config=None, world_sampler=None, **overrides)``

- ``scenario``: a name of ``usv_formation_env.SCENARIOS`` (default ``"paper2006"``).
- ``overrides``: the keyword overrides of :func:`usv_formation_env.make_config`
  (``n_vessels``, ``current``, ``formation``, ``path``, ``obstacles``, ``max_time``,
  ``safe_distance``, and ``config`` for any nested field, e.g.
  ``config={"env": {"k_nearest_vessels": 5}, "reward": {"collision": 50.0}}``).
- ``config``: a ready :class:`~usv_formation_env.config.FleetConfig` instead of a
  scenario and overrides (passing both is an error), or a nested mapping, which is
  the same as the ``config`` override.
- ``action_mode``: ``"velocity"``, ``"residual"`` or ``"thrust"``; ``None`` keeps
  ``config.env.action_mode`` (default ``"velocity"``).
- ``render_mode``: ``None``, ``"rgb_array"`` or ``"human"``.
- ``world_sampler``: ``f(config, rng) -> World`` drawing the world of each episode
  (current, obstacles, path, formation) from the reset seed; default: the scenario's
  registered sampler, or the config's fixed world.

Agents are ``usv_0 ... usv_{n-1}``. They act together: every step needs an action for
every live agent, all share one team reward, and all finish at the same step.

Time
----
One env step is one guidance (decision) step ``config.simulation.guidance_dt`` (0.1 s):
the action is held while the maneuvering controller runs every ``control_dt`` (0.01 s)
and RK4 integrates the dynamics every ``dt`` (0.01 s).

Actions
-------
``Box(-1, 1, (2,), float32)`` for every agent in every mode. Values are cast to float32
and then checked: NaN, inf, a wrong shape, a non-numeric dtype or a value outside
[-1, 1] is **rejected** with a ``ValueError`` (not clipped: silent clipping hides
policy bugs; squash your policy's output, e.g. with tanh or ``np.clip``). The env is
unchanged by a rejected step.

==========  ======================================  ===========================================
mode        action [a0, a1]                         command given to the simulation
==========  ======================================  ===========================================
velocity    desired velocity over ground, NED       v_d = velocity_scale * [a0, a1] m/s (60 m/s),
                                                    tracked by the paper's speed/course
                                                    maneuvering controller
residual    correction of the NSB command           v_d = v_NSB + residual_scale * [a0, a1]
                                                    (2 m/s); v_NSB is decoded from the action the
                                                    NSB baseline would send in velocity mode, so a
                                                    zero action reproduces it bit for bit
thrust      [surge, yaw]                            tau1 = thrust_surge_limit * a0 (100 N),
                                                    tau3 = thrust_yaw_limit * a1 (40 N m),
                                                    the maneuvering controller is bypassed
==========  ======================================  ===========================================

The velocity scale (``EnvConfig.velocity_scale``) is large because the paper's unit task
gains command tens of m/s while the fleet forms up from its random start; a command
beyond the box is shrunk along its direction (the course is kept), see
:func:`usv_formation_env.actions.velocity_to_action`.

Observations
------------
``Box(float32)`` per agent, egocentric: vectors are in the vessel's heading frame (x
forward, y to starboard); every field is clipped to its bound. With the defaults
(k_v = 3 nearest vessels, k_o = 2 nearest obstacles) the size is 32, 34 in residual mode.

=================  ==============================================================================  =====  ==================
index              field                                                                           unit   bounds
=================  ==============================================================================  =====  ==================
0, 1               ``u``, ``v``: surge and sway speed                                              m/s    +-100
2                  ``r``: yaw rate                                                                 rad/s  +-100
3, 4               ``cos_psi``, ``sin_psi``: heading psi from north                                1      +-1
5, 6               ``slot_x``, ``slot_y``: from the vessel to its formation slot p_b + sigma_f,d,i  m      +-1000
                   (the vessel's formation-task error)
7, 8               ``barycenter_error_x``, ``barycenter_error_y``: sigma_b,d - p_b                 m      +-1000
9, 10              ``barycenter_rate_x``, ``barycenter_rate_y``: sigma_dot_b,d, the desired        m/s    +-100
                   barycenter velocity
11 + 5j, +1        ``vessel{j}_x``, ``vessel{j}_y``: the j-th nearest other vessel, relative       m      +-1000
13 + 5j, +1        ``vessel{j}_vx``, ``vessel{j}_vy``: its velocity over ground relative to this   m/s    +-200
                   vessel's
15 + 5j            ``vessel{j}_present``: 1, or 0 for padding (when n - 1 < k_v)                   1      [0, 1]
11 + 5k_v + 3j,    ``obstacle{j}_x``, ``obstacle{j}_y``: closest point of the j-th nearest         m      +-1000
+1                 obstacle, relative
13 + 5k_v + 3j     ``obstacle{j}_present``: 1, or 0 for padding                                    1      [0, 1]
last two           ``nsb_x``, ``nsb_y`` (residual mode only): the NSB command v_NSB that the       m/s    +-sqrt(2) *
                   residual is added to                                                                   velocity_scale
=================  ==============================================================================  =====  ==================

``env.observation_layout`` (a :class:`~usv_formation_env.observation.Layout`) names
every index. Other vessels appear only through the k_v nearest; the sea current is
not observed (the maneuvering controller does not know it either).

State
-----
``state()`` returns the global state for centralised critics, float32, in NED
(``state_space``, names in ``env.state_layout``): ``time`` (s), desired barycenter
``sigma_bd_n/_e`` (m) and its rate ``sigma_dot_bd_n/_e`` (m/s), the force ``current_n/_e``
(N), then per vessel i ``vessel{i}_n/_e`` (m), ``_cos_psi/_sin_psi``, ``_u/_v`` (m/s),
``_r`` (rad/s) and its slot offset ``_slot_n/_e`` (m): 7 + 9n fields. Privileged
controllers read the full simulation state through the documented accessors
``env.simulation`` (the :class:`~usv_formation_env.simulation.FleetSimulation`) and
``env.fleet_state`` (the current :class:`~usv_formation_env.simulation.FleetState`, batch
of one); ``env.nsb_guidance()`` is the NSB guidance of that state (cached per state) and
``env.last_step_record`` the :class:`~usv_formation_env.simulation.StepRecord` of the last
step.

Reward, cost and infos
----------------------
Every agent receives the same team reward, ``team_reward`` of the state after the step
and of what happened during it, never of the action or of the controller that produced
it (weights in ``config.reward``, terms in :mod:`usv_formation_env.reward`):
``formation_error`` (m), ``barycenter_error`` (m), ``clearance_violation`` (shortfall
below the safe distance, relative), ``collision`` (contacts) and ``control_effort``.
``infos[agent]`` holds

- ``"reward_terms"``: each term's signed contribution (they sum to the reward);
- ``"cost"``: the safety cost of the step as in Safety-Gymnasium, the number of
  contacts (hull discs overlapping, or a vessel touching an obstacle);
- ``"metrics"``: ``time_s``; ``formation_error_m`` and ``barycenter_error_m`` now;
  ``min_clearance_m`` (smallest vessel-vessel or vessel-obstacle distance during the
  step, in the distances of the avoidance task) and ``episode_min_clearance_m`` (so
  far); ``clearance_violations`` (steps so far with a clearance below the safe
  distance); ``contacts`` (this step); ``collisions`` (contact onsets so far);
  ``control_effort`` (this step) and ``mean_control_effort`` (so far); ``return`` (team
  reward so far); ``success`` (no collision so far and both errors below
  ``config.reward.success_*`` now; at the last step, the episode's success).

Termination and truncation
--------------------------
All agents are truncated together when the mission time reaches
``config.simulation.duration`` (``max_time``). With ``config.env.collision_handling ==
"terminate"`` all agents are terminated at the first step with a contact; the default
``"penalize"`` keeps the episode going and charges the collision term at every step of
contact, because every reward term is a penalty and termination would let a learner cut
its penalties short by crashing. After the last step ``agents`` is empty; ``step``
then raises until ``reset``.

Seeding
-------
``reset(seed=s)`` draws the initial poses (and a sampled world) from s exactly as
:meth:`FleetSimulation.reset` does, so ``paper2006`` with seed s starts where
:func:`usv_formation_env.rollout.run_mission` with seed s starts; ``reset()`` without a
seed draws the next episode seed from the generator seeded by the last seed.
``options={"eta": poses}`` (n, 3) sets the initial poses [n, e, psi] instead.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..actions import action_to_thrust, action_to_velocity, residual_to_velocity, velocity_to_action
from ..config import ConfigError, FleetConfig, config_from_dict
from ..geometry import unit_or_default
from ..guidance.nsb import GuidanceOutput
from ..metrics import EpisodeTally, barycenter_error, formation_error, update_tally, vessel_clearance
from ..observation import Layout, build_observations, build_state, observation_layout, state_layout
from ..obstacles import closest_obstacle_points
from ..reward import REWARD_TERMS, RewardOutput, team_reward
from ..scenarios import make_config, world_sampler_for
from ..simulation import FleetSimulation, FleetState, StepRecord
from ..world import World

__all__ = ["ENV_NAME", "RENDER_MODES", "UsvFormationEnv", "WorldSampler", "parallel_env", "resolve_config"]

ENV_NAME = "usv_formation_v0"
RENDER_MODES = ("human", "rgb_array")
RESET_OPTIONS = ("eta",)
WorldSampler = Callable[[FleetConfig, np.random.Generator], World]
_SEED_BOUND = 2**31 - 1


def resolve_config(
    scenario: str | None = None, config: FleetConfig | Mapping[str, Any] | None = None, **overrides: Any
) -> FleetConfig:
    """The mission config of ``parallel_env``'s arguments (see the module docstring)."""
    if isinstance(config, FleetConfig):
        if scenario is not None or overrides:
            raise ConfigError(
                "pass either config=FleetConfig(...) or a scenario name with overrides, not both; "
                "to modify a config use make_config(scenario, **overrides) or dataclasses.replace"
            )
        return config
    if scenario is not None and not isinstance(scenario, str):
        raise ConfigError(f"scenario={scenario!r} must be a scenario name (a str)")
    cfg = make_config("paper2006" if scenario is None else scenario, **overrides)
    if config is None:
        return cfg
    if not isinstance(config, Mapping):
        raise ConfigError(f"config={config!r} must be a FleetConfig, a nested mapping of config fields, or None")
    return config_from_dict(config, base=cfg)


def parallel_env(
    scenario: str | None = None,
    action_mode: str | None = None,
    render_mode: str | None = None,
    config: FleetConfig | Mapping[str, Any] | None = None,
    world_sampler: WorldSampler | None = None,
    **overrides: Any,
) -> UsvFormationEnv:
    """The PettingZoo parallel env ``usv_formation_v0`` (arguments: see the module docstring)."""
    cfg = resolve_config(scenario, config, **overrides)
    if action_mode is not None:
        cfg = replace(cfg, env=replace(cfg.env, action_mode=action_mode))
    if world_sampler is None and scenario is not None and not isinstance(config, FleetConfig):
        world_sampler = world_sampler_for(scenario)
    return UsvFormationEnv(cfg, render_mode=render_mode, world_sampler=world_sampler)


def _as_seed(seed: Any) -> int | None:
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed={seed!r} is invalid: must be None or a non-negative integer")
    return int(seed)


class UsvFormationEnv(ParallelEnv):
    """The ``usv_formation_v0`` parallel env; build it with :func:`parallel_env`.

    Args:
        config: the mission (``config.env`` holds the env settings).
        render_mode: None, "rgb_array" or "human".
        world_sampler: draws each episode's world, ``f(config, rng) -> World``; None:
            the config's fixed world.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": ENV_NAME,
        "render_modes": list(RENDER_MODES),
        "render_fps": 10,
        "is_parallelizable": True,
    }

    def __init__(self, config: FleetConfig, render_mode: str | None = None, world_sampler: WorldSampler | None = None) -> None:
        if not isinstance(config, FleetConfig):
            raise TypeError(f"config must be a FleetConfig, got {type(config).__name__}; build one with make_config()")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode={render_mode!r} is invalid: must be None or one of {list(RENDER_MODES)}")
        if world_sampler is not None and not callable(world_sampler):
            raise TypeError(f"world_sampler={world_sampler!r} must be callable as f(config, rng) -> World, or None")
        self.config = config
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": config.env.render_fps}
        self.action_mode = config.env.action_mode
        self._world_sampler = world_sampler
        n = config.n_vessels
        self.possible_agents = [f"usv_{i}" for i in range(n)]
        self._agent_index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self.observation_layout: Layout = observation_layout(config.env, include_nsb=self.action_mode == "residual")
        self.state_layout: Layout = state_layout(config)
        low, high = self.observation_layout.low.astype(np.float32), self.observation_layout.high.astype(np.float32)
        # One space object per agent: seeding one agent's space must not reseed another's.
        self._observation_spaces = {a: spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents}
        self._action_spaces = {a: spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32) for a in self.possible_agents}
        self.state_space = spaces.Box(
            self.state_layout.low.astype(np.float32), self.state_layout.high.astype(np.float32), dtype=np.float32
        )
        self._simulation = FleetSimulation(config, batch_size=1)
        self._fleet_state: FleetState | None = None
        self._last_record: StepRecord | None = None
        self._nsb_cache: tuple[FleetState, GuidanceOutput] | None = None
        self._rng: np.random.Generator | None = None
        self._tally: EpisodeTally | None = None
        self._steps = 0
        self._return = 0.0
        self._barycenter_trail: list[np.ndarray] = []
        self._renderer: Any = None
        self._window: Any = None
        self.episode_seed: int | None = None

    # ------------------------------------------------------------ spaces
    def _check_agent(self, agent: Any) -> None:
        if agent not in self._agent_index:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")

    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation space (the same object on every call)."""
        self._check_agent(agent)
        return self._observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action space (the same object on every call)."""
        self._check_agent(agent)
        return self._action_spaces[agent]

    # ------------------------------------------------------------ accessors
    @property
    def simulation(self) -> FleetSimulation:
        """The simulation core of the current episode (its world may change at reset with a sampler)."""
        return self._simulation

    @property
    def fleet_state(self) -> FleetState:
        """The current simulation state (batch of one). Privileged: for NSB and analysis."""
        if self._fleet_state is None:
            raise RuntimeError("the env has not been reset yet: call reset(seed=...) first")
        return self._fleet_state

    @property
    def last_step_record(self) -> StepRecord | None:
        """What happened inside the last step (forces, closest distances), None right after reset."""
        return self._last_record

    def nsb_guidance(self) -> GuidanceOutput:
        """NSB guidance of the current state (``simulation.guidance(fleet_state)``, cached per state)."""
        state = self.fleet_state
        if self._nsb_cache is None or self._nsb_cache[0] is not state:
            self._nsb_cache = (state, self._simulation.guidance(state))
        return self._nsb_cache[1]

    def nsb_action(self) -> np.ndarray:
        """The velocity actions of the NSB baseline for the current state, float32 (n, 2)."""
        return velocity_to_action(self.nsb_guidance().velocity[0], self.config.env.velocity_scale)

    # ------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        seed = _as_seed(seed)
        eta = self._reset_options(options)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            episode_seed = seed
        else:
            if self._rng is None:
                self._rng = np.random.default_rng()
            episode_seed = int(self._rng.integers(_SEED_BOUND))
        if self._world_sampler is not None:
            world_rng = np.random.default_rng(np.random.SeedSequence(episode_seed, spawn_key=(1,)))
            world = self._world_sampler(self.config, world_rng)
            if not isinstance(world, World) or world.batch_size != 1:
                raise TypeError(f"world_sampler must return a World of batch size 1, got {world!r}")
            self._simulation = FleetSimulation(self.config, world=world)
        self._fleet_state = self._simulation.reset(seed=episode_seed, eta=None if eta is None else eta[None])
        self.episode_seed = episode_seed
        self._nsb_cache = None
        self._last_record = None
        self._tally = EpisodeTally.empty(1, self.config.n_vessels, self._simulation.world.obstacles.num_obstacles)
        self._steps = 0
        self._return = 0.0
        self._barycenter_trail = [self._fleet_state.positions[0].mean(axis=0)]
        self.agents = self.possible_agents[:]
        observations = self._observations()
        metrics = self._initial_metrics()
        infos = {
            a: {"reward_terms": dict.fromkeys(REWARD_TERMS, 0.0), "cost": 0.0, "metrics": dict(metrics)} for a in self.agents
        }
        if self.render_mode == "human":
            self._render_human()
        return observations, infos

    def _reset_options(self, options: Any) -> np.ndarray | None:
        if options is None:
            return None
        if not isinstance(options, Mapping):
            raise ValueError(f"options={options!r} must be None or a dict; known options: {list(RESET_OPTIONS)}")
        unknown = sorted(set(options) - set(RESET_OPTIONS), key=str)
        if unknown:
            warnings.warn(f"ignoring unknown reset option(s) {unknown}; known options: {list(RESET_OPTIONS)}", stacklevel=3)
        if options.get("eta") is None:
            return None
        try:
            eta = np.array(options["eta"], dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"options['eta'] must be an array of poses [n, e, psi] of shape ({self.config.n_vessels}, 3)"
            ) from None
        if eta.shape != (self.config.n_vessels, 3) or not np.all(np.isfinite(eta)):
            raise ValueError(
                f"options['eta'] must be finite poses [n, e, psi] of shape ({self.config.n_vessels}, 3), got shape {eta.shape}"
            )
        return eta

    # ------------------------------------------------------------ step
    def _validate_actions(self, actions: Any) -> np.ndarray:
        if self._fleet_state is None:
            raise RuntimeError("step() called before reset(): call reset(seed=...) first")
        if not self.agents:
            raise RuntimeError("the episode is over (all agents are terminated or truncated): call reset() to start a new one")
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        unknown = sorted((a for a in actions if a not in self.agents), key=str)
        if unknown:
            raise ValueError(f"actions for unknown or finished agent(s) {unknown}; live agents are {self.agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"missing actions for agent(s) {missing}: every live agent acts at every step ({self.agents})")
        out = np.empty((1, self.config.n_vessels, 2), dtype=np.float32)
        for agent in self.agents:
            out[0, self._agent_index[agent]] = self._validate_action(agent, actions[agent])
        return out

    def _validate_action(self, agent: str, action: Any) -> np.ndarray:
        space = self._action_spaces[agent]
        try:
            raw = np.asarray(action)
        except (TypeError, ValueError):  # e.g. a ragged list: a bad action, reported below
            raw = np.asarray(None, dtype=object)
        if raw.dtype.kind not in "fiu":
            raise ValueError(
                f"action of {agent} has dtype {raw.dtype} ({action!r}): expected real numbers, a float32 array of shape (2,) in {space}"
            )
        if raw.shape != space.shape:
            raise ValueError(f"action of {agent} has shape {raw.shape}: expected {space.shape}, an array [a0, a1] in {space}")
        value = raw.astype(np.float32)
        if not np.all(np.isfinite(value)):
            raise ValueError(f"action of {agent} = {raw!r} is not finite (NaN or inf): expected values in [-1, 1]")
        if np.any(value < space.low) or np.any(value > space.high):
            raise ValueError(
                f"action of {agent} = {raw!r} lies outside the action space {space}: out-of-range actions are "
                "rejected, not clipped; squash the policy output into [-1, 1] (tanh or np.clip)"
            )
        return value

    def _decode(self, action: np.ndarray) -> tuple[np.ndarray, bool]:
        env = self.config.env
        if self.action_mode == "velocity":
            return action_to_velocity(action, env.velocity_scale), False
        if self.action_mode == "residual":
            nsb = self.nsb_action()[None]
            return residual_to_velocity(nsb, action, env.velocity_scale, env.residual_scale), False
        return action_to_thrust(action, env.thrust_surge_limit, env.thrust_yaw_limit), True

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        action = self._validate_actions(actions)
        command, thrust = self._decode(action)
        sim = self._simulation
        if thrust:
            state, record = sim.step_thrust(self._fleet_state, command)
        else:
            state, record = sim.step(self._fleet_state, command)
        sigma_bd, _ = sim.barycenter_reference(state.time)
        out = team_reward(self.config, state, record, sigma_bd)
        self._tally = update_tally(
            self._tally,
            out.vessel_contact,
            out.obstacle_contact,
            out.clearance_m,
            self.config.guidance.safe_distance,
            out.control_effort,
        )
        self._fleet_state = state
        self._last_record = record
        self._steps += 1
        reward = float(out.reward[0])
        self._return += reward
        self._barycenter_trail.append(state.positions[0].mean(axis=0))

        truncated = self._steps >= self.config.simulation.guidance_steps
        terminated = self.config.env.collision_handling == "terminate" and bool(out.contacts[0] > 0)
        live = self.agents
        observations = self._observations()
        metrics = self._step_metrics(out)
        terms = {name: float(out.terms[name][0]) for name in REWARD_TERMS}
        cost = float(out.cost[0])
        rewards = dict.fromkeys(live, reward)
        terminations = dict.fromkeys(live, terminated)
        truncations = dict.fromkeys(live, truncated)
        infos = {a: {"reward_terms": dict(terms), "cost": cost, "metrics": dict(metrics)} for a in live}
        if terminated or truncated:
            self.agents = []
        if self.render_mode == "human":
            self._render_human()
        return observations, rewards, terminations, truncations, infos

    # ------------------------------------------------------------ observations and metrics
    def _observations(self) -> dict[str, np.ndarray]:
        nsb = None
        if self.action_mode == "residual":
            nsb = action_to_velocity(self.nsb_action(), self.config.env.velocity_scale)[None]
        obs = build_observations(self.observation_layout, self.config.env, self._simulation, self._fleet_state, nsb)[0]
        return {agent: obs[self._agent_index[agent]] for agent in self.possible_agents}

    def _initial_metrics(self) -> dict[str, Any]:
        state = self._fleet_state
        sigma_bd, _ = self._simulation.barycenter_reference(state.time)
        pos = state.positions
        _, ves = unit_or_default(pos[:, :, None, :] - pos[:, None, :, :])
        ves = np.where(np.eye(self.config.n_vessels, dtype=bool), np.inf, ves)
        obs = closest_obstacle_points(self._simulation.world.obstacles, pos)[1]
        clearance = float(vessel_clearance(ves, obs).min())
        fe = float(formation_error(pos, state.offsets)[0])
        be = float(barycenter_error(pos, sigma_bd)[0])
        return self._metrics_dict(fe, be, clearance, contacts=0, effort=0.0)

    def _step_metrics(self, out: RewardOutput) -> dict[str, Any]:
        return self._metrics_dict(
            float(out.formation_error_m[0]),
            float(out.barycenter_error_m[0]),
            float(out.clearance_m[0].min()),
            contacts=int(out.contacts[0]),
            effort=float(out.control_effort[0]),
        )

    def _metrics_dict(self, fe: float, be: float, clearance: float, contacts: int, effort: float) -> dict[str, Any]:
        tally = self._tally
        episode_min = float(tally.min_clearance_m[0]) if tally.steps[0] else clearance
        collisions = int(tally.collisions[0])
        thresholds = self.config.reward
        return {
            "time_s": float(self._fleet_state.time[0]),
            "formation_error_m": fe,
            "barycenter_error_m": be,
            "min_clearance_m": clearance,
            "episode_min_clearance_m": episode_min,
            "clearance_violations": int(tally.clearance_violations[0]),
            "contacts": contacts,
            "collisions": collisions,
            "control_effort": effort,
            "mean_control_effort": float(tally.mean_control_effort[0]),
            "return": self._return,
            "success": collisions == 0 and fe < thresholds.success_formation_error and be < thresholds.success_barycenter_error,
        }

    def state(self) -> np.ndarray:
        """The global state vector, float32 (see the module docstring and ``state_layout``)."""
        return build_state(self.state_layout, self._simulation, self.fleet_state)[0]

    # ------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """An RGB frame (H, W, 3) uint8 in "rgb_array" mode; draws the window and returns None in "human" mode."""
        if self.render_mode is None:
            raise RuntimeError(f"render() needs a render_mode: create the env with render_mode in {list(RENDER_MODES)}")
        if self.render_mode == "human":
            self._render_human()
            return None
        return self._frame()

    def _frame(self) -> np.ndarray:
        from ..render.frame import FrameRenderer

        if self._renderer is None:
            env = self.config.env
            self._renderer = FrameRenderer(self.config, width=env.render_width, height=env.render_height)
        return self._renderer.draw(
            self._simulation, self.fleet_state, self.nsb_guidance(), np.asarray(self._barycenter_trail), self.episode_seed
        )

    def _render_human(self) -> None:
        from ..render.frame import HumanWindow

        frame = self._frame()
        if self._window is None:
            self._window = HumanWindow(title=ENV_NAME, fps=self.config.env.render_fps)
        self._window.show(frame)

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None
        self._renderer = None

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {ENV_NAME} n_vessels={self.config.n_vessels} action_mode={self.action_mode!r}>"
