"""Procedural scenarios: world samplers that draw each episode's obstacles or current from the reset seed.

A sampler is a frozen dataclass holding the bounds of its distributions and called as
``sampler(config, rng) -> World`` (a :data:`~usv_formation_env.world.WorldSampler`: the
``world_sampler`` of :func:`~usv_formation_env.scenarios.register_scenario` and of
:class:`~usv_formation_env.config.FleetConfig`). It draws only from ``rng``, the
generator that the environments derive from the episode seed (see
:func:`episode_config`), never from a global generator. ``sampler.sample_config(config,
rng)`` returns the episode's mission as a plain, fixed-world
:class:`~usv_formation_env.config.FleetConfig` (``world_sampler=None``; the world is
``World.from_config`` of it), so every tool that takes a config, such as
:func:`~usv_formation_env.rollout.run_mission` and the acceptance checks, runs a sampled
episode unchanged.

Geometry is placed in the path frame of ``config.path``: ``s`` metres along the
barycenter path from its start, ``l`` metres to starboard of it. Sampled obstacles stay
inside the *obstacle window* ``s_min <= s <= s_max`` with

- ``s_min = spread (|cos a| + |sin a|) + d``: beyond the square of initial positions
  (``config.initial.spread``, seen along the path direction a) plus the safe distance d;
- ``s_max = L - size - d``: short of the final formation (a circle of radius ``size``
  round the goal, L the path length) by the safe distance,

so that neither the start nor the final station keeping involves an obstacle. With the
paper's mission (L = 200 m, spread 45 m, size 40 m, d = 15 m) the window is
60 m <= s <= 145 m. Sampled obstacles are appended to ``config.obstacles``.

Registered scenarios (base config: the paper's fleet, path, current and gains):

- ``random_obstacles``: :class:`RandomObstaclesSampler`;
- ``narrow_channel``: :class:`NarrowChannelSampler`;
- ``random_current``: :class:`RandomCurrentSampler` over the ``paper2006`` funnel.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .config import (
    ConfigError,
    FleetConfig,
    Obstacle,
    PointObstacle,
    PolygonObstacle,
    PolylineObstacle,
    SegmentObstacle,
    world_sampler_type,
)
from .world import World, WorldSampler, episode_world_rng

__all__ = [
    "NarrowChannelSampler",
    "RandomCurrentSampler",
    "RandomObstaclesSampler",
    "WorldSampler",
    "episode_config",
    "episode_world_rng",
    "obstacle_window",
]


def episode_config(sampler: Any, config: FleetConfig, seed: int) -> FleetConfig:
    """The mission of episode ``seed`` of a procedural scenario, as the env draws it.

    ``sampler`` is one of this module's samplers (anything with ``sample_config``), as a
    rule ``config.world_sampler``; None gives ``config`` itself (a fixed world). The
    result has a fixed world (``world_sampler=None``):
    ``run_mission(episode_config(config.world_sampler, config, s), seed=s)`` is then the
    episode ``env.reset(seed=s)`` of an env built from ``config`` starts (up to the env's
    float32 action encoding).
    """
    if sampler is None:
        return config
    if not callable(getattr(sampler, "sample_config", None)):
        raise TypeError(
            f"sampler={sampler!r} has no sample_config(config, rng): only samplers that draw a config "
            "(those of usv_formation_env.procedural) give an episode's mission as a FleetConfig"
        )
    return sampler.sample_config(config, episode_world_rng(seed))


class _ConfigSampler:
    """Base of this module's samplers: ``sample_config`` draws the episode's mission, calling gives its world."""

    def sample_config(self, config: FleetConfig, rng: np.random.Generator) -> FleetConfig:
        raise NotImplementedError

    def __call__(self, config: FleetConfig, rng: np.random.Generator) -> World:
        return World.from_config(self.sample_config(config, rng))


class _ObstacleSampler(_ConfigSampler):
    """A sampler of obstacles appended to the config's own."""

    def sample_obstacles(self, config: FleetConfig, rng: np.random.Generator) -> tuple[Obstacle, ...]:
        raise NotImplementedError

    def sample_config(self, config: FleetConfig, rng: np.random.Generator) -> FleetConfig:
        """The episode's mission: ``config`` with the sampled obstacles appended, in a fixed world."""
        return dataclasses.replace(config, obstacles=config.obstacles + self.sample_obstacles(config, rng), world_sampler=None)


def _range(owner: str, name: str, value: Any, low: float = -math.inf, positive: bool = False) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{name}={value!r} is invalid: expected a pair (low, high)") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or lo < low or (positive and lo <= 0.0):
        bound = "> 0" if positive else f">= {low}"
        raise ConfigError(f"{owner}.{name}={value!r} is invalid: need finite low <= high, low {bound}")
    return lo, hi


def _int_range(owner: str, name: str, value: Any, low: int) -> tuple[int, int]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}.{name}={value!r} is invalid: expected a pair of integers (low, high)") from None
    for v in (lo, hi):
        if isinstance(v, bool) or not isinstance(v, int | np.integer):
            raise ConfigError(f"{owner}.{name}={value!r} is invalid: expected a pair of integers (low, high)")
    if lo > hi or lo < low:
        raise ConfigError(f"{owner}.{name}={value!r} is invalid: need low <= high and low >= {low}")
    return int(lo), int(hi)


@dataclass(frozen=True)
class PathFrame:
    """The barycenter path's frame: origin at its start, unit vectors along it and to starboard (NED)."""

    start: np.ndarray
    along: np.ndarray
    starboard: np.ndarray
    length: float

    @classmethod
    def of(cls, config: FleetConfig) -> PathFrame:
        start = np.asarray(config.path.start, dtype=float)
        delta = np.asarray(config.path.goal, dtype=float) - start
        length = float(np.hypot(*delta))
        if length == 0.0:
            raise ConfigError("procedural scenarios need a path whose goal differs from its start (config.path)")
        along = delta / length
        return cls(start=start, along=along, starboard=np.array([-along[1], along[0]]), length=length)

    def to_ned(self, sl: np.ndarray) -> np.ndarray:
        """Path-frame points [s, l] (..., 2) as NED points (north, east), m."""
        sl = np.asarray(sl, dtype=float)
        return self.start + sl[..., :1] * self.along + sl[..., 1:] * self.starboard

    def to_path(self, ne: np.ndarray) -> np.ndarray:
        """NED points (..., 2) as path-frame points [s, l], m."""
        rel = np.asarray(ne, dtype=float) - self.start
        return np.stack([rel @ self.along, rel @ self.starboard], axis=-1)


def obstacle_window(config: FleetConfig) -> tuple[float, float]:
    """The obstacle window (s_min, s_max) along the path, m (see the module docstring)."""
    frame = PathFrame.of(config)
    d = config.guidance.safe_distance
    s_min = config.initial.spread * (abs(frame.along[0]) + abs(frame.along[1])) + d
    s_max = frame.length - config.formation.size - d
    return s_min, s_max


def _window(config: FleetConfig, owner: str, need: float) -> tuple[float, float]:
    s_min, s_max = obstacle_window(config)
    if s_max - s_min < need:
        raise ConfigError(
            f"{owner}: the path leaves an obstacle window of {max(s_max - s_min, 0.0):.1f} m between the start area and "
            f"the final formation, {need:.1f} m are needed; lengthen config.path or shrink initial.spread / formation.size"
        )
    return s_min, s_max


# ----------------------------------------------------------------------------- random obstacles
def _obstacle_segments(vertices: np.ndarray, closed: bool) -> np.ndarray:
    """Segments (K, 2, 2) of a vertex chain (V, 2); a point is one degenerate segment."""
    if len(vertices) == 1:
        return np.stack([vertices, vertices], axis=1)
    ends = np.roll(vertices, -1, axis=0) if closed else vertices[1:]
    starts = vertices if closed else vertices[:-1]
    return np.stack([starts, ends], axis=1)


def _point_segment_distance(p: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Distance of points p (P, 2) to segments (K, 2, 2), shape (P, K)."""
    a, b = seg[None, :, 0], seg[None, :, 1]
    e = b - a
    length_sq = np.einsum("pki,pki->pk", e, e)
    t = np.einsum("pki,pki->pk", p[:, None] - a, e) / np.where(length_sq > 0.0, length_sq, 1.0)
    closest = a + np.clip(t, 0.0, 1.0)[..., None] * e
    return np.linalg.norm(p[:, None] - closest, axis=-1)


def _segments_intersect(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether any segment of a (Ka, 2, 2) properly crosses one of b (Kb, 2, 2)."""

    def cross(o, p, q):
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])

    a0, a1 = a[:, None, 0], a[:, None, 1]
    b0, b1 = b[None, :, 0], b[None, :, 1]
    d1, d2 = cross(b0, b1, a0), cross(b0, b1, a1)
    d3, d4 = cross(a0, a1, b0), cross(a0, a1, b1)
    return bool(np.any((d1 * d2 < 0.0) & (d3 * d4 < 0.0)))


def obstacle_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Smallest distance between two obstacles given as segment sets (K, 2, 2), m (0 if they cross).

    Containment of one obstacle in a polygon is not detected; the samplers exclude it
    by requiring gaps larger than any polygon.
    """
    if _segments_intersect(a, b):
        return 0.0
    ends_a, ends_b = a.reshape(-1, 2), b.reshape(-1, 2)
    return float(min(_point_segment_distance(ends_a, b).min(), _point_segment_distance(ends_b, a).min()))


@world_sampler_type
@dataclass(frozen=True, kw_only=True)
class RandomObstaclesSampler(_ObstacleSampler):
    """A random field of point, segment and convex-polygon obstacles between start and goal.

    Distributions (all uniform; lengths in m, angles in rad):

    - number of obstacles: integer in ``count`` (default 3..8 inclusive); fewer if the
      rejection sampling below finds no room (``max_attempts`` candidates per episode);
    - kind: point, segment or polygon with equal probability;
    - centre: ``s`` in the obstacle window (60..145 m on the paper's path), ``l`` in
      [-``lateral_extent``, +``lateral_extent``] (default 70 m, beyond the 40 m formation
      radius);
    - segment: length in ``segment_length`` (default 10..30 m), direction at an angle in
      ``segment_angle_deg`` (default -45..45 deg) to the path;
    - polygon: k vertices, k in ``polygon_vertices`` (default 3..6), on a circle of
      radius in ``polygon_radius`` (default 3..10 m) at angles 2 pi (j + u_j) / k plus a
      common rotation, u_j in [-0.3, 0.3] (always convex);
    - a straight *corridor* along the whole path, of width ``corridor_width`` (default
      40 m), centred ``l_c`` to starboard of the path, ``l_c`` in ``corridor_offset``
      (default -20..20 m), holds no obstacle;
    - candidates are rejected if any vertex leaves the obstacle window, if they reach
      into the corridor, or if they come closer than ``min_gap`` (default None: twice the
      safe distance, 30 m) to an obstacle already placed;
    - the current is the config's (the paper's w = [-10, -30] N by default).

    Why these bounds: the corridor is wider than twice the safe distance, so a file of
    vessels along its centre line never activates an avoidance task and the mission is
    always feasible; gaps of at least twice the safe distance mean no vessel is ever
    within the safe distance of two obstacles at once, so obstacles never form a pocket
    in which two avoidance tasks cancel the vessel's motion (the paper's null-velocity
    case); polygons are smaller than the gap, so none can contain another obstacle.
    Segments stay within 45 deg of the path because a wall across the path stops a
    vessel whose slot lies straight behind it (NSB's local minimum: its formation
    velocity is projected away entirely); with directions uniform in [0, pi) one of the
    first 20 seeds ended with a vessel held behind such a wall.
    """

    count: tuple[int, int] = (3, 8)
    lateral_extent: float = 70.0
    segment_length: tuple[float, float] = (10.0, 30.0)
    segment_angle_deg: tuple[float, float] = (-45.0, 45.0)
    polygon_radius: tuple[float, float] = (3.0, 10.0)
    polygon_vertices: tuple[int, int] = (3, 6)
    corridor_width: float = 40.0
    corridor_offset: tuple[float, float] = (-20.0, 20.0)
    min_gap: float | None = None
    max_attempts: int = 400

    def __post_init__(self) -> None:
        owner = type(self).__name__
        object.__setattr__(self, "count", _int_range(owner, "count", self.count, 0))
        object.__setattr__(self, "polygon_vertices", _int_range(owner, "polygon_vertices", self.polygon_vertices, 3))
        object.__setattr__(self, "segment_length", _range(owner, "segment_length", self.segment_length, positive=True))
        object.__setattr__(self, "segment_angle_deg", _range(owner, "segment_angle_deg", self.segment_angle_deg, low=-90.0))
        object.__setattr__(self, "polygon_radius", _range(owner, "polygon_radius", self.polygon_radius, positive=True))
        object.__setattr__(self, "corridor_offset", _range(owner, "corridor_offset", self.corridor_offset))
        for name in ("lateral_extent", "corridor_width"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0.0):
                raise ConfigError(f"{owner}.{name}={value!r} is invalid: must be a finite number >= 0")
        if self.min_gap is not None and not (isinstance(self.min_gap, int | float) and self.min_gap > 0.0):
            raise ConfigError(f"{owner}.min_gap={self.min_gap!r} is invalid: must be None or > 0")
        if isinstance(self.max_attempts, bool) or not isinstance(self.max_attempts, int) or self.max_attempts < 1:
            raise ConfigError(f"{owner}.max_attempts={self.max_attempts!r} is invalid: must be an integer >= 1")

    def gap(self, config: FleetConfig) -> float:
        """The minimum gap between obstacles, m."""
        return 2.0 * config.guidance.safe_distance if self.min_gap is None else float(self.min_gap)

    def _candidate(self, rng: np.random.Generator, s_range: tuple[float, float]) -> tuple[str, np.ndarray]:
        """A candidate obstacle in the path frame: its kind and vertices [s, l] (V, 2)."""
        kind = ("point", "segment", "polygon")[int(rng.integers(3))]
        centre = np.array([rng.uniform(*s_range), rng.uniform(-self.lateral_extent, self.lateral_extent)])
        if kind == "point":
            return kind, centre[None]
        if kind == "segment":
            half = 0.5 * rng.uniform(*self.segment_length)
            angle = np.radians(rng.uniform(*self.segment_angle_deg))
            direction = np.array([np.cos(angle), np.sin(angle)])
            return kind, np.stack([centre - half * direction, centre + half * direction])
        k = int(rng.integers(self.polygon_vertices[0], self.polygon_vertices[1] + 1))
        radius = rng.uniform(*self.polygon_radius)
        angles = rng.uniform(0.0, 2.0 * np.pi) + 2.0 * np.pi * (np.arange(k) + rng.uniform(-0.3, 0.3, size=k)) / k
        return kind, centre + radius * np.stack([np.cos(angles), np.sin(angles)], axis=-1)

    def sample_obstacles(self, config: FleetConfig, rng: np.random.Generator) -> tuple[Obstacle, ...]:
        """The episode's sampled obstacles (without the config's own)."""
        owner = type(self).__name__
        s_min, s_max = _window(config, owner, need=1.0)
        frame = PathFrame.of(config)
        gap = self.gap(config)
        target = int(rng.integers(self.count[0], self.count[1] + 1))
        corridor_centre = rng.uniform(*self.corridor_offset)
        half_corridor = 0.5 * self.corridor_width
        placed: list[tuple[str, np.ndarray, np.ndarray]] = []  # kind, path-frame vertices, segments
        for _ in range(self.max_attempts):
            if len(placed) >= target:
                break
            kind, verts = self._candidate(rng, (s_min, s_max))
            if verts[:, 0].min() < s_min or verts[:, 0].max() > s_max:
                continue
            if verts[:, 1].max() > corridor_centre - half_corridor and verts[:, 1].min() < corridor_centre + half_corridor:
                continue
            segs = _obstacle_segments(verts, closed=kind == "polygon")
            if any(obstacle_distance(segs, other) < gap for _, _, other in placed):
                continue
            placed.append((kind, verts, segs))
        out: list[Obstacle] = []
        for kind, verts, _ in placed:
            ne = frame.to_ned(verts)
            if kind == "point":
                out.append(PointObstacle(position=tuple(ne[0])))
            elif kind == "segment":
                out.append(SegmentObstacle(start=tuple(ne[0]), end=tuple(ne[1])))
            else:
                out.append(PolygonObstacle(vertices_ne=tuple(tuple(v) for v in ne)))
        return tuple(out)


# ----------------------------------------------------------------------------- narrow channel
@world_sampler_type
@dataclass(frozen=True, kw_only=True)
class NarrowChannelSampler(_ObstacleSampler):
    """Two long walls forming a channel narrower than the formation, entered through a funnel.

    Each wall is a polyline of two segments: a flared entrance, like the walls of
    ``paper2006``, from ``entrance_half_width`` to port (starboard) of the channel axis
    down to the channel's edge over ``entrance_length`` along the axis, then a straight
    wall parallel to the axis. The flare reaches beyond the formation, so the fleet
    cannot pass outside the walls: it must squeeze into the channel and re-form after it.

    Distributions (all uniform; m and degrees):

    - width between the straight walls: ``width`` (default 50..70 m; the paper's circle
      is 80 m across);
    - length of the straight part: ``length`` (default 25..35 m); with the flare each
      wall is 85..95 m long;
    - tilt of the channel axis against the path: ``angle_deg`` (default -3..3 deg);
    - lateral offset of the channel's centre from the path: ``offset`` (default -5..5 m);
    - position of the centre along the path: uniform over the positions that keep every
      vertex inside the obstacle window (60..145 m on the paper's path);
    - fixed: ``entrance_half_width`` 75 m (as the paper2006 funnel) and
      ``entrance_length`` 40 m (a flare at about 48 deg to the axis); the current is the
      config's (w = [-10, -30] N by default).

    Why these bounds: the lane that the safe distance d leaves between the straight
    walls, width - 2d, is 20..40 m, so vessels pass two abreast or in file without any
    vessel being within d of both walls; as the width approaches 2d the lane closes and
    NSB's two opposing wall tasks leave every vessel in the channel only along-wall
    velocity, which a vessel ahead then cancels too (the paper's null velocity). NSB's
    unbounded formation task drives the vessels that lag in the channel at 20-35 m/s,
    and its distance-activated wall tasks then come too late on some seeds: with widths
    45..65 m, 7 of 30 seeds collide, with the default 50..70 m, 2 of seeds 0-19 and 4
    of seeds 1000-1099 (the README's scenario table). The flare is gentler than the
    paper's (48 rather than 61 deg over 25 m, which gave 5 of 20 seeds with collisions
    at widths 50..70 m), and the tilt small, for the same reason. Sampling checks width > 2 d, width < 2 size,
    entrance_half_width > size + d and that the largest channel fits in the obstacle
    window for the actual config (a :class:`~usv_formation_env.config.ConfigError`
    otherwise, raised at the first reset whatever the seed).
    """

    width: tuple[float, float] = (50.0, 70.0)
    length: tuple[float, float] = (25.0, 35.0)
    angle_deg: tuple[float, float] = (-3.0, 3.0)
    offset: tuple[float, float] = (-5.0, 5.0)
    entrance_half_width: float = 75.0
    entrance_length: float = 40.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        object.__setattr__(self, "width", _range(owner, "width", self.width, positive=True))
        object.__setattr__(self, "length", _range(owner, "length", self.length, positive=True))
        object.__setattr__(self, "angle_deg", _range(owner, "angle_deg", self.angle_deg, low=-45.0))
        if self.angle_deg[1] > 45.0:
            raise ConfigError(f"{owner}.angle_deg={self.angle_deg!r} is invalid: the tilt must lie within +-45 deg")
        object.__setattr__(self, "offset", _range(owner, "offset", self.offset))
        for name in ("entrance_half_width", "entrance_length"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{owner}.{name}={value!r} is invalid: must be a finite number > 0")
        if self.entrance_half_width <= 0.5 * self.width[1]:
            raise ConfigError(
                f"{owner}.entrance_half_width={self.entrance_half_width} must exceed half the widest channel ({0.5 * self.width[1]} m)"
            )

    def _walls(self, width: float, length: float, angle_deg: float) -> list[np.ndarray]:
        """Both walls' vertices in the path frame, relative to the channel's centre, (3, 2) each."""
        half = 0.5 * (self.entrance_length + length)
        x = np.array([-half, -half + self.entrance_length, half])
        y = np.array([self.entrance_half_width, 0.5 * width, 0.5 * width])
        angle = np.radians(angle_deg)
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        return [np.stack([x, side * y], axis=-1) @ rotation.T for side in (1.0, -1.0)]

    @staticmethod
    def _span(walls: list[np.ndarray]) -> tuple[float, float]:
        return min(float(w[:, 0].min()) for w in walls), max(float(w[:, 0].max()) for w in walls)

    def _check(self, config: FleetConfig) -> None:
        owner = type(self).__name__
        d, size = config.guidance.safe_distance, config.formation.size
        if self.width[0] <= 2.0 * d:
            raise ConfigError(
                f"{owner}.width={self.width} is too narrow for safe_distance={d} m: the narrowest channel must be "
                f"wider than 2 * safe_distance = {2.0 * d} m, or every vessel in it has two opposing wall tasks"
            )
        if self.width[1] >= 2.0 * size:
            raise ConfigError(f"{owner}.width={self.width} must stay below the formation's width 2 * size = {2.0 * size} m")
        if self.entrance_half_width <= size + d:
            raise ConfigError(
                f"{owner}.entrance_half_width={self.entrance_half_width} must exceed formation size + safe_distance = "
                f"{size + d} m, or vessels pass outside the walls"
            )
        # The span along the path grows with the width, the length and |tilt|: check the largest.
        tilt = max(abs(self.angle_deg[0]), abs(self.angle_deg[1]))
        lo, hi = self._span(self._walls(self.width[1], self.length[1], tilt))
        _window(config, owner, need=hi - lo)

    def sample_obstacles(self, config: FleetConfig, rng: np.random.Generator) -> tuple[Obstacle, ...]:
        """The two walls of the episode."""
        self._check(config)
        width = rng.uniform(*self.width)
        length = rng.uniform(*self.length)
        angle_deg = rng.uniform(*self.angle_deg)
        offset = rng.uniform(*self.offset)
        walls_sl = self._walls(width, length, angle_deg)
        s_lo, s_hi = self._span(walls_sl)
        s_min, s_max = _window(config, type(self).__name__, need=s_hi - s_lo)
        centre = np.array([rng.uniform(s_min - s_lo, s_max - s_hi), offset])
        frame = PathFrame.of(config)
        return tuple(PolylineObstacle(vertices_ne=tuple(tuple(v) for v in frame.to_ned(centre + wall))) for wall in walls_sl)


# ----------------------------------------------------------------------------- random current
@world_sampler_type
@dataclass(frozen=True, kw_only=True)
class RandomCurrentSampler(_ConfigSampler):
    """The config's world (``paper2006``: its funnel) under a random constant current.

    Distributions (uniform): the direction of w, measured from north, in [-pi, pi); its
    magnitude in ``magnitude`` (default 10..40 N, the paper's |w| = 31.6 N inside).

    Why these bounds: a vessel holds station against w with |w| of surge thrust and
    drifts at |w| / N_11 (20 m/s at 40 N) when unopposed, so 40 N is a strong current
    for the model ship, still rejected by the maneuvering controller (NSB also passes
    every acceptance check up to 60 N on the seeds we tried). Weak currents leave the
    yaw loop nothing to hold the heading against: with |w| in 0.5..10 N, 7 of 10 seeds
    end with vessels still turning at station (the case study's no-spin check), and the
    heading and the downstream offset |w| / (k_p1 lambda_b) lose their meaning as w
    vanishes. The paper's funnel stays in place.
    """

    magnitude: tuple[float, float] = (10.0, 40.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "magnitude", _range(type(self).__name__, "magnitude", self.magnitude, low=0.0))

    def sample_current(self, rng: np.random.Generator) -> tuple[float, float]:
        """The episode's current w (north, east), N."""
        direction = rng.uniform(-np.pi, np.pi)
        magnitude = rng.uniform(*self.magnitude)
        return (float(magnitude * np.cos(direction)), float(magnitude * np.sin(direction)))

    def sample_config(self, config: FleetConfig, rng: np.random.Generator) -> FleetConfig:
        """The episode's mission: ``config`` with the sampled current, in a fixed world."""
        return dataclasses.replace(config, current=self.sample_current(rng), world_sampler=None)
