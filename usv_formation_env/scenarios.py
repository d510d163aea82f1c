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
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from .config import ConfigError, FleetConfig, SegmentObstacle, config_from_dict, obstacle_from_dict, paper_controller
from .procedural import NarrowChannelSampler, RandomCurrentSampler, RandomObstaclesSampler

if TYPE_CHECKING:
    import numpy as np

    from .world import World

__all__ = ["OVERRIDE_KEYS", "SCENARIOS", "make_config", "register_scenario", "register_world_sampler", "world_sampler_for"]

_REGISTRY: dict[str, Callable[[], FleetConfig]] = {}
_WORLD_SAMPLERS: dict[str, Callable[[FleetConfig, np.random.Generator], World]] = {}


def register_scenario(name: str) -> Callable[[Callable[[], FleetConfig]], Callable[[], FleetConfig]]:
    """Decorator registering a zero-argument factory of a :class:`FleetConfig` under ``name``."""

    def wrap(factory: Callable[[], FleetConfig]) -> Callable[[], FleetConfig]:
        if name in _REGISTRY:
            raise ValueError(f"scenario {name!r} is already registered")
        _REGISTRY[name] = factory
        return factory

    return wrap


def register_world_sampler(
    name: str,
) -> Callable[[Callable[[FleetConfig, np.random.Generator], World]], Callable[[FleetConfig, np.random.Generator], World]]:
    """Decorator registering the world sampler of the scenario ``name`` (a procedural scenario).

    A sampler ``f(config, rng) -> World`` draws one episode's world (batch of one) from
    the generator that the environments derive from the reset seed; environments built
    by scenario name use it at every reset.
    """

    def wrap(sampler: Callable[[FleetConfig, np.random.Generator], World]) -> Callable[[FleetConfig, np.random.Generator], World]:
        if name in _WORLD_SAMPLERS:
            raise ValueError(f"a world sampler for scenario {name!r} is already registered")
        _WORLD_SAMPLERS[name] = sampler
        return sampler

    return wrap


def world_sampler_for(name: str) -> Callable[[FleetConfig, np.random.Generator], World] | None:
    """The registered world sampler of scenario ``name``, or None for a fixed-world scenario."""
    return _WORLD_SAMPLERS.get(name)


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


@register_scenario("random_obstacles")
def _random_obstacles() -> FleetConfig:
    """The paper's fleet, path and current; obstacles drawn per episode by RandomObstaclesSampler."""
    return FleetConfig()


@register_scenario("narrow_channel")
def _narrow_channel() -> FleetConfig:
    """The paper's fleet, path and current; a channel drawn per episode by NarrowChannelSampler."""
    return FleetConfig()


@register_scenario("random_current")
def _random_current() -> FleetConfig:
    """``paper2006``; the current drawn per episode by RandomCurrentSampler."""
    return _paper2006()


register_world_sampler("random_obstacles")(RandomObstaclesSampler())
register_world_sampler("narrow_channel")(NarrowChannelSampler())
register_world_sampler("random_current")(RandomCurrentSampler())


OVERRIDE_KEYS = ("n_vessels", "current", "formation", "path", "obstacles", "max_time", "safe_distance", "config")


def _as_section(value: Any, name: str, aliases: Mapping[str, str]) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise ConfigError(f"override {name}={value!r} must be a mapping with keys {sorted(aliases)}")
    unknown = sorted(set(value) - set(aliases))
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in override {name}; allowed: {sorted(aliases)}")
    return {aliases[k]: v for k, v in value.items()}


def make_config(scenario: str = "paper2006", **overrides: Any) -> FleetConfig:
    """The named scenario's config with keyword overrides (NED, metres, newtons, seconds).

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
    if scenario not in _REGISTRY:
        raise ConfigError(f"unknown scenario {scenario!r}; registered scenarios: {sorted(_REGISTRY)}")
    unknown = sorted(set(overrides) - set(OVERRIDE_KEYS))
    if unknown:
        raise ConfigError(f"unknown override(s) {unknown}; allowed overrides: {list(OVERRIDE_KEYS)}")
    cfg = _REGISTRY[scenario]()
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


def scenario_names() -> list[str]:
    return sorted(_REGISTRY)
