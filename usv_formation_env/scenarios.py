"""Registry of named scenarios, and :func:`make_config` with keyword overrides.

``paper2006`` is the case study of the paper's Section IV: 8 vessels, a circle of
radius 40 m, the barycenter moved from [0, 0] to [200, 0] m by a quintic law in 80 s,
safe distance 15 m, w = [-10, -30] N, and two line obstacles. The paper gives neither
the obstacles' coordinates nor lambda_o, the time step, the mission length or the
initial configuration; our choices (see the config defaults) are:

- two walls forming a funnel across the path, from (85, +-75) to (110, +-30) m: the
  gap at the narrow end, 60 m, is narrower than the 80 m circle, and walls plus the
  15 m safe distance leave a 30 m wide lane, so the formation must open and re-form;
- lambda_o = 1 1/s, dt = 0.01 s, a 150 s mission, vessels at rest with random poses
  in a 90 m square round the path start.

``paper2006_literal`` is the same mission with the paper's literal maneuvering gains
(:func:`~usv_formation_env.config.paper_controller`); it shows why the defaults differ.

Procedural scenarios draw a new world at every reset from the reset seed (their
distributions are documented in :mod:`usv_formation_env.procedural`):
``random_obstacles`` (a random field of points, segments and polygons with a free
corridor), ``narrow_channel`` (two walls forming a channel narrower than the formation)
and ``random_current`` (``paper2006`` under a current of random direction and magnitude).

Fault scenarios (:mod:`usv_formation_env.faults`, ``docs/faults.md``):
``paper2006_vessel_loss`` (one vessel lost at 30 s; the 7 survivors re-form) and
``funnel_faults`` (the ladder's ``funnel`` with every fault model drawn per episode).

Each registered name is one :class:`Scenario`: the factory of its fixed config and,
for a procedural scenario, its world sampler. The config that :func:`make_config`
returns carries that sampler (``FleetConfig.world_sampler``; None for a fixed world),
overrides included, so every env gets the same worlds for the same seed whether it is
built from the name or from the config::

    usv.parallel_env(scenario="random_obstacles")
    usv.parallel_env(config=usv.make_config("random_obstacles"))  # the same worlds
    usv.parallel_env(config=usv.make_config("random_obstacles", n_vessels=12))  # still procedural

An explicit ``world_sampler=`` argument of an env replaces the config's; a config with
``world_sampler=None`` (``config={"world_sampler": None}``) keeps its fixed world.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from .config import (
    ConfigError,
    FaultConfig,
    FleetConfig,
    PathConfig,
    SegmentObstacle,
    config_from_dict,
    obstacle_from_dict,
    paper_controller,
)
from .procedural import NarrowChannelSampler, RandomCurrentSampler, RandomObstaclesSampler
from .world import WorldSampler

__all__ = [
    "DEFAULT_SCENARIO",
    "FAULT_SCENARIOS",
    "FUNNEL_FAULTS",
    "LADDER",
    "LADDER_SCENARIOS",
    "OVERRIDE_KEYS",
    "SCENARIOS",
    "Scenario",
    "get_scenario",
    "make_config",
    "register_scenario",
    "speed_limited",
    "world_sampler_for",
]

DEFAULT_SCENARIO = "paper2006"
"""The scenario of every env constructor and CLI command when none is named."""

ConfigFactory = Callable[[], FleetConfig]


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A registered scenario: its fixed config and, if procedural, the sampler of its worlds.

    Attributes:
        name: the name in :data:`SCENARIOS`.
        factory: zero-argument function returning the fixed part of the mission (fleet,
            path, gains, the obstacles every episode meets).
        world_sampler: draws each episode's world from the reset seed,
            ``f(config, rng) -> World``; None: a fixed-world scenario.
    """

    name: str
    factory: ConfigFactory
    world_sampler: WorldSampler | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"scenario name {self.name!r} must be a non-empty str")
        if not callable(self.factory):
            raise TypeError(f"scenario {self.name!r}: factory={self.factory!r} must be a zero-argument function -> FleetConfig")
        if self.world_sampler is not None and not callable(self.world_sampler):
            raise TypeError(
                f"scenario {self.name!r}: world_sampler={self.world_sampler!r} must be callable as f(config, rng) -> World"
            )

    @property
    def procedural(self) -> bool:
        """Whether each episode draws its own world."""
        return self.world_sampler is not None

    def config(self) -> FleetConfig:
        """A fresh config of the scenario, carrying its world sampler (``config.world_sampler``)."""
        cfg = self.factory()
        if not isinstance(cfg, FleetConfig):
            raise TypeError(f"the factory of scenario {self.name!r} returned {type(cfg).__name__}, expected a FleetConfig")
        return dataclasses.replace(cfg, world_sampler=self.world_sampler)


_REGISTRY: dict[str, Scenario] = {}


def register_scenario(name: str, factory: ConfigFactory | None = None, *, world_sampler: WorldSampler | None = None) -> Any:
    """Register the scenario ``name``: a zero-argument factory of its :class:`FleetConfig`.

    As a decorator, ``@register_scenario(name)`` or
    ``@register_scenario(name, world_sampler=sampler)``, it returns the factory
    unchanged; called with the factory, ``register_scenario(name, factory,
    world_sampler=sampler)``, it returns the :class:`Scenario`. ``world_sampler`` makes
    the scenario procedural: every config :func:`make_config` builds from it carries the
    sampler, whatever the factory's config holds in ``world_sampler``.
    """

    def wrap(fn: ConfigFactory) -> ConfigFactory:
        _add(Scenario(name=name, factory=fn, world_sampler=world_sampler))
        return fn

    if factory is None:
        return wrap
    return _add(Scenario(name=name, factory=factory, world_sampler=world_sampler))


def _add(scenario: Scenario) -> Scenario:
    if scenario.name in _REGISTRY:
        raise ValueError(f"scenario {scenario.name!r} is already registered")
    _REGISTRY[scenario.name] = scenario
    return scenario


def get_scenario(name: str) -> Scenario:
    """The registered :class:`Scenario` called ``name``."""
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ConfigError(f"unknown scenario {name!r}; registered scenarios: {sorted(_REGISTRY)}")
    return _REGISTRY[name]


def world_sampler_for(name: str) -> WorldSampler | None:
    """The world sampler of scenario ``name``, or None for a fixed-world scenario."""
    return get_scenario(name).world_sampler


class _ScenarioNames(Sequence[str]):
    """Live, read-only view of the registered scenario names."""

    def __getitem__(self, index):  # type: ignore[override]
        return tuple(_REGISTRY)[index]

    def __len__(self) -> int:
        return len(_REGISTRY)

    def __contains__(self, name: object) -> bool:
        return name in _REGISTRY

    def __repr__(self) -> str:
        return repr(tuple(_REGISTRY))


SCENARIOS: Sequence[str] = _ScenarioNames()


@register_scenario("paper2006")
def _paper2006() -> FleetConfig:
    return FleetConfig(
        obstacles=(
            SegmentObstacle(start=(85.0, 75.0), end=(110.0, 30.0)),
            SegmentObstacle(start=(85.0, -75.0), end=(110.0, -30.0)),
        ),
    )


@register_scenario("paper2006_literal")
def _paper2006_literal() -> FleetConfig:
    """The case study with the paper's literal maneuvering gains (it spins and collides)."""
    return dataclasses.replace(_paper2006(), controller=paper_controller())


@register_scenario("random_obstacles", world_sampler=RandomObstaclesSampler())
def _random_obstacles() -> FleetConfig:
    """The paper's fleet, path and current; obstacles drawn per episode by RandomObstaclesSampler."""
    return FleetConfig()


@register_scenario("narrow_channel", world_sampler=NarrowChannelSampler())
def _narrow_channel() -> FleetConfig:
    """The paper's fleet, path and current; a channel drawn per episode by NarrowChannelSampler."""
    return FleetConfig()


@register_scenario("random_current", world_sampler=RandomCurrentSampler())
def _random_current() -> FleetConfig:
    """``paper2006``; the current drawn per episode by RandomCurrentSampler."""
    return _paper2006()


# --------------------------------------------------------------------------- the ladder of learning scenarios

LADDER_MAX_SPEED = 6.0
"""Speed limit of the ladder's guidance, m/s: 1.28 times the paper path's peak speed of 4.69 m/s."""
LADDER_MAX_SURGE_FORCE = 100.0
"""Surge thrust limit of the ladder, N: about twice the 2 N s/m x 6 m/s + 40 N that holds the speed limit
straight into the strongest current of the ladder (``random_current_limited``)."""
LADDER_MAX_YAW_MOMENT = 20.0
"""Yaw moment limit of the ladder, N m: twice the 10 N m below which the yaw loop loses its linear range and spins."""
LADDER_RESIDUAL_FRACTION = 0.25
"""Residual action unit of the ladder as a fraction of the speed limit (1.5 m/s)."""
LADDER_DURATION = 120.0
"""Mission length of ``transit`` and ``dead_end``, s: the 80 s transfer and 40 s to re-form and hold station.
``funnel`` and the limited procedural scenarios keep the 150 s of the scenarios they limit: with the yaw limit a
vessel that re-forms late after the obstacles can still be turning at 120 s (2 of seeds 100100-100199 in ``funnel``)."""
OPEN_WATER_DURATION = 100.0
"""Mission length of ``open_water``, s."""
DEAD_END_WALL = SegmentObstacle(start=(140.0, 15.0), end=(140.0, 75.0))
"""The wall of ``dead_end``, m: square to the path, across the lanes of the slots 15-75 m to starboard of it."""


def speed_limited(config: FleetConfig, duration: float | None = None) -> FleetConfig:
    """``config`` with the ladder's limits and action units, lasting ``duration`` s (None: as long as ``config``).

    The guidance is limited to :data:`LADDER_MAX_SPEED` (``GuidanceConfig.max_speed``),
    the actuators to :data:`LADDER_MAX_SURGE_FORCE` and :data:`LADDER_MAX_YAW_MOMENT`;
    a velocity action of 1 is the speed limit, a residual action of 1 is
    :data:`LADDER_RESIDUAL_FRACTION` of it, and a thrust action of 1 is the actuator
    limit, so that no action mode commands more than the vessel can do.
    """
    return dataclasses.replace(
        config,
        guidance=dataclasses.replace(config.guidance, max_speed=LADDER_MAX_SPEED),
        controller=dataclasses.replace(
            config.controller, max_surge_force=LADDER_MAX_SURGE_FORCE, max_yaw_moment=LADDER_MAX_YAW_MOMENT
        ),
        env=dataclasses.replace(
            config.env,
            velocity_scale=LADDER_MAX_SPEED,
            residual_scale=LADDER_RESIDUAL_FRACTION * LADDER_MAX_SPEED,
            thrust_surge_limit=LADDER_MAX_SURGE_FORCE,
            thrust_yaw_limit=LADDER_MAX_YAW_MOMENT,
        ),
        simulation=dataclasses.replace(config.simulation, duration=config.simulation.duration if duration is None else duration),
    )


@register_scenario("open_water")
def _open_water() -> FleetConfig:
    """Form up from the random start and hold station at the start against the paper's current; no obstacles."""
    return speed_limited(FleetConfig(path=PathConfig(start=(0.0, 0.0), goal=(0.0, 0.0))), OPEN_WATER_DURATION)


@register_scenario("transit")
def _transit() -> FleetConfig:
    """Form up and move the barycenter along the paper's path (200 m in 80 s) in the paper's current; no obstacles."""
    return speed_limited(FleetConfig(), LADDER_DURATION)


@register_scenario("funnel")
def _funnel() -> FleetConfig:
    """``paper2006``'s funnel, path, current and 150 s mission with the ladder's limits."""
    return speed_limited(_paper2006())


@register_scenario("dead_end")
def _dead_end() -> FleetConfig:
    """The paper's path and current with :data:`DEAD_END_WALL` square to the way of the starboard slots."""
    return speed_limited(FleetConfig(obstacles=(DEAD_END_WALL,)), LADDER_DURATION)


@register_scenario("random_obstacles_limited", world_sampler=RandomObstaclesSampler())
def _random_obstacles_limited() -> FleetConfig:
    """``random_obstacles`` with the ladder's limits."""
    return speed_limited(_random_obstacles())


@register_scenario("narrow_channel_limited", world_sampler=NarrowChannelSampler())
def _narrow_channel_limited() -> FleetConfig:
    """``narrow_channel`` with the ladder's limits."""
    return speed_limited(_narrow_channel())


@register_scenario("random_current_limited", world_sampler=RandomCurrentSampler())
def _random_current_limited() -> FleetConfig:
    """``random_current`` with the ladder's limits."""
    return speed_limited(_random_current())


# --------------------------------------------------------------------------- fault scenarios

VESSEL_LOSS_TIME = 30.0
"""When ``paper2006_vessel_loss`` loses its vessel, s: mid-transfer, before the funnel."""
FUNNEL_FAULTS = FaultConfig(
    loss_vessel="random",
    loss_time=(20.0, 100.0),
    loss_probability=0.5,
    actuator_vessel="random",
    actuator_time=(0.0, 100.0),
    actuator_probability=0.5,
    surge_limit_fraction=0.5,
    yaw_limit_fraction=0.5,
    position_noise=0.5,
    velocity_noise=0.05,
    neighbour_delay_steps=2,
    neighbour_drop_probability=0.1,
    current_magnitude_std=5.0,
    current_direction_std=0.2,
    current_time_constant=60.0,
)
"""The faults of ``funnel_faults``, drawn per episode: half the episodes lose a random vessel at a random time in
20-100 s, half see a random vessel's thrust and yaw moment limits halved at a random time in 0-100 s; every episode
has 0.5 m / 0.05 m/s sensing noise, neighbour information 2 guidance steps (0.2 s) late with 10 % of the updates
dropped, and a current varying by 5 N (16 %) in magnitude and 0.2 rad in direction over about a minute."""


@register_scenario("paper2006_vessel_loss")
def _paper2006_vessel_loss() -> FleetConfig:
    """``paper2006`` with vessel 0 (whose slot varies with the seed) lost at :data:`VESSEL_LOSS_TIME`."""
    return dataclasses.replace(_paper2006(), faults=FaultConfig(loss_vessel=0, loss_time=VESSEL_LOSS_TIME))


@register_scenario("funnel_faults")
def _funnel_faults() -> FleetConfig:
    """The ladder's ``funnel`` with every fault model on, drawn per episode (:data:`FUNNEL_FAULTS`)."""
    return dataclasses.replace(_funnel(), faults=FUNNEL_FAULTS)


FAULT_SCENARIOS = ("paper2006_vessel_loss", "funnel_faults")
"""The registered scenarios with fault models on."""


LADDER = ("open_water", "transit", "funnel", "dead_end")
"""The ladder's rungs, easiest first; the limited procedural scenarios follow them in :data:`LADDER_SCENARIOS`."""
LADDER_SCENARIOS = (*LADDER, "random_obstacles_limited", "narrow_channel_limited", "random_current_limited")
"""Every speed- and thrust-limited scenario."""


OVERRIDE_KEYS = ("n_vessels", "current", "formation", "path", "obstacles", "max_time", "safe_distance", "config")


def _as_section(value: Any, name: str, aliases: Mapping[str, str]) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"override {name}={value!r} must be a mapping with keys {sorted(aliases)}")
    unknown = sorted(set(value) - set(aliases))
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in override {name}; allowed: {sorted(aliases)}")
    return {aliases[k]: v for k, v in value.items()}


def make_config(scenario: str = DEFAULT_SCENARIO, **overrides: Any) -> FleetConfig:
    """The named scenario's config with keyword overrides (NED, metres, newtons, seconds).

    The config carries the scenario's world sampler (``config.world_sampler``, None for
    a fixed-world scenario), and overrides keep it: an env built from the config draws
    the same worlds as one built from the name.

    Overrides:
        n_vessels: int.
        current: (w_n, w_e), N.
        formation: {"shape": "circle" | "line" | "wedge", "size": m}.
        path: {"start": (n, e), "goal": (n, e), "duration": s}.
        obstacles: list of {"type": "point", "position": (n, e)},
            {"type": "segment", "start": (n, e), "end": (n, e)},
            {"type": "polyline" | "polygon", "vertices": [(n, e), ...]} or obstacle objects.
        max_time: mission length, s.
        safe_distance: d of the obstacle-avoidance task, m.
        config: a nested mapping applied last by
            :func:`~usv_formation_env.config.config_from_dict` (any field of any section).
    """
    entry = get_scenario(scenario)
    unknown = sorted(set(overrides) - set(OVERRIDE_KEYS))
    if unknown:
        raise ConfigError(f"unknown override(s) {unknown}; allowed overrides: {list(OVERRIDE_KEYS)}")
    cfg = entry.config()
    data: dict[str, Any] = {}
    if "n_vessels" in overrides:
        data["n_vessels"] = overrides["n_vessels"]
    if "current" in overrides:
        data["current"] = overrides["current"]
    if "formation" in overrides:
        data["formation"] = _as_section(overrides["formation"], "formation", {"shape": "shape", "size": "size"})
    if "path" in overrides:
        data["path"] = _as_section(overrides["path"], "path", {"start": "start", "goal": "goal", "duration": "duration"})
    if "obstacles" in overrides:
        obstacles = overrides["obstacles"]
        if isinstance(obstacles, Mapping | str) or not isinstance(obstacles, Sequence):
            raise ConfigError(f"override obstacles must be a list of obstacles, got {type(obstacles).__name__}")
        data["obstacles"] = [obstacle_from_dict(o, f"obstacles[{k}]") for k, o in enumerate(obstacles)]
    if "max_time" in overrides:
        data["simulation"] = {"duration": overrides["max_time"]}
    if "safe_distance" in overrides:
        data["guidance"] = {"safe_distance": overrides["safe_distance"]}
    cfg = config_from_dict(data, base=cfg)
    if "config" in overrides:
        cfg = config_from_dict(overrides["config"], base=cfg)
    return cfg
