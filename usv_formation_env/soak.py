"""The soak: random legal missions and random actions through the batched env, checked at every step.

``usv-formation soak --steps N`` (:func:`run_soak`) runs
:class:`~usv_formation_env.batched.BatchedFleetEnv` with automatic reset for N env-steps
(one env-step: one guidance step of one episode) in *segments*. Each segment draws a legal
mission from :data:`CONFIG_SPACE` (a registered scenario and overrides of its fields) and
a batch size B from :attr:`SoakPlan.num_envs`, resets the B episodes from a seed of the
run's generator and takes :attr:`SoakPlan.segment_steps` batched steps of random legal
actions: uniform in the box, the box's bounds and zeros, zeros, NSB's actions, float64
arrays; now and then it restarts some episodes on request (:meth:`BatchedFleetEnv.restart`).
Everything is drawn from ``SoakPlan.seed``: a run is reproducible up to its timings and
its memory readings.

Checks, each counted and its first examples kept in the report:

- ``finite``: observations, rewards, every array of ``infos`` (reward terms, cost,
  metrics, the final observations of finished episodes), the global state
  (:meth:`BatchedFleetEnv.state`) and every float array of the simulation state
  (:class:`~usv_formation_env.state.FleetState`: poses, velocities, controller state,
  slots, faults) are finite (no NaN, no inf) after every step, but for the +inf that
  :data:`INFINITE_MEANS_NONE` documents;
- ``episodes``: no episode is lost. An episode ends in the step in which it is truncated
  at the time limit (exactly ``SimulationConfig.guidance_steps`` steps, not one early or
  late) or terminated for a reason the config allows (a contact under
  ``collision_handling="terminate"``); ``infos["done"]`` marks exactly those; the
  automatic reset starts the next episode in the same step (``infos["final_observation"]``
  present, the slot's step count and mission time back to 0, its returned observation the
  first of the new episode); every episode's mission time is its step count times
  ``guidance_dt``. Episodes started = ended + restarted on request + still running at the
  end;
- ``exceptions``: no step raises (a raising segment is recorded and the run goes on with
  the next segment);
- ``steps``: the run reached ``steps`` env-steps (only a :attr:`SoakPlan.max_seconds`
  budget stops it earlier);
- ``memory``: the resident memory of the process (``/proc/self/statm``) stays flat
  after the warm-up: its peak after the warm-up is at most ``1 + memory_tolerance`` times
  its value at the end of the warm-up. The warm-up is the first ``warmup_fraction`` of the
  env-steps (10 % by default), and at least the *tour*: the first segments, in which every
  value of every :class:`Choice` marked ``tour`` is used once (segment k takes value
  k mod len(values)), so that every code path (action modes and frames, backends, guidance
  variants) has compiled and allocated before the memory is watched.

The report (:func:`run_soak`, written as JSON by the command) holds the verdict of each
check, the totals (env-steps, vessel-steps, episodes), the throughput, the memory samples
and each segment's mission (its scenario and ``--set KEY=VALUE`` overrides, which
reproduce it in every other command); :func:`plot_memory` draws the memory over the run.
Imports numpy and the core only; matplotlib inside :func:`plot_memory`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .batched import SEED_BOUND, BatchedFleetEnv
from .config import (
    ACTION_FRAMES,
    ACTION_MODES,
    COLLISION_HANDLING,
    FORMATION_SHAPES,
    ConfigError,
    FleetConfig,
    _choice,
    _fail,
    _finite,
    _integer,
    _positive,
    apply_overrides,
)
from .scenarios import SCENARIOS, get_scenario, make_config

__all__ = [
    "ACTION_KINDS",
    "CONFIG_SPACE",
    "FAULT_MODES",
    "INFINITE_MEANS_NONE",
    "Choice",
    "Integers",
    "MissionDraw",
    "SoakPlan",
    "Uniform",
    "Vector",
    "draw_mission",
    "nonfinite_arrays",
    "plot_memory",
    "random_actions",
    "resident_memory_bytes",
    "run_soak",
    "tour_length",
]

Keys = str | tuple[str, ...]


@dataclass(frozen=True, kw_only=True)
class _Dimension:
    """One dimension of the config space: the field(s) it sets and how often.

    Attributes:
        key: a dotted config path (as ``--set`` takes it: ``guidance.activation``), a
            tuple of them set together from one drawn tuple, or ``"scenario"``.
        p: probability that a mission overrides the scenario's value (else it keeps it).
        group: ``"core"`` or ``"fault"``; :attr:`SoakPlan.faults` decides how the fault
            dimensions are drawn.
    """

    key: Keys
    p: float = 1.0
    group: str = "core"

    def draw(self, rng: np.random.Generator) -> Any:
        raise NotImplementedError

    def assign(self, value: Any) -> dict[str, Any]:
        """The ``{dotted key: value}`` pairs of a drawn value."""
        if isinstance(self.key, tuple):
            return dict(zip(self.key, value))
        return {self.key: value}


@dataclass(frozen=True, kw_only=True)
class Choice(_Dimension):
    """One of ``values`` (with ``weights``, default uniform); ``tour``: covered by the warm-up tour."""

    values: tuple[Any, ...]
    weights: tuple[float, ...] | None = None
    tour: bool = True

    def draw(self, rng: np.random.Generator) -> Any:
        p = None if self.weights is None else np.asarray(self.weights) / np.sum(self.weights)
        return self.values[int(rng.choice(len(self.values), p=p))]


@dataclass(frozen=True, kw_only=True)
class Uniform(_Dimension):
    """A float uniform in [low, high]."""

    low: float
    high: float

    def draw(self, rng: np.random.Generator) -> float:
        return float(rng.uniform(self.low, self.high))


@dataclass(frozen=True, kw_only=True)
class Integers(_Dimension):
    """An integer uniform in [low, high] (both included)."""

    low: int
    high: int

    def draw(self, rng: np.random.Generator) -> int:
        return int(rng.integers(self.low, self.high + 1))


@dataclass(frozen=True, kw_only=True)
class Vector(_Dimension):
    """A pair (north, east), each component uniform in [low, high]."""

    low: float
    high: float

    def draw(self, rng: np.random.Generator) -> list[float]:
        return [float(x) for x in rng.uniform(self.low, self.high, size=2)]


_EXTRA_OBSTACLES: tuple[list[dict[str, Any]], ...] = (
    [],
    [{"type": "point", "position": [100.0, 0.0]}],
    [{"type": "polygon", "vertices": [[90.0, -10.0], [110.0, -10.0], [110.0, 10.0], [90.0, 10.0]]}],
    [{"type": "segment", "start": [60.0, 40.0], "end": [120.0, -20.0]}, {"type": "point", "position": [150.0, 25.0]}],
    [{"type": "polyline", "vertices": [[70.0, -60.0], [100.0, -20.0], [130.0, -60.0]]}],
)

CONFIG_SPACE: tuple[_Dimension, ...] = (
    # the scenario: the base mission, with its world sampler if procedural
    Choice(key="scenario", values=tuple(SCENARIOS), tour=False),
    # the fleet and the world
    Integers(key="n_vessels", low=2, high=14),
    Vector(key="current", low=-40.0, high=40.0, p=0.5),
    Choice(key="obstacles", values=_EXTRA_OBSTACLES, p=0.3),
    Choice(key="formation.shape", values=FORMATION_SHAPES),
    Uniform(key="formation.size", low=20.0, high=120.0),
    Vector(key="path.goal", low=-250.0, high=250.0, p=0.3),
    Uniform(key="path.duration", low=10.0, high=100.0, p=0.5),
    Uniform(key="initial.spread", low=30.0, high=80.0, p=0.5),
    Uniform(key="initial.min_separation", low=0.0, high=10.0, p=0.5),
    # time: (physics, control, guidance) steps in s, nested as SimulationConfig requires
    Choice(
        key=("simulation.dt", "simulation.control_dt", "simulation.guidance_dt"),
        values=((0.01, 0.01, 0.1), (0.02, 0.02, 0.1), (0.05, 0.05, 0.1), (0.1, 0.1, 0.1), (0.05, 0.1, 0.2), (0.025, 0.05, 0.5)),
        weights=(4, 1, 1, 1, 1, 1),
    ),
    Uniform(key="simulation.duration", low=1.0, high=40.0),
    Choice(key="simulation.backend", values=("numba", "numpy"), weights=(6, 1)),
    # guidance and control
    Uniform(key="guidance.safe_distance", low=5.0, high=20.0, p=0.5),
    Choice(key="guidance.projection", values=("sequential", "augmented")),
    Choice(key="guidance.priority_rule", values=("discounted", "literal")),
    Choice(key="guidance.activation", values=("distance", "set_based")),
    Choice(key="guidance.max_speed", values=(None, 3.0, 6.0, 12.0)),
    Integers(key="guidance.max_obstacle_tasks", low=1, high=4, p=0.5),
    Choice(key="guidance.reassign_period", values=(0.0, 0.5, 2.0), p=0.5),
    Uniform(key="guidance.lambda_o", low=0.2, high=2.0, p=0.3),
    Choice(key="controller.max_surge_force", values=(None, 50.0, 100.0, 200.0)),
    Choice(key="controller.max_yaw_moment", values=(None, 10.0, 20.0, 40.0)),
    Uniform(key="controller.course_lead_gain", low=0.0, high=3.0, p=0.3),
    # the env
    Choice(key="env.action_mode", values=ACTION_MODES),
    Choice(key="env.action_frame", values=ACTION_FRAMES),
    Choice(key="env.collision_handling", values=COLLISION_HANDLING),
    Integers(key="env.k_nearest_vessels", low=0, high=6),
    Integers(key="env.k_nearest_obstacles", low=0, high=4),
    Uniform(key="env.velocity_scale", low=1.0, high=60.0, p=0.5),
    Uniform(key="env.residual_scale", low=0.5, high=5.0, p=0.5),
    Uniform(key="env.thrust_surge_limit", low=10.0, high=200.0, p=0.5),
    Uniform(key="env.thrust_yaw_limit", low=5.0, high=60.0, p=0.5),
    Uniform(key="reward.collision", low=0.0, high=50.0, p=0.3),
    # the fault models (FaultConfig), each drawn from its active range
    Choice(key="faults.loss_vessel", values=("random", 0, 1), group="fault"),
    Uniform(key="faults.loss_time", low=0.0, high=30.0, group="fault"),
    Choice(key="faults.loss_probability", values=(1.0, 0.5), group="fault"),
    Choice(key="faults.actuator_vessel", values=("random", 0, 1), group="fault"),
    Uniform(key="faults.actuator_time", low=0.0, high=30.0, group="fault"),
    Uniform(key="faults.surge_limit_fraction", low=0.0, high=0.9, group="fault"),
    Uniform(key="faults.yaw_limit_fraction", low=0.0, high=0.9, group="fault"),
    Uniform(key="faults.position_noise", low=0.1, high=5.0, group="fault"),
    Uniform(key="faults.velocity_noise", low=0.05, high=1.0, group="fault"),
    Integers(key="faults.neighbour_delay_steps", low=1, high=10, group="fault"),
    Uniform(key="faults.neighbour_drop_probability", low=0.05, high=0.9, group="fault"),
    Uniform(key="faults.current_magnitude_std", low=1.0, high=20.0, group="fault"),
    Uniform(key="faults.current_direction_std", low=0.05, high=1.0, group="fault"),
    Uniform(key="faults.current_time_constant", low=5.0, high=120.0, group="fault"),
)
"""The soak's config space: every dimension a mission may vary, with legal ranges.

The ranges are legal for each field alone; a combination the env refuses (formation slots
closer than the safe distance, a procedural world that does not fit the path) raises
:class:`~usv_formation_env.config.ConfigError` and is redrawn (counted in the report as
``rejected_draws``). Time steps are the nested triples of the integration-step study
(0.1 s and coarser pass the soak's checks, if not the paper's accuracy). Mission lengths
up to 40 s keep several episodes per slot in a segment. The fault dimensions (``group="fault"``)
are drawn from their active ranges: under ``faults="on"`` every fault model is on in every
mission (a vessel lost and one degraded in every episode of probability 1, before 30 s;
noisy, delayed and dropped neighbour information; a Gauss-Markov current).
"""

FAULT_MODES = ("on", "random", "off")
"""How the fault dimensions are drawn: always (``on``), with probability 1/2 each (``random``), never (``off``)."""

ACTION_KINDS = ("uniform", "edges", "zeros", "nsb", "float64")
"""The random actions of a step: uniform in [-1, 1]; each component one of -1, 0, 1 (the box's bounds and
zero); all zeros; NSB's velocity actions; uniform as a float64 array."""


def tour_length(space: Sequence[_Dimension] = CONFIG_SPACE) -> int:
    """Segments of the warm-up tour: the most values of a :class:`Choice` marked ``tour``."""
    return max((len(d.values) for d in space if isinstance(d, Choice) and d.tour), default=0)


@dataclass(frozen=True, kw_only=True)
class MissionDraw:
    """A drawn mission of the soak.

    Attributes:
        scenario: the registered scenario it starts from.
        overrides: ``KEY=VALUE`` overrides (JSON values), as ``--set`` takes them.
        config: the mission.
        rejected: draws refused before this one, with the first line of each refusal.
    """

    scenario: str
    overrides: tuple[str, ...]
    config: FleetConfig
    rejected: tuple[str, ...] = ()


def _override(key: str, value: Any) -> str:
    return f"{key}={json.dumps(value)}"


def draw_mission(
    rng: np.random.Generator,
    segment: int = 0,
    faults: str = "on",
    pinned: Sequence[str] = (),
    scenarios: Sequence[str] = (),
    space: Sequence[_Dimension] = CONFIG_SPACE,
    max_attempts: int = 200,
) -> MissionDraw:
    """A mission drawn from ``space`` whose config validates: segment ``segment`` of a run with these ``faults``.

    In the tour (``segment < tour_length(space)``) every :class:`Choice` marked ``tour``
    takes value ``segment mod len(values)``; the other dimensions are drawn. ``pinned``
    (``KEY=VALUE`` strings, applied last) fixes fields in every mission; their keys are
    not drawn. ``scenarios``, if not empty, replaces the values of the ``"scenario"``
    dimension. A draw whose config raises :class:`ConfigError` is redrawn, up to
    ``max_attempts`` times.
    """
    _choice("draw_mission", "faults", faults, FAULT_MODES)
    pinned_keys = {str(item).partition("=")[0] for item in pinned}
    in_tour = segment < tour_length(space)
    if scenarios:
        space = [replace(d, values=tuple(scenarios)) if d.key == "scenario" else d for d in space]
    rejected: list[str] = []
    for _ in range(max_attempts):
        values: dict[str, Any] = {}
        for dim in space:
            keys = dim.key if isinstance(dim.key, tuple) else (dim.key,)
            if pinned_keys.intersection(keys) or (dim.group == "fault" and faults == "off"):
                continue
            if in_tour and isinstance(dim, Choice) and dim.tour:
                values.update(dim.assign(dim.values[segment % len(dim.values)]))
                continue
            p = dim.p
            if dim.group == "fault":
                p = 1.0 if faults == "on" else 0.5
            if p >= 1.0 or rng.random() < p:
                values.update(dim.assign(dim.draw(rng)))
        scenario = values.pop("scenario", "paper2006")
        overrides = (*(_override(k, v) for k, v in values.items()), *pinned)
        try:
            config = apply_overrides(make_config(scenario), overrides)
        except ConfigError as exc:
            rejected.append(f"{scenario}: {str(exc).splitlines()[0]}")
            continue
        return MissionDraw(scenario=scenario, overrides=overrides, config=config, rejected=tuple(rejected))
    raise RuntimeError(
        f"no legal mission in {max_attempts} draws of the config space (pinned: {list(pinned)}); last refusals: {rejected[-3:]}"
    )


def random_actions(rng: np.random.Generator, env: BatchedFleetEnv, kind: str) -> np.ndarray:
    """Legal actions (B, n, 2) of ``kind`` (one of :data:`ACTION_KINDS`) for the env's current state."""
    shape = (env.num_envs, env.n_vessels, env.action_dim)
    if kind == "uniform":
        return rng.uniform(-1.0, 1.0, shape).astype(np.float32)
    if kind == "edges":
        return rng.choice(np.array([-1.0, 0.0, 1.0], dtype=np.float32), size=shape)
    if kind == "zeros":
        return np.zeros(shape, dtype=np.float32)
    if kind == "nsb":
        return env.nsb_action()
    if kind == "float64":
        return rng.uniform(-1.0, 1.0, shape)
    raise ValueError(f"kind={kind!r} is invalid: must be one of {list(ACTION_KINDS)}")


def resident_memory_bytes() -> int | None:
    """The process's resident memory now, bytes (``/proc/self/statm``); None where there is no /proc."""
    try:
        with open("/proc/self/statm") as statm:
            return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return None


@dataclass(frozen=True, kw_only=True)
class SoakPlan:
    """What a soak runs.

    Attributes:
        steps: env-steps in all (each batched step of B episodes counts B).
        seed: seed of every draw (missions, batch sizes, episode seeds, actions).
        num_envs: batch sizes B, one drawn per segment.
        segment_steps: batched steps per mission; missions last at most 40 s, 400
            guidance steps, so every slot ends episodes within a segment.
        faults: :data:`FAULT_MODES`.
        pinned: ``KEY=VALUE`` overrides applied to every mission (``--set``).
        scenarios: the scenarios missions start from; empty: every registered one.
        warmup_fraction: share of the env-steps before the memory is watched (at
            least the tour).
        memory_tolerance: allowed growth of the resident memory after the warm-up, a
            fraction of its value at the end of the warm-up.
        memory_samples: about this many readings of the resident memory.
        restart_probability: chance per batched step of restarting some episodes.
        max_examples: examples kept in the report per check.
        max_seconds: a wall-time budget, s: the run stops at the first batched step past
            it, and its ``steps`` check fails (fewer env-steps than planned); None: no budget.
    """

    steps: int
    seed: int = 0
    num_envs: tuple[int, ...] = (1, 8, 32, 64)
    segment_steps: int = 600
    faults: str = "on"
    pinned: tuple[str, ...] = ()
    scenarios: tuple[str, ...] = ()
    warmup_fraction: float = 0.1
    memory_tolerance: float = 0.05
    memory_samples: int = 200
    restart_probability: float = 0.002
    max_examples: int = 20
    max_seconds: float | None = None

    def __post_init__(self) -> None:
        owner = "SoakPlan"
        for name in ("steps", "segment_steps", "memory_samples", "max_examples"):
            _integer(owner, name, getattr(self, name), 1)
        _integer(owner, "seed", self.seed, 0)
        if isinstance(self.num_envs, str) or not isinstance(self.num_envs, Sequence) or not self.num_envs:
            _fail(owner, "num_envs", self.num_envs, "must be a non-empty sequence of integers >= 1")
        for k, size in enumerate(self.num_envs):
            _integer(owner, f"num_envs[{k}]", size, 1)
        object.__setattr__(self, "num_envs", tuple(int(b) for b in self.num_envs))
        _choice(owner, "faults", self.faults, FAULT_MODES)
        for name in ("pinned", "scenarios"):
            if isinstance(getattr(self, name), str):
                _fail(owner, name, getattr(self, name), "must be a sequence of strings, not one string")
        object.__setattr__(self, "pinned", tuple(str(item) for item in self.pinned))
        object.__setattr__(self, "scenarios", tuple(get_scenario(name).name for name in self.scenarios))
        if self.max_seconds is not None:
            _positive(owner, "max_seconds", self.max_seconds)
        for name, high in (("warmup_fraction", 1.0), ("memory_tolerance", math.inf), ("restart_probability", 1.0)):
            if not 0.0 <= _finite(owner, name, getattr(self, name)) <= high:
                _fail(owner, name, getattr(self, name), f"must be in [0, {high}]")


@dataclass
class _Findings:
    """Counts and first examples of failed checks."""

    max_examples: int
    counts: dict[str, int] = field(default_factory=dict)
    examples: dict[str, list[dict[str, Any]]] = field(default_factory=dict)

    def add(self, check: str, **example: Any) -> None:
        self.counts[check] = self.counts.get(check, 0) + 1
        kept = self.examples.setdefault(check, [])
        if len(kept) < self.max_examples:
            kept.append(example)

    def total(self, prefix: str) -> int:
        return sum(n for name, n in self.counts.items() if name.split(":")[0] == prefix)


INFINITE_MEANS_NONE = frozenset({"faults.loss_time", "faults.actuator_time", "faults.tau_limit"})
"""Fields of :class:`~usv_formation_env.state.FleetState` where +inf is a documented value ("no fault", "no
limit"; :class:`~usv_formation_env.faults.FaultState`): there NaN and -inf are still findings, +inf is not."""


def nonfinite_arrays(tree: Any, prefix: str, infinite_means_none: frozenset[str] = frozenset()) -> list[str]:
    """Names of the float arrays in ``tree`` (nested dicts and dataclasses of arrays) holding NaN or inf.

    A name is ``prefix`` followed by the keys and field names down to the array (``infos.metrics.time_s``).
    In the arrays whose names, less ``prefix.``, are in ``infinite_means_none`` only NaN and -inf count.
    """
    if isinstance(tree, Mapping):
        items = tree.items()
    elif dataclasses.is_dataclass(tree) and not isinstance(tree, type):
        items = ((f.name, getattr(tree, f.name)) for f in dataclasses.fields(tree))
    else:
        array = np.asarray(tree) if isinstance(tree, np.ndarray | float | int) else None
        if array is None or array.dtype.kind != "f":
            return []
        name = prefix.partition(".")[2]
        bad = np.isnan(array) | (array == -np.inf) if name in infinite_means_none else ~np.isfinite(array)
        return [prefix] if bad.any() else []
    return [found for key, value in items for found in nonfinite_arrays(value, f"{prefix}.{key}", infinite_means_none)]


class _EpisodeMonitor:
    """The episode bookkeeping of one segment, checked against the env's after every step."""

    def __init__(self, env: BatchedFleetEnv, findings: _Findings, segment: int) -> None:
        self.env, self.findings, self.segment = env, findings, segment
        self.limit = env.config.simulation.guidance_steps
        self.guidance_dt = env.config.simulation.guidance_dt
        self.terminate_on_contact = env.config.env.collision_handling == "terminate"
        self.steps = np.zeros(env.num_envs, dtype=np.int64)
        self.started = env.num_envs
        self.truncated = self.terminated = self.restarted = 0

    def _fail(self, check: str, step: int, episodes: np.ndarray, detail: str) -> None:
        rows = np.flatnonzero(episodes)
        seeds = [int(self.env.episode_seeds[b]) for b in rows[:5]]
        self.findings.add(
            f"episodes:{check}", segment=self.segment, step=step, episodes=rows[:5].tolist(), seeds=seeds, detail=detail
        )

    def restarted_on_request(self, episodes: np.ndarray) -> None:
        self.steps[episodes] = 0
        self.restarted += len(episodes)
        self.started += len(episodes)

    def check_step(self, step: int, obs: np.ndarray, terminated: np.ndarray, truncated: np.ndarray, infos: dict) -> None:
        env = self.env
        self.steps += 1
        done = terminated | truncated
        time_s = np.asarray(infos["metrics"]["time_s"])
        off = ~np.isclose(time_s, self.steps * self.guidance_dt, rtol=1e-9, atol=1e-9)
        if off.any():
            self._fail("time", step, off, f"mission time {time_s[off][:3].tolist()} s after {self.steps[off][:3].tolist()} steps")
        early = truncated & ~terminated & (self.steps < self.limit)
        if early.any():
            self._fail("truncated_early", step, early, f"truncated after {self.steps[early][:3].tolist()} of {self.limit} steps")
        overran = ~done & (self.steps >= self.limit)
        if overran.any():
            self._fail("lost", step, overran, f"still running after {self.steps[overran][:3].tolist()} of {self.limit} steps")
        contacts = np.asarray(infos["metrics"]["contacts"]) > 0
        unexplained = terminated & ~(contacts & self.terminate_on_contact)
        if unexplained.any():
            self._fail(
                "terminated_without_cause", step, unexplained, "terminated without a contact under collision_handling='terminate'"
            )
        marked = infos.get("done", np.zeros_like(done))
        if not np.array_equal(marked, done):
            self._fail("done_mask", step, marked != done, "infos['done'] differs from terminated | truncated")
        if done.any():
            self._check_autoreset(step, done, obs, infos)
        self.truncated += int(np.count_nonzero(truncated & ~terminated))
        self.terminated += int(np.count_nonzero(terminated))
        self.started += int(np.count_nonzero(done))
        self.steps[done] = 0
        running = env.episode_steps
        if not np.array_equal(running, self.steps):
            self._fail("step_count", step, running != self.steps, "the env's episode step counts differ from the steps taken")

    def _check_autoreset(self, step: int, done: np.ndarray, obs: np.ndarray, infos: dict) -> None:
        env = self.env
        if "final_observation" not in infos:
            self._fail("no_autoreset", step, done, "an episode ended and infos has no final_observation")
            return
        restarted = (env.fleet_state.time == 0.0) & (env.episode_steps == 0)
        if not restarted[done].all():
            self._fail("no_autoreset", step, done & ~restarted, "a finished episode was not restarted in the same step")
        fresh = env.observations()
        same = np.array([np.array_equal(fresh[b], obs[b]) for b in range(env.num_envs)])
        if not same[done].all():
            self._fail("reset_observation", step, done & ~same, "the returned observation is not the new episode's first")
        seeds = np.asarray(env.reset_infos["episode_seed"])
        if not np.array_equal(seeds, env.episode_seeds):
            self._fail("reset_infos", step, seeds != env.episode_seeds, "reset_infos['episode_seed'] differs from episode_seeds")

    def counts(self) -> dict[str, int]:
        running = self.env.num_envs
        return {
            "started": self.started,
            "truncated": self.truncated,
            "terminated": self.terminated,
            "restarted_on_request": self.restarted,
            "running_at_end": running,
        }


def _memory_verdict(samples: list[tuple[int, int]], warmup_steps: int, tolerance: float) -> dict[str, Any]:
    after = [rss for steps, rss in samples if steps >= warmup_steps]
    result: dict[str, Any] = {
        "definition": (
            "peak resident memory after the warm-up <= (1 + tolerance) x the first reading at or after the end of the warm-up"
        ),
        "warmup_env_steps": warmup_steps,
        "tolerance": tolerance,
        "samples": [{"env_steps": s, "resident_mb": rss / 2**20} for s, rss in samples],
    }
    if len(after) < 2:
        return {**result, "passed": None, "why": "fewer than two readings after the warm-up: no /proc, or a run too short"}
    baseline, peak = after[0], max(after)
    steps = np.array([s for s, _ in samples if s >= warmup_steps], dtype=float)
    slope = np.polyfit(steps, np.array(after, dtype=float), 1)[0] if np.ptp(steps) > 0 else 0.0
    return {
        **result,
        "passed": bool(peak <= (1.0 + tolerance) * baseline),
        "baseline_mb": baseline / 2**20,
        "peak_after_warmup_mb": peak / 2**20,
        "final_mb": after[-1] / 2**20,
        "growth": peak / baseline - 1.0,
        "slope_mb_per_million_env_steps": slope * 1e6 / 2**20,
    }


class _Soak:
    """The state of a running soak: the draws, the findings, the totals and the memory readings."""

    def __init__(self, plan: SoakPlan, progress: Callable[[int, int], None] | None) -> None:
        self.plan, self.progress = plan, progress
        self.rng = np.random.default_rng(plan.seed)
        self.findings = _Findings(plan.max_examples)
        self.tour = tour_length()
        self.sample_every = max(1, plan.steps // plan.memory_samples)
        self.next_sample = 0
        self.memory: list[tuple[int, int]] = []
        self.segments: list[dict[str, Any]] = []
        self.totals = {"env_steps": 0, "vessel_steps": 0, "batched_steps": 0, "rejected_draws": 0}
        self.episodes = dict.fromkeys(("started", "truncated", "terminated", "restarted_on_request", "running_at_end"), 0)
        self.stepping_s = 0.0
        self.start = time.perf_counter()

    def out_of_time(self) -> bool:
        return self.plan.max_seconds is not None and time.perf_counter() - self.start > self.plan.max_seconds

    def read_memory(self) -> None:
        if self.totals["env_steps"] >= self.next_sample:
            rss = resident_memory_bytes()
            if rss is not None:
                self.memory.append((self.totals["env_steps"], rss))
            self.next_sample = self.totals["env_steps"] + self.sample_every

    def build(self, segment: int) -> tuple[MissionDraw, BatchedFleetEnv, int, int, list[str]]:
        """A mission whose env builds and resets, its env, batch size and seed, and the refused draws."""
        plan, rng = self.plan, self.rng
        refused: list[str] = []
        for _ in range(200):
            num_envs = plan.num_envs[segment % len(plan.num_envs)] if segment < self.tour else int(rng.choice(plan.num_envs))
            env_seed = int(rng.integers(SEED_BOUND))
            mission = draw_mission(rng, segment, plan.faults, plan.pinned, plan.scenarios)
            refused.extend(mission.rejected)
            try:
                env = BatchedFleetEnv(mission.config, num_envs=num_envs)
                env.reset(seed=env_seed)
            except ConfigError as exc:  # a combination the env refuses: redraw
                refused.append(f"{mission.scenario}: {str(exc).splitlines()[0]}")
                continue
            except Exception as exc:  # a legal config that cannot start: a finding, then redraw
                error = "".join(traceback.format_exception_only(type(exc), exc)).strip()
                self.findings.add("exceptions", segment=segment, step=0, overrides=list(mission.overrides), error=error)
                refused.append(f"{mission.scenario}: {error.splitlines()[0]}")
                continue
            return mission, env, num_envs, env_seed, refused
        raise RuntimeError(f"segment {segment}: no mission in 200 draws whose env starts; last refusals: {refused[-3:]}")

    def check_finite(self, segment: int, step: int, env: BatchedFleetEnv, obs, rewards, infos) -> None:
        for name in (
            *nonfinite_arrays({"obs": obs, "rewards": rewards}, "step"),
            *nonfinite_arrays(infos, "infos"),
            *nonfinite_arrays(env.state(), "state"),
            *nonfinite_arrays(env.fleet_state, "fleet_state", INFINITE_MEANS_NONE),
        ):
            self.findings.add(f"finite:{name}", segment=segment, step=step, seeds=env.episode_seeds[:5].tolist())

    def run_segment(self, segment: int) -> None:
        plan, rng, totals = self.plan, self.rng, self.totals
        mission, env, num_envs, env_seed, refused = self.build(segment)
        totals["rejected_draws"] += len(refused)
        monitor = _EpisodeMonitor(env, self.findings, segment)
        record: dict[str, Any] = {
            "segment": segment,
            "scenario": mission.scenario,
            "overrides": list(mission.overrides),
            "num_envs": num_envs,
            "n_vessels": env.n_vessels,
            "seed": env_seed,
            "rejected_draws": len(refused),
            "first_rejections": refused[:3],
        }
        batched = 0
        start = time.perf_counter()
        try:
            while batched < plan.segment_steps and totals["env_steps"] < plan.steps and not self.out_of_time():
                actions = random_actions(rng, env, ACTION_KINDS[int(rng.integers(len(ACTION_KINDS)))])
                t0 = time.perf_counter()
                obs, rewards, terminated, truncated, infos = env.step(actions)
                self.stepping_s += time.perf_counter() - t0
                batched += 1
                self.check_finite(segment, batched, env, obs, rewards, infos)
                monitor.check_step(batched, obs, terminated, truncated, infos)
                if plan.restart_probability and rng.random() < plan.restart_probability:
                    chosen = np.flatnonzero(rng.random(num_envs) < 0.5)
                    env.restart(chosen)
                    monitor.restarted_on_request(chosen)
                totals["env_steps"] += num_envs
                totals["vessel_steps"] += num_envs * env.n_vessels
                totals["batched_steps"] += 1
                self.read_memory()
                if self.progress is not None:
                    self.progress(min(totals["env_steps"], plan.steps), plan.steps)
        except Exception as exc:  # any exception of a legal step is a finding; the run goes on with the next segment
            error = "".join(traceback.format_exception_only(type(exc), exc)).strip()
            self.findings.add("exceptions", segment=segment, step=batched + 1, overrides=list(mission.overrides), error=error)
            record["exception"] = error
        counts = monitor.counts()
        for key, value in counts.items():
            self.episodes[key] += value
        record.update(batched_steps=batched, env_steps=batched * num_envs, seconds=time.perf_counter() - start, episodes=counts)
        self.segments.append(record)

    def run(self) -> dict[str, Any]:
        plan = self.plan
        self.start = start = time.perf_counter()
        self.read_memory()
        tour_env_steps = None
        segment = 0
        while self.totals["env_steps"] < plan.steps and not self.out_of_time():
            self.run_segment(segment)
            segment += 1
            if segment == self.tour:
                tour_env_steps = self.totals["env_steps"]
        wall = time.perf_counter() - start
        if tour_env_steps is None:  # the run ended inside the tour: all of it is warm-up
            tour_env_steps = self.totals["env_steps"]
        warmup_steps = max(int(math.ceil(plan.warmup_fraction * plan.steps)), tour_env_steps)
        memory = _memory_verdict(self.memory, warmup_steps, plan.memory_tolerance)
        failures = self.findings
        checks = {
            "finite": failures.total("finite") == 0,
            "episodes": failures.total("episodes") == 0,
            "exceptions": failures.total("exceptions") == 0,
            "memory": memory["passed"] is not False,
            "steps": self.totals["env_steps"] >= plan.steps,
        }
        totals = self.totals
        return {
            "passed": all(checks.values()),
            "checks": checks,
            "failures": dict(failures.counts),
            "examples": failures.examples,
            "plan": dataclasses.asdict(plan),
            "totals": {**totals, "segments": len(self.segments), "tour_segments": min(self.tour, len(self.segments))},
            "episodes": self.episodes,
            "throughput": {
                "wall_time_s": wall,
                "stepping_time_s": self.stepping_s,
                "env_steps_per_s": totals["env_steps"] / wall if wall > 0 else None,
                "vessel_steps_per_s": totals["vessel_steps"] / wall if wall > 0 else None,
                "stepping_env_steps_per_s": totals["env_steps"] / self.stepping_s if self.stepping_s > 0 else None,
            },
            "memory": memory,
            "segments": self.segments,
        }


def run_soak(plan: SoakPlan, progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Run the soak of ``plan``; returns the report (plain data; ``report["passed"]``: every check passed).

    ``progress(env_steps, plan.steps)`` is called after every batched step.
    """
    return _Soak(plan, progress).run()


def plot_memory(report: Mapping[str, Any], path: Path) -> Path:
    """The resident memory over the soak (PNG): readings, the warm-up shaded, the tolerance band."""
    from .render.plots import _new_figure

    memory = report["memory"]
    steps = np.array([s["env_steps"] for s in memory["samples"]], dtype=float)
    resident = np.array([s["resident_mb"] for s in memory["samples"]], dtype=float)
    fig = _new_figure((8.0, 3.6))
    ax = fig.subplots()
    ax.axvspan(0.0, memory["warmup_env_steps"] / 1e6, color="0.9", label="warm-up")
    ax.plot(steps / 1e6, resident, color="C0", lw=1.2, label="resident memory")
    if memory.get("baseline_mb") is not None:
        top = memory["baseline_mb"] * (1.0 + memory["tolerance"])
        ax.axhline(memory["baseline_mb"], color="0.4", lw=0.8, ls="--", label="after warm-up")
        ax.axhline(top, color="C3", lw=0.8, ls=":", label=f"+{100 * memory['tolerance']:.0f} %")
    verdict = {True: "flat", False: "GREW", None: "not judged"}[memory["passed"]]
    ax.set_title(f"soak: resident memory over {report['totals']['env_steps']:,} env-steps ({verdict})", fontsize=10)
    ax.set_xlabel("env-steps (millions)")
    ax.set_ylabel("resident memory (MiB)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
