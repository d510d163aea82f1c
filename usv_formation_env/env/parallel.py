"""PettingZoo parallel environment ``usv_formation_v0``: a fleet of USVs keeping an NSB formation.

A thin adapter: every step goes through :class:`~usv_formation_env.simulation.FleetSimulation`
with a batch of one (physics, maneuvering control and NSB guidance live in the core), the
observations come from :mod:`usv_formation_env.observation`, the actions are decoded by
:mod:`usv_formation_env.actions` and the reward is :func:`usv_formation_env.reward.team_reward`.

Creating
--------
``parallel_env(scenario=None, action_mode=None, render_mode=None, config=None, world_sampler=None, **overrides)``

The same arguments and defaults as ``usv_formation_env.batched_env``,
``usv_formation_env.make_vec_env`` and the Gymnasium ids ``usv_formation_env/Centralized-v0``:

- ``scenario``: a name of ``usv_formation_env.SCENARIOS``: ``paper2006`` (the paper's case
  study), ``paper2006_literal`` (its literal gains), and the procedural
  ``random_obstacles``, ``narrow_channel`` and ``random_current``, which draw a new world
  at every reset from the reset seed (:mod:`usv_formation_env.scenarios`). None (the
  default) is ``"paper2006"``; leave it None when passing a ready config.
- ``overrides``: the keyword overrides of :func:`usv_formation_env.make_config`
  (``n_vessels``, ``current``, ``formation``, ``path``, ``obstacles``, ``max_time``,
  ``safe_distance``, and ``config`` for any nested field, e.g.
  ``config={"env": {"k_nearest_vessels": 5}, "reward": {"collision": 50.0}}``).
- ``config``: a ready :class:`~usv_formation_env.config.FleetConfig` instead of a
  scenario and overrides (passing both is an error), or a nested mapping, which is
  the same as the ``config`` override. ``make_config(name, ...)`` gives the scenario
  with its world sampler, so ``parallel_env(config=make_config("random_obstacles"))``
  draws the worlds ``parallel_env(scenario="random_obstacles")`` draws.
- ``action_mode``: ``"velocity"``, ``"residual"`` or ``"thrust"``; ``None`` keeps
  ``config.env.action_mode`` (default ``"velocity"``).
- ``render_mode``: ``None``, ``"rgb_array"`` or ``"human"``.
- ``world_sampler``: ``f(config, rng) -> World`` drawing the world of each episode
  (current, obstacles, path, formation) from the reset seed; it replaces the config's.
  Default: ``config.world_sampler``, the scenario's sampler for a procedural scenario,
  None (the config's fixed world) otherwise.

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

Under a vessel-loss fault (``config.faults``, :mod:`usv_formation_env.faults`) the lost
vessel's agent alone is terminated in the step of its loss and leaves ``agents``; the
others go on, scored as the survivors (a vessel lost at t = 0 is no agent after
``reset``). With any fault model on, ``metrics`` also holds ``survivors``, the number of
vessels not lost.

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
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..batched import (
    ACTION_SIZE,
    INT_METRICS,
    BatchedFleetEnv,
    check_action_array,
    check_seed,
    env_config,
    resolve_config,
)
from ..config import FleetConfig
from ..guidance.nsb import GuidanceOutput
from ..observation import Layout
from ..reward import REWARD_TERMS
from ..simulation import FleetSimulation, FleetState, StepRecord
from ..world import WorldSampler

__all__ = ["ENV_NAME", "RENDER_MODES", "UsvFormationEnv", "WorldSampler", "parallel_env", "resolve_config"]

ENV_NAME = "usv_formation_v0"
RENDER_MODES = ("human", "rgb_array")
RESET_OPTIONS = ("eta",)


def parallel_env(
    scenario: str | None = None,
    action_mode: str | None = None,
    render_mode: str | None = None,
    config: FleetConfig | Mapping[str, Any] | None = None,
    world_sampler: WorldSampler | None = None,
    **overrides: Any,
) -> UsvFormationEnv:
    """The PettingZoo parallel env ``usv_formation_v0`` (arguments: see the module docstring)."""
    cfg = env_config(scenario, action_mode, config, overrides)
    return UsvFormationEnv(cfg, render_mode=render_mode, world_sampler=world_sampler)


def _episode_info(infos: Mapping[str, Any]) -> dict[str, Any]:
    """Episode 0 of the batched env's infos as plain Python numbers."""
    metrics = {}
    for name in infos["metrics"]:  # METRICS, then FAULT_METRICS with a fault model on
        value = infos["metrics"][name][0]
        metrics[name] = bool(value) if name == "success" else int(value) if name in INT_METRICS else float(value)
    terms = {name: float(infos["reward_terms"][name][0]) for name in REWARD_TERMS}
    return {"reward_terms": terms, "cost": float(infos["cost"][0]), "metrics": metrics}


class UsvFormationEnv(ParallelEnv):
    """The ``usv_formation_v0`` parallel env; build it with :func:`parallel_env`.

    The batch of one of :class:`~usv_formation_env.batched.BatchedFleetEnv` (without
    automatic reset), which holds the simulation, the observations, the reward and the
    episode bookkeeping; this class adds the agent dicts and rendering.

    Args:
        config: the mission (``config.env`` holds the env settings).
        render_mode: None, "rgb_array" or "human".
        world_sampler: draws each episode's world, ``f(config, rng) -> World``; it
            replaces ``config.world_sampler``. None: ``config.world_sampler``, or the
            config's fixed world if that is None.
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
        self.batch = BatchedFleetEnv(config, num_envs=1, world_sampler=world_sampler, autoreset=False)
        self.config = config = self.batch.config
        self.render_mode = render_mode
        self.metadata = {**type(self).metadata, "render_fps": config.env.render_fps}
        self.action_mode = config.env.action_mode
        n = config.n_vessels
        self.possible_agents = [f"usv_{i}" for i in range(n)]
        self._agent_index = {agent: i for i, agent in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self.observation_layout: Layout = self.batch.observation_layout
        self.state_layout: Layout = self.batch.state_layout
        low, high = self.observation_layout.low.astype(np.float32), self.observation_layout.high.astype(np.float32)
        # One space object per agent: seeding one agent's space must not reseed another's.
        self._observation_spaces = {a: spaces.Box(low, high, dtype=np.float32) for a in self.possible_agents}
        self._action_spaces = {a: spaces.Box(-1.0, 1.0, shape=(ACTION_SIZE,), dtype=np.float32) for a in self.possible_agents}
        self.state_space = spaces.Box(
            self.state_layout.low.astype(np.float32), self.state_layout.high.astype(np.float32), dtype=np.float32
        )
        self._action_shape = (ACTION_SIZE,)
        self._barycenter_trail: list[np.ndarray] = []
        self._renderer: Any = None
        self._window: Any = None
        self._reset_done = False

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
        return self.batch.simulation

    @property
    def fleet_state(self) -> FleetState:
        """The current simulation state (batch of one). Privileged: for NSB and analysis."""
        return self.batch.fleet_state

    @property
    def last_step_record(self) -> StepRecord | None:
        """What happened inside the last step (forces, closest distances), None right after reset."""
        return self.batch.last_step_record

    @property
    def episode_seed(self) -> int | None:
        """Seed of the current episode (None before the first reset)."""
        return int(self.batch.episode_seeds[0]) if self._reset_done else None

    def nsb_guidance(self) -> GuidanceOutput:
        """NSB guidance of the current state (``simulation.guidance(fleet_state)``, cached per state)."""
        return self.batch.nsb_guidance()

    def nsb_action(self) -> np.ndarray:
        """The velocity actions of the NSB baseline for the current state, float32 (n, 2)."""
        return self.batch.nsb_action()[0]

    # ------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        seed = check_seed(seed)
        eta = self._reset_options(options)
        obs = self.batch.reset(seed=seed, eta=None if eta is None else eta[None])
        self._reset_done = True
        alive = self.batch.alive()[0]
        self.agents = [a for a in self.possible_agents if alive[self._agent_index[a]]]
        if self.render_mode is not None:
            self._barycenter_trail = [self.fleet_state.positions[0].mean(axis=0)]
        observations = {a: obs[0, self._agent_index[a]] for a in self.agents}
        info = _episode_info(self.batch.reset_infos)
        infos = {
            a: {"reward_terms": dict(info["reward_terms"]), "cost": 0.0, "metrics": dict(info["metrics"])} for a in self.agents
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
        if not self._reset_done:
            raise RuntimeError("step() called before reset(): call reset(seed=...) first")
        if not self.agents:
            raise RuntimeError("the episode is over (all agents are terminated or truncated): call reset() to start a new one")
        if not isinstance(actions, Mapping):
            raise ValueError(f"actions must be a dict agent -> action, got {type(actions).__name__}")
        # Fast path: the whole fleet live and acting, each a float32 array of shape (2,) in the box.
        if len(actions) == len(self.agents) == len(self.possible_agents):
            try:
                values = [actions[a] for a in self.agents]
            except KeyError:
                values = None
            if values is not None and all(
                type(v) is np.ndarray and v.dtype == np.float32 and v.shape == self._action_shape for v in values
            ):
                out = np.array(values)[None]
                if out.min() >= np.float32(-1.0) and out.max() <= np.float32(1.0):  # False for NaN too
                    return out
        unknown = sorted((a for a in actions if a not in self.agents), key=str)
        if unknown:
            raise ValueError(f"actions for unknown or finished agent(s) {unknown}; live agents are {self.agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"missing actions for agent(s) {missing}: every live agent acts at every step ({self.agents})")
        out = np.zeros((1, self.config.n_vessels, ACTION_SIZE), dtype=np.float32)  # a lost vessel's action: 0, unused
        for agent in self.agents:
            subject = f"action of {agent}"
            shape_text = f"{self._action_shape}, an array [a0, a1]"
            out[0, self._agent_index[agent]] = check_action_array(
                actions[agent], self._action_shape, subject, subject, shape_text
            )
        return out

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        action = self._validate_actions(actions)
        obs, reward, terminated, truncated, batch_infos = self.batch.step_checked(action)
        live = self.agents
        dead = batch_infos.get("dead")  # (1, n), only under a fault model: the vessels lost so far
        lost = None if dead is None or not dead[0].any() else dead[0]
        info = _episode_info(batch_infos)
        rewards = dict.fromkeys(live, float(reward[0]))
        truncations = dict.fromkeys(live, bool(truncated[0]))
        if lost is None:  # the whole fleet afloat: the common case, without per-agent lookups
            observations = dict(zip(self.possible_agents, obs[0]))
            terminations = dict.fromkeys(live, bool(terminated[0]))
        else:
            observations = {a: obs[0, self._agent_index[a]] for a in live}
            terminations = {a: bool(terminated[0] or lost[self._agent_index[a]]) for a in live}
        terms, cost, metrics = info["reward_terms"], info["cost"], info["metrics"]
        infos = {a: {"reward_terms": dict(terms), "cost": cost, "metrics": dict(metrics)} for a in live}
        if terminated[0] or truncated[0]:
            self.agents = []
        elif lost is not None:  # a lost vessel's agent terminates alone; the others go on
            self.agents = [a for a in live if not lost[self._agent_index[a]]]
        if self.render_mode is not None:
            self._barycenter_trail.append(self.fleet_state.positions[0].mean(axis=0))
            if self.render_mode == "human":
                self._render_human()
        return observations, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state vector, float32 (see the module docstring and ``state_layout``)."""
        return self.batch.state()[0]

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
            self.simulation, self.fleet_state, self.nsb_guidance(), np.asarray(self._barycenter_trail), self.episode_seed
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
