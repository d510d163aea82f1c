"""Typed, frozen configuration of a fleet mission.

Every physical quantity is in SI units in the NED frame (north, east) unless its
docstring says otherwise. Every dataclass is frozen and keyword-only and validates
itself in ``__post_init__``: a bad value raises :class:`ConfigError` naming the field,
the value and what is allowed. Variants are made with :func:`dataclasses.replace`;
:func:`config_from_dict` builds a config from plain data and rejects unknown keys.

Where the paper (Arrichiello, Chiaverini, Fossen, IROS 2006) gives a value it is the
default and the docstring cites it; where the paper is silent the default is ours
and the docstring says so.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

__all__ = [
    "MAX_GUIDANCE_STEPS",
    "MAX_LENGTH",
    "MAX_SUBSTEPS",
    "ConfigError",
    "ControllerConfig",
    "EnvConfig",
    "FaultConfig",
    "FleetConfig",
    "FormationConfig",
    "GuidanceConfig",
    "InitialConfig",
    "Obstacle",
    "PathConfig",
    "PointObstacle",
    "PolygonObstacle",
    "PolylineObstacle",
    "RewardConfig",
    "SegmentObstacle",
    "SimulationConfig",
    "VesselConfig",
    "apply_overrides",
    "config_from_dict",
    "config_to_dict",
    "json_safe",
    "obstacle_from_dict",
    "paper_controller",
    "sampled_loop_radii",
    "world_sampler_type",
]


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the field and what is allowed."""


Vec2 = tuple[float, float]
Mat3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def _fail(owner: str, name: str, value: Any, allowed: str) -> None:
    raise ConfigError(f"{owner}.{name}={value!r} is invalid: {allowed}")


def _finite(owner: str, name: str, value: Any) -> float:
    if isinstance(value, bool | str | bytes):  # float() would take True and "1.5", and the field would keep them
        _fail(owner, name, value, "expected a real number")
    try:
        x = float(value)
    except (TypeError, ValueError):
        _fail(owner, name, value, "expected a real number")
    if not math.isfinite(x):
        _fail(owner, name, value, "expected a finite number")
    return x


def _positive(owner: str, name: str, value: Any) -> None:
    if _finite(owner, name, value) <= 0.0:
        _fail(owner, name, value, "must be > 0")


def _non_negative(owner: str, name: str, value: Any) -> None:
    if _finite(owner, name, value) < 0.0:
        _fail(owner, name, value, "must be >= 0")


MAX_LENGTH = 1.0e6
"""Bound on every position coordinate and length of a config, m (1000 km).

The NED frame is a local flat-Earth frame (Fossen 2011, sec. 2.1): a mission of a
fleet of surface vessels spans kilometres, and beyond this bound it is no longer one.
It also keeps squared distances and their sums far from float64 overflow."""


def _length(owner: str, name: str, value: Any, positive: bool) -> None:
    """A length in m: finite, > 0 (``positive``) or >= 0, at most :data:`MAX_LENGTH`."""
    (_positive if positive else _non_negative)(owner, name, value)
    if float(value) > MAX_LENGTH:
        _fail(owner, name, value, f"must be at most {MAX_LENGTH:g} m (MAX_LENGTH)")


def _choice(owner: str, name: str, value: Any, allowed: Sequence[str]) -> None:
    if value not in allowed:
        _fail(owner, name, value, f"must be one of {list(allowed)}")


def _vec2(owner: str, name: str, value: Any, bound: float) -> Vec2:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(owner, name, value, "expected a pair of real numbers (north, east)")
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        _fail(owner, name, value, "expected a pair of finite numbers (north, east)")
    if np.any(np.abs(arr) > bound):
        _fail(owner, name, value, f"each component must be at most {bound:g} in magnitude")
    return (float(arr[0]), float(arr[1]))


def _set_vec2(obj: Any, name: str, bound: float = MAX_LENGTH) -> None:
    """Validate ``obj.name`` as a pair; a position (m) unless ``bound`` says otherwise."""
    object.__setattr__(obj, name, _vec2(type(obj).__name__, name, getattr(obj, name), bound))


def _mat3(owner: str, name: str, value: Any) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(owner, name, value, "expected a 3x3 matrix of real numbers")
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        _fail(owner, name, value, "expected a 3x3 matrix of finite numbers")
    return arr


@dataclass(frozen=True, kw_only=True)
class VesselConfig:
    """Rigid-body parameters of one vessel (paper eq. 8, Section IV values).

    Attributes:
        mass_matrix: M incl. added mass, [[m11,0,0],[0,m22,m23],[0,m32,m33]] in
            kg, kg m and kg m^2. Default: the paper's CyberShip II values.
        damping_matrix: N, linear damping, same layout, in kg/s, kg m/s, kg m^2/s.
            Default: the paper's values.
        hull_radius: radius of the disc that contains the hull, m. Two vessels touch
            when their centres are closer than twice this, a vessel touches an
            obstacle when closer than this. Not in the paper: CyberShip II is 1.255 m
            long, so 1.0 m covers the hull with margin.
    """

    mass_matrix: Mat3 = ((25.8, 0.0, 0.0), (0.0, 33.8, 1.01), (0.0, 1.01, 2.76))
    damping_matrix: Mat3 = ((2.0, 0.0, 0.0), (0.0, 7.0, 0.1), (0.0, 0.1, 0.5))
    hull_radius: float = 1.0

    def __post_init__(self) -> None:
        owner = "VesselConfig"
        m = _mat3(owner, "mass_matrix", self.mass_matrix)
        d = _mat3(owner, "damping_matrix", self.damping_matrix)
        structure = np.array([[1, 0, 0], [0, 1, 1], [0, 1, 1]], dtype=bool)
        for name, mat in (("mass_matrix", m), ("damping_matrix", d)):
            if np.any(mat[~structure] != 0.0):
                _fail(owner, name, self.__dict__[name], "surge must be decoupled: entries (0,1),(0,2),(1,0),(2,0) must be 0")
        if not np.allclose(m, m.T) or np.any(np.linalg.eigvalsh(m) <= 0.0):
            _fail(owner, "mass_matrix", self.mass_matrix, "must be symmetric positive definite (non-positive mass or inertia?)")
        if np.any(np.linalg.eigvalsh(0.5 * (d + d.T)) <= 0.0):
            _fail(owner, "damping_matrix", self.damping_matrix, "its symmetric part must be positive definite")
        object.__setattr__(self, "mass_matrix", tuple(tuple(float(x) for x in row) for row in m))
        object.__setattr__(self, "damping_matrix", tuple(tuple(float(x) for x in row) for row in d))
        _length(owner, "hull_radius", self.hull_radius, positive=True)


@dataclass(frozen=True, kw_only=True)
class ControllerConfig:
    """Speed/course maneuvering controller (paper Section II-B).

    The paper's law: U_d = U_NSB (1 + cos(chi_NSB - chi)) / 2,
    tau1 = k_p1 (U_d - U) + k_i1 int(U_d - U), tau3 = k_p3 e + k_i3 int(e) - k_d3 chi_dot
    with e = chi_NSB - chi. The paper prints the yaw gains as k_p2, k_i2, k_d2; they are
    the gains of the loop its law calls k_p3, k_i3, k_d3.

    Defaults differ from the paper in the yaw loop (k_p3, k_d3) and in the course lead,
    the smallest change found that holds station in the paper's current without
    spinning: with the paper's yaw gains the vessels spin round their set-points and
    collide, and a linearisation of station keeping shows that with heading-only
    steering it is unstable for the paper's gains and at best lightly damped (damping
    ratio below 0.1) for any yaw gains, while the course lead brings it to 0.4 (the
    README's controller study, made by
    ``python scripts/controller_study.py``). ``paper_controller()`` returns the paper's
    literal gains; the ``paper2006_literal`` scenario uses them.

    Attributes:
        k_p1: surge proportional gain, N s/m (paper: 40).
        k_i1: surge integral gain, N/m (paper: 0).
        k_p3: yaw proportional gain, N m/rad (paper: 10; default 25).
        k_i3: yaw integral gain, N m/(rad s) (paper: 0.1).
        k_d3: yaw derivative gain, N m s/rad (paper: 0.5; default 8). It acts on the
            measured yaw rate r, a clean stand-in for chi_dot.
        course_lead_gain: k_v, dimensionless. The course command is the direction of
            v_NSB + k_v (v_NSB - p_dot) instead of v_NSB (p_dot: velocity over ground),
            which damps the sideways drift that an underactuated hull cannot resist
            directly; the speed command U_NSB is unchanged. 0 = the paper's law
            (default 3).
        course_lead_speed: m/s. For commands slower than this the lead gain is
            k_v |v_NSB| / course_lead_speed, so that near a set-point without current,
            where v_NSB vanishes, the drift cannot swing the course command round.
        surge_speed: "signed" feeds back sign(u) U; "unsigned" feeds back U >= 0 as
            printed, which is positive feedback for a vessel pushed astern (it diverges
            in a current) and is kept only to show that.
        course_speed_threshold: the course chi = psi + beta is ill-defined at low speed;
            the sideslip beta is weighted by clip(u / threshold - 1, 0, 1), so the yaw
            loop steers the heading below this surge speed (m/s) and the full course
            above twice it. Ours.
        command_speed_threshold: below this commanded speed (m/s) chi_NSB is
            ill-defined and the last course command is held. Ours.
        surge_integral_limit: bound on |int(U_d - U)|, m. Ours.
        yaw_integral_limit: bound on |int(e)|, rad s. Ours.
        max_surge_force: actuator limit |tau1| <= this, N; None = unlimited (paper).
        max_yaw_moment: actuator limit |tau3| <= this, N m; None = unlimited (paper).
    """

    k_p1: float = 40.0
    k_i1: float = 0.0
    k_p3: float = 25.0
    k_i3: float = 0.1
    k_d3: float = 8.0
    course_lead_gain: float = 3.0
    course_lead_speed: float = 0.5
    surge_speed: Literal["signed", "unsigned"] = "signed"
    course_speed_threshold: float = 0.3
    command_speed_threshold: float = 0.05
    surge_integral_limit: float = 10.0
    yaw_integral_limit: float = 10.0
    max_surge_force: float | None = None
    max_yaw_moment: float | None = None

    def __post_init__(self) -> None:
        owner = "ControllerConfig"
        for name in ("k_p1", "k_p3"):
            _positive(owner, name, getattr(self, name))
        for name in ("k_i1", "k_i3", "k_d3", "course_speed_threshold", "command_speed_threshold", "course_lead_gain"):
            _non_negative(owner, name, getattr(self, name))
        for name in ("surge_integral_limit", "yaw_integral_limit", "course_lead_speed"):
            _positive(owner, name, getattr(self, name))
        _choice(owner, "surge_speed", self.surge_speed, ("signed", "unsigned"))
        for name in ("max_surge_force", "max_yaw_moment"):
            if getattr(self, name) is not None:
                _positive(owner, name, getattr(self, name))


def paper_controller() -> ControllerConfig:
    """The maneuvering controller with the paper's literal gains and no course lead."""
    return ControllerConfig(k_p3=10.0, k_d3=0.5, course_lead_gain=0.0)


@dataclass(frozen=True, kw_only=True)
class GuidanceConfig:
    """Null-Space-based Behavioral guidance (paper Sections II-A and III).

    Attributes:
        safe_distance: d of the obstacle task, m; the task is active only closer than
            this (paper: 15 m, for environmental obstacles and other vessels alike).
        lambda_b: barycenter gain Lambda_b = lambda_b I, 1/s (paper: identity).
        lambda_f: formation gain Lambda_f = lambda_f I, 1/s (paper: identity).
        lambda_o: obstacle gain, 1/s. Not in the paper: 1 matches the other gains.
        projection: "sequential" composes by the paper's eq. (6),
            v = v_o + N_o (v_b + N_b v_f); "augmented" projects each task into the null
            space of all tasks above it (strict priority).
        priority_rule: how an environmental obstacle and another vessel are ordered.
            "discounted" (default) sorts by effective distance, a vessel's distance
            multiplied by ``vessel_priority_factor``: vessels get priority up to 1/0.3
            times farther than walls, the paper's stated rationale. "literal" reads the
            paper's sentence as printed: the vessel tasks come first when the closest
            vessel is farther than 0.3 times the closest environmental obstacle.
        vessel_priority_factor: the paper's 0.3.
        max_obstacle_tasks: at most this many active avoidance tasks per vessel, closest
            (by the priority rule) first; lower ones are dropped and counted in the
            guidance diagnostics. Two non-parallel tasks already use both degrees of
            freedom of a vessel. Ours.
        activation: "distance" activates a task whenever the vessel is closer than
            ``safe_distance`` (paper). "set_based" activates it only while, in addition,
            the lower-priority velocity points towards the obstacle.
        reassign_period: seconds between re-runs of the slot assignment after the
            initial one; 0 disables re-runs. Ours.
        reassign_hysteresis: a re-run replaces the assignment only if it lowers the
            summed squared slot distance by more than this fraction. Ours.
        rotation_samples: headings tried per symmetry sector by the slot assignment
            of a circle (refined in closed form afterwards). Ours.
        max_speed: limit on the speed of each vessel's composed command, m/s; None
            (default, the paper's) leaves the guidance unbounded. With a limit the
            tasks give way in reverse priority: the obstacle tasks' component is kept
            whole where it fits, then the barycenter's (projected into the obstacle
            null space), and the formation's is scaled into what is left
            (:mod:`usv_formation_env.guidance.saturation`). Ours.
    """

    safe_distance: float = 15.0
    lambda_b: float = 1.0
    lambda_f: float = 1.0
    lambda_o: float = 1.0
    projection: Literal["sequential", "augmented"] = "sequential"
    priority_rule: Literal["discounted", "literal"] = "discounted"
    vessel_priority_factor: float = 0.3
    max_obstacle_tasks: int = 4
    activation: Literal["distance", "set_based"] = "distance"
    reassign_period: float = 2.0
    reassign_hysteresis: float = 0.25
    rotation_samples: int = 12
    max_speed: float | None = None

    def __post_init__(self) -> None:
        owner = "GuidanceConfig"
        if self.max_speed is not None:
            _positive(owner, "max_speed", self.max_speed)
            object.__setattr__(self, "max_speed", float(self.max_speed))
        _length(owner, "safe_distance", self.safe_distance, positive=True)
        for name in ("lambda_b", "lambda_f", "lambda_o", "vessel_priority_factor"):
            _positive(owner, name, getattr(self, name))
        _non_negative(owner, "reassign_period", self.reassign_period)
        hyst = _finite(owner, "reassign_hysteresis", self.reassign_hysteresis)
        if not 0.0 <= hyst < 1.0:
            _fail(owner, "reassign_hysteresis", self.reassign_hysteresis, "must be in [0, 1)")
        _choice(owner, "projection", self.projection, ("sequential", "augmented"))
        _choice(owner, "priority_rule", self.priority_rule, ("discounted", "literal"))
        _choice(owner, "activation", self.activation, ("distance", "set_based"))
        for name in ("max_obstacle_tasks", "rotation_samples"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                _fail(owner, name, value, "must be an integer >= 1")


FORMATION_SHAPES = ("circle", "line", "wedge")


@dataclass(frozen=True, kw_only=True)
class FormationConfig:
    """Rigid formation task (paper Section III-B).

    Attributes:
        shape: "circle" (paper), "line" (line abreast, perpendicular to the path) or
            "wedge" (a V opening backwards along the path).
        size: half-width of the formation, m: the circle's radius (paper: 40 m), the
            line's half-length, the wedge's half-span.
    """

    shape: Literal["circle", "line", "wedge"] = "circle"
    size: float = 40.0

    def __post_init__(self) -> None:
        _choice("FormationConfig", "shape", self.shape, FORMATION_SHAPES)
        _length("FormationConfig", "size", self.size, positive=True)


@dataclass(frozen=True, kw_only=True)
class PathConfig:
    """Barycenter path: a straight segment timed by a fifth-order law (paper Sec. IV).

    s(t) = L (10 tau^3 - 15 tau^4 + 6 tau^5), tau = t / duration, held at the goal.

    Attributes:
        start: barycenter start (north, east), m (paper: [0, 0]).
        goal: barycenter goal (north, east), m (paper: [200, 0]).
        duration: time of the transfer, s (paper: 80 s).
    """

    start: Vec2 = (0.0, 0.0)
    goal: Vec2 = (200.0, 0.0)
    duration: float = 80.0

    def __post_init__(self) -> None:
        _set_vec2(self, "start")
        _set_vec2(self, "goal")
        _positive("PathConfig", "duration", self.duration)


@dataclass(frozen=True, kw_only=True)
class PointObstacle:
    """A point obstacle at ``position`` (north, east), m."""

    position: Vec2

    def __post_init__(self) -> None:
        _set_vec2(self, "position")

    def vertices(self) -> np.ndarray:
        return np.array([self.position], dtype=float)


@dataclass(frozen=True, kw_only=True)
class SegmentObstacle:
    """A straight line obstacle from ``start`` to ``end`` (north, east), m."""

    start: Vec2
    end: Vec2

    def __post_init__(self) -> None:
        _set_vec2(self, "start")
        _set_vec2(self, "end")
        if self.start == self.end:
            _fail("SegmentObstacle", "end", self.end, "must differ from start (use a point obstacle)")

    def vertices(self) -> np.ndarray:
        return np.array([self.start, self.end], dtype=float)


def _set_vertices(obj: Any, minimum: int) -> tuple[Vec2, ...]:
    """Validate and normalise ``obj.vertices_ne`` to a tuple of (north, east) float pairs."""
    owner = type(obj).__name__
    try:
        raw = list(obj.vertices_ne)
    except TypeError:
        _fail(owner, "vertices_ne", obj.vertices_ne, "expected a sequence of (north, east) pairs")
    verts = tuple(_vec2(owner, f"vertices_ne[{k}]", v, MAX_LENGTH) for k, v in enumerate(raw))
    if len(verts) < minimum:
        _fail(owner, "vertices_ne", obj.vertices_ne, f"needs at least {minimum} vertices")
    object.__setattr__(obj, "vertices_ne", verts)
    return verts


@dataclass(frozen=True, kw_only=True)
class PolylineObstacle:
    """An open chain of segments through ``vertices`` [(north, east), ...], m."""

    vertices_ne: tuple[Vec2, ...]

    def __post_init__(self) -> None:
        _set_vertices(self, minimum=2)

    def vertices(self) -> np.ndarray:
        return np.array(self.vertices_ne, dtype=float)


@dataclass(frozen=True, kw_only=True)
class PolygonObstacle:
    """A convex polygon through ``vertices`` [(north, east), ...], m (closed implicitly)."""

    vertices_ne: tuple[Vec2, ...]

    def __post_init__(self) -> None:
        arr = np.array(_set_vertices(self, minimum=3))
        edges = np.roll(arr, -1, axis=0) - arr
        nxt = np.roll(edges, -1, axis=0)
        cross = edges[:, 0] * nxt[:, 1] - edges[:, 1] * nxt[:, 0]
        if not (np.all(cross > 0) or np.all(cross < 0)):
            _fail("PolygonObstacle", "vertices_ne", self.vertices_ne, "must be a strictly convex polygon (vertices in order)")

    def vertices(self) -> np.ndarray:
        return np.array(self.vertices_ne, dtype=float)


Obstacle = PointObstacle | SegmentObstacle | PolylineObstacle | PolygonObstacle
OBSTACLE_TYPES: dict[str, type] = {
    "point": PointObstacle,
    "segment": SegmentObstacle,
    "polyline": PolylineObstacle,
    "polygon": PolygonObstacle,
}


MAX_SUBSTEPS = 10_000
"""At most this many physics steps per control step and control steps per guidance step (``SimulationConfig``)."""
MAX_GUIDANCE_STEPS = 100_000_000
"""At most this many guidance steps per mission (``SimulationConfig.duration / guidance_dt``: 116 days at 0.1 s)."""


@dataclass(frozen=True, kw_only=True)
class SimulationConfig:
    """Time steps and mission length.

    The three rates are nested: the guidance (decision) step is a whole number of
    maneuvering-control steps, each a whole number of physics steps, at most
    :data:`MAX_SUBSTEPS` of them, and a mission is at most :data:`MAX_GUIDANCE_STEPS`
    guidance steps (beyond, a step or a mission would not end in a run's lifetime). With
    the vessel and the gains, the steps must also keep the sampled loops stable
    (:class:`FleetConfig`).

    Attributes:
        dt: physics step of the fixed-step RK4 integrator, s. 0.01 s passes the
            step-halving study in the README; 0.1 s diverges.
        control_dt: step of the maneuvering controller (zero-order hold), s.
        guidance_dt: step of the guidance / policy decision (zero-order hold), s.
        duration: mission length, s. Ours: the transfer lasts 80 s, the remaining
            time shows the re-formed formation holding station.
        backend: how the control and physics steps inside a guidance step run:
            "numpy" (broadcast over the batch), "numba" (the same elementwise functions
            compiled, about 30x faster for one episode; needs numba) or "auto" (numba if
            it is installed, else numpy). Both agree to round-off at every step; over a
            whole mission the round-off differences can grow where the task switching
            makes the trajectory sensitive.
    """

    dt: float = 0.01
    control_dt: float = 0.01
    guidance_dt: float = 0.1
    duration: float = 150.0
    backend: Literal["auto", "numpy", "numba"] = "auto"

    def __post_init__(self) -> None:
        owner = "SimulationConfig"
        for name in ("dt", "control_dt", "guidance_dt", "duration"):
            _positive(owner, name, getattr(self, name))
        _choice(owner, "backend", self.backend, ("auto", "numpy", "numba"))
        for outer, inner in (("control_dt", "dt"), ("guidance_dt", "control_dt")):
            ratio = getattr(self, outer) / getattr(self, inner)
            if ratio > MAX_SUBSTEPS + 0.5:
                _fail(
                    owner,
                    inner,
                    getattr(self, inner),
                    f"must be at least {outer} / {MAX_SUBSTEPS} (at most {MAX_SUBSTEPS} steps per {outer})",
                )
            if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
                _fail(owner, outer, getattr(self, outer), f"must be a whole multiple (>= 1) of {inner}={getattr(self, inner)}")
        if not self.duration / self.guidance_dt <= MAX_GUIDANCE_STEPS or self.guidance_steps < 1:  # ratio first: it may be inf
            _fail(
                owner,
                "duration",
                self.duration,
                f"must last 1 to {MAX_GUIDANCE_STEPS} guidance steps of guidance_dt={self.guidance_dt}",
            )

    @property
    def physics_steps_per_control(self) -> int:
        return int(round(self.control_dt / self.dt))

    @property
    def control_steps_per_guidance(self) -> int:
        return int(round(self.guidance_dt / self.control_dt))

    @property
    def guidance_steps(self) -> int:
        """Number of guidance steps in a mission (the duration rounded up)."""
        return int(math.ceil(self.duration / self.guidance_dt - 1e-9))


@dataclass(frozen=True, kw_only=True)
class InitialConfig:
    """How the random initial configuration is drawn (the paper says only "random").

    Positions are uniform in a square of half-width ``spread`` centred on the path
    start, redrawn until every pair is at least ``min_separation`` apart; headings are
    uniform in [-pi, pi); the vessels start at rest.

    Attributes:
        spread: half-width of the square, m.
        min_separation: minimum initial distance between two vessels, m.
    """

    spread: float = 45.0
    min_separation: float = 10.0

    def __post_init__(self) -> None:
        _length("InitialConfig", "spread", self.spread, positive=True)
        _length("InitialConfig", "min_separation", self.min_separation, positive=False)


@dataclass(frozen=True, kw_only=True)
class FleetConfig:
    """A complete mission: fleet, controllers, guidance, world and time steps.

    Attributes:
        n_vessels: number of vessels (paper: 8).
        current: constant environmental force w (north, east) in NED, N
            (paper: [-10, -30] N, from sea current and wind).
        obstacles: environmental obstacles.
        world_sampler: None for a fixed world (``current`` and ``obstacles`` in every
            episode), or the :data:`~usv_formation_env.world.WorldSampler` of a procedural
            scenario, ``f(config, rng) -> World``, which draws each episode's world from
            the reset seed; every env built from this config calls it at each reset.
            :func:`~usv_formation_env.scenarios.make_config` sets it for the procedural
            scenarios, and :func:`dataclasses.replace` and :func:`config_from_dict` keep it.
        reward: weights of the team reward (RL environments and evaluation).
        env: settings of the RL environment adapters.
        faults: vessel loss, degraded actuators, degraded sensing and a varying current
            (:class:`FaultConfig`; all off by default).
    """

    n_vessels: int = 8
    current: Vec2 = (-10.0, -30.0)
    obstacles: tuple[Obstacle, ...] = ()
    world_sampler: Callable[[FleetConfig, np.random.Generator], Any] | None = None
    vessel: VesselConfig = field(default_factory=VesselConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    formation: FormationConfig = field(default_factory=FormationConfig)
    path: PathConfig = field(default_factory=PathConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    initial: InitialConfig = field(default_factory=InitialConfig)
    # Defined at the end of the module: the lambdas look the classes up at call time.
    reward: RewardConfig = field(default_factory=lambda: RewardConfig())
    env: EnvConfig = field(default_factory=lambda: EnvConfig())
    faults: FaultConfig = field(default_factory=lambda: FaultConfig())

    def __post_init__(self) -> None:
        n = self.n_vessels
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
            _fail("FleetConfig", "n_vessels", n, "must be an integer >= 2")
        _set_vec2(self, "current", math.inf)
        obstacles = tuple(self.obstacles)
        for k, obs in enumerate(obstacles):
            if not isinstance(obs, tuple(OBSTACLE_TYPES.values())):
                _fail("FleetConfig", f"obstacles[{k}]", obs, f"must be one of {[t.__name__ for t in OBSTACLE_TYPES.values()]}")
        object.__setattr__(self, "obstacles", obstacles)
        if self.world_sampler is not None and not callable(self.world_sampler):
            _fail("FleetConfig", "world_sampler", self.world_sampler, "must be None or callable as f(config, rng) -> World")
        expected = {
            "vessel": VesselConfig,
            "controller": ControllerConfig,
            "guidance": GuidanceConfig,
            "formation": FormationConfig,
            "path": PathConfig,
            "simulation": SimulationConfig,
            "initial": InitialConfig,
            "reward": RewardConfig,
            "env": EnvConfig,
            "faults": FaultConfig,
        }
        for name, cls in expected.items():
            if not isinstance(getattr(self, name), cls):
                _fail("FleetConfig", name, getattr(self, name), f"must be a {cls.__name__}")
        for name in ("loss_vessel", "actuator_vessel"):
            index = getattr(self.faults, name)
            if index is not None and index != "random" and index >= n:
                _fail("FleetConfig", f"faults.{name}", index, f"must be a vessel index in [0, n_vessels={n})")
        _check_sampled_loops(self)


def _rk4_hold(a: np.ndarray, b: np.ndarray, h: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``steps`` classical RK4 steps of h (s) of x_dot = A x + B tau, tau held: (Phi, Gamma) of x -> Phi x + Gamma tau.

    On a linear right-hand side one RK4 step is x + h Q (A x + B tau) with
    Q = I + X/2 + X^2/6 + X^3/24, X = A h (its Phi = I + X + ... + X^4/24).
    """
    n, m = b.shape
    x = a * h
    q = np.eye(n) + x / 2.0 + x @ x / 6.0 + x @ x @ x / 24.0
    one = np.eye(n + m)
    one[:n, :n] += h * q @ a
    one[:n, n:] = h * q @ b
    total = np.linalg.matrix_power(one, steps)
    return total[:n, :n], total[:n, n:]


@functools.lru_cache(maxsize=1024)
def sampled_loop_radii(
    mass_matrix: Mat3, damping_matrix: Mat3, gains: tuple[float, float, float], dt: float, steps: int
) -> tuple[float, float, float]:
    """Spectral radii of the surge loop, of the sway-yaw loop and of its rate loop per control step, at rest.

    The maneuvering controller (Sec. II-B) holds tau over a control step of ``steps``
    RK4 steps of ``dt`` s; linearised at rest without current, the hull (eq. 8) is
    M nu_dot = -D nu + [tau1, 0, tau3] (the Coriolis terms are of second order) and the
    law's proportional and derivative terms give tau1 = -k_p1 u, tau3 = -k_p3 psi - k_d3 r
    (the integrals are bounded by their limits and left out). The loop is stable in
    continuous time for any positive gains; sampled, it diverges where a radius is >= 1
    (gains too high for the control step, or a physics step beyond RK4's stability);
    inf where the map overflows. The rate loop is the sway-yaw loop's [v, r] part under
    k_d3 alone (it tells which yaw gain is too high).

    Args:
        mass_matrix, damping_matrix: M and D (:class:`VesselConfig`).
        gains: (k_p1, k_p3, k_d3).
        dt: physics step, s; ``steps``: physics steps per control step.
    """
    k_p1, k_p3, k_d3 = gains
    m_inv = np.linalg.inv(np.array(mass_matrix))
    damping = np.array(damping_matrix)

    def radius(loop: np.ndarray) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(loop)))) if np.all(np.isfinite(loop)) else math.inf

    with np.errstate(all="ignore"):
        phi, gamma = _rk4_hold(np.array([[-m_inv[0, 0] * damping[0, 0]]]), np.array([[m_inv[0, 0]]]), dt, steps)
        surge = radius(phi - gamma * k_p1)
        a = np.zeros((3, 3))  # [v, r, psi]
        a[:2, :2] = -m_inv[1:, 1:] @ damping[1:, 1:]
        a[2, 1] = 1.0
        b = np.array([[m_inv[1, 2]], [m_inv[2, 2]], [0.0]])
        phi, gamma = _rk4_hold(a, b, dt, steps)
        yaw = radius(phi + gamma @ np.array([[0.0, -k_d3, -k_p3]]))
        rate = radius((phi + gamma @ np.array([[0.0, -k_d3, 0.0]]))[:2, :2])
    return surge, yaw, rate


def _check_sampled_loops(config: FleetConfig) -> None:
    """Reject gains and time steps whose sampled loops diverge (necessary conditions of stability).

    - The maneuvering controller at ``control_dt`` (:func:`sampled_loop_radii`), for each
      actuator without a limit (a limited one stays bounded whatever the gains).
    - The guidance: for a vessel that followed its velocity command exactly, a task's
      error e would step as e <- (1 - lambda guidance_dt) e under a command lambda e held
      for a guidance step, which diverges for lambda guidance_dt >= 2 (the vessel's lag
      only lowers the bound).
    """
    ctrl, sim, vessel = config.controller, config.simulation, config.vessel

    gains = (ctrl.k_p1, ctrl.k_p3, ctrl.k_d3)
    surge, yaw, rate = sampled_loop_radii(vessel.mass_matrix, vessel.damping_matrix, gains, sim.dt, sim.physics_steps_per_control)
    steps = f"sampled at simulation.control_dt={sim.control_dt} s of dt={sim.dt} s steps"
    if ctrl.max_surge_force is None and not surge < 1.0:
        allowed = f"the surge loop {steps} diverges (radius {surge:.3g} per control step, must be < 1): lower k_p1 or the steps"
        _fail("FleetConfig", "controller.k_p1", ctrl.k_p1, allowed + ", or set controller.max_surge_force")
    if ctrl.max_yaw_moment is None and not yaw < 1.0:
        name = "k_p3" if rate < 1.0 else "k_d3"
        allowed = (
            f"the yaw loop (k_p3={ctrl.k_p3}, k_d3={ctrl.k_d3}) {steps} diverges (radius {yaw:.3g} per control step, "
            "must be < 1): lower the yaw gains or the steps, or set controller.max_yaw_moment"
        )
        _fail("FleetConfig", f"controller.{name}", getattr(ctrl, name), allowed)
    for name in ("lambda_b", "lambda_f", "lambda_o"):
        gain = getattr(config.guidance, name)
        if gain * sim.guidance_dt >= 2.0:
            allowed = (
                f"must be below 2 / simulation.guidance_dt = {2.0 / sim.guidance_dt:g} 1/s: a larger gain overshoots "
                "the task's error by more than the error itself in one guidance step"
            )
            _fail("FleetConfig", f"guidance.{name}", gain, allowed)


_NESTED: dict[str, type] = {
    "vessel": VesselConfig,
    "controller": ControllerConfig,
    "guidance": GuidanceConfig,
    "formation": FormationConfig,
    "path": PathConfig,
    "simulation": SimulationConfig,
    "initial": InitialConfig,
}


def _build(cls: type, data: Mapping[str, Any], where: str) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where} must be a mapping of field names to values, got {type(data).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in {where}; allowed keys: {sorted(names)}")
    try:
        return cls(**data)
    except TypeError as exc:  # e.g. a missing required field
        raise ConfigError(f"{where}: {exc}") from None


_WORLD_SAMPLER_TYPES: dict[str, type] = {}


def world_sampler_type(cls: type) -> type:
    """Class decorator: world samplers of this frozen dataclass type survive :func:`config_to_dict`.

    :func:`config_to_dict` writes such a sampler as ``{"type": class name, **fields}``
    and :func:`config_from_dict` rebuilds it from that record.
    """
    if not dataclasses.is_dataclass(cls) or not callable(cls):
        raise TypeError(f"world_sampler_type needs a dataclass, got {cls!r}")
    if _WORLD_SAMPLER_TYPES.get(cls.__name__, cls) is not cls:
        raise ValueError(f"a world sampler type named {cls.__name__!r} is already registered")
    _WORLD_SAMPLER_TYPES[cls.__name__] = cls
    return cls


def _world_sampler_to_dict(sampler: Any) -> dict[str, Any] | None:
    if sampler is None:
        return None
    fields = dataclasses.asdict(sampler) if dataclasses.is_dataclass(sampler) else {}
    return {"type": type(sampler).__name__, **fields}


def _world_sampler_from_dict(data: Any, where: str) -> Any:
    if data is None or not isinstance(data, Mapping):
        return data  # None or a sampler object (FleetConfig validates it)
    kind = data.get("type")
    if kind not in _WORLD_SAMPLER_TYPES:
        raise ConfigError(
            f"{where}.type={kind!r} is invalid: must be one of {sorted(_WORLD_SAMPLER_TYPES)} (or pass a sampler object or None)"
        )
    return _build(_WORLD_SAMPLER_TYPES[kind], {k: v for k, v in data.items() if k != "type"}, where)


def obstacle_from_dict(data: Mapping[str, Any], where: str = "obstacle") -> Obstacle:
    """Build an obstacle from ``{"type": "point"|"segment"|"polyline"|"polygon", ...}``.

    Points take ``position``; segments take ``start`` and ``end``; polylines and
    polygons take ``vertices`` (a list of (north, east) pairs).
    """
    if isinstance(data, tuple(OBSTACLE_TYPES.values())):
        return data  # already built
    if not isinstance(data, Mapping) or "type" not in data:
        raise ConfigError(f"{where}={data!r} must be a mapping with a 'type' key, one of {sorted(OBSTACLE_TYPES)}")
    kind = data["type"]
    if kind not in OBSTACLE_TYPES:
        raise ConfigError(f"{where}.type={kind!r} is invalid: must be one of {sorted(OBSTACLE_TYPES)}")
    fields = {k: v for k, v in data.items() if k != "type"}
    if kind in ("polyline", "polygon"):
        allowed = {"vertices"}
        unknown = sorted(set(fields) - allowed)
        if unknown or "vertices" not in fields:
            raise ConfigError(f"{where}: a {kind} takes exactly the key 'vertices' besides 'type', got {sorted(fields)}")
        try:
            vertices = tuple(tuple(v) for v in fields["vertices"])
        except TypeError:
            raise ConfigError(f"{where}.vertices={fields['vertices']!r} must be a list of (north, east) pairs") from None
        return OBSTACLE_TYPES[kind](vertices_ne=vertices)
    return _build(OBSTACLE_TYPES[kind], fields, where)


def config_from_dict(data: Mapping[str, Any], base: FleetConfig | None = None) -> FleetConfig:
    """Build a :class:`FleetConfig` from nested plain data, starting from ``base``.

    Nested sections (``vessel``, ``controller``, ...) update only the keys they name.
    Unknown keys at any level raise :class:`ConfigError` listing the allowed ones.
    ``world_sampler`` takes None, a sampler object or the record :func:`config_to_dict`
    writes of a :func:`world_sampler_type`; keys not given keep ``base``'s value, so a
    procedural config stays procedural.
    """
    base = base if base is not None else FleetConfig()
    if not isinstance(data, Mapping):
        raise ConfigError(f"config must be a mapping, got {type(data).__name__}")
    allowed = {f.name for f in dataclasses.fields(FleetConfig)}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in config; allowed keys: {sorted(allowed)}")
    changes: dict[str, Any] = {}
    for key, value in data.items():
        if key in _NESTED:
            section = getattr(base, key)
            if isinstance(value, _NESTED[key]):
                changes[key] = value
                continue
            merged = {**dataclasses.asdict(section), **dict(value)} if isinstance(value, Mapping) else value
            changes[key] = _build(_NESTED[key], merged, f"config.{key}")
        elif key == "obstacles":
            if isinstance(value, Mapping | str) or not isinstance(value, Sequence):
                raise ConfigError(f"config.obstacles must be a list of obstacles, got {type(value).__name__}")
            changes[key] = tuple(obstacle_from_dict(o, f"config.obstacles[{k}]") for k, o in enumerate(value))
        elif key == "world_sampler":
            changes[key] = _world_sampler_from_dict(value, "config.world_sampler")
        else:
            changes[key] = value
    return dataclasses.replace(base, **changes)


def json_safe(value: Any) -> Any:
    """Plain data for ``json.dumps(..., allow_nan=False)``: non-finite floats become None, tuples lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def config_to_dict(config: FleetConfig) -> dict[str, Any]:
    """Plain-data form of a config (JSON-serialisable); inverse of :func:`config_from_dict`."""
    out = dataclasses.asdict(config)
    out["world_sampler"] = _world_sampler_to_dict(config.world_sampler)
    obstacles = []
    for obs in config.obstacles:
        kind = next(k for k, t in OBSTACLE_TYPES.items() if isinstance(obs, t))
        entry: dict[str, Any] = {"type": kind}
        if kind in ("polyline", "polygon"):
            entry["vertices"] = [list(v) for v in obs.vertices_ne]
        else:
            entry.update({k: list(v) for k, v in dataclasses.asdict(obs).items()})
        obstacles.append(entry)
    out["obstacles"] = obstacles
    return out


def apply_overrides(config: FleetConfig, overrides: Sequence[str]) -> FleetConfig:
    """``config`` with ``KEY=VALUE`` overrides applied in order (the CLI's ``--set``).

    KEY is a field of :class:`FleetConfig` or a dotted path into a section
    (``n_vessels``, ``guidance.activation``, ``controller.k_p3``); VALUE is JSON, and a
    value that is not JSON is taken as a string (``guidance.activation=set_based``).
    The result is ``config_from_dict(nested, base=config)``: unknown keys and bad values
    raise :class:`ConfigError` naming them, and the fields not named (the world sampler
    of a procedural scenario too) keep ``config``'s values. No overrides: ``config``
    itself.
    """
    if isinstance(overrides, str):
        raise ConfigError(f"overrides={overrides!r} must be a sequence of KEY=VALUE strings, not one string")
    nested: dict[str, Any] = {}
    for item in overrides:
        key, sep, raw = str(item).partition("=")
        if not sep or not key or any(not part for part in key.split(".")):
            raise ConfigError(f"override {item!r} is invalid: expected KEY=VALUE, e.g. guidance.activation=set_based")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        *sections, name = key.split(".")
        node = nested
        for section in sections:
            node = node.setdefault(section, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r} conflicts with an earlier override of {section!r}")
        node[name] = value
    return config_from_dict(nested, base=config) if nested else config


def _integer(owner: str, name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        _fail(owner, name, value, f"must be an integer >= {low}")


@dataclass(frozen=True, kw_only=True)
class RewardConfig:
    """Weights of the shared team reward and the success thresholds (all ours, not in the paper).

    The reward of a guidance step is ``-sum_k weight_k * term_k`` over the named terms of
    :func:`usv_formation_env.reward.team_reward`; each term is a function of the fleet
    state and of what happened during the step, never of the controller that acted.

    Attributes:
        formation_error: weight of the RMS slot distance (``formation_error_m``), 1/m.
        barycenter_error: weight of |sigma_b,d - p_b| (``barycenter_error_m``), 1/m.
        clearance_violation: weight of the mean over vessels of
            max(0, d - c_i) / d, with d the guidance's safe distance and c_i the
            vessel's smallest distance to an obstacle or another vessel during the
            step (dimensionless, in [0, 1]).
        collision: weight per contact (a vessel pair whose hull discs overlap, or a
            vessel touching an obstacle) during the step.
        control_effort: weight of :func:`usv_formation_env.metrics.control_effort`
            (forces normalised by the station-keeping thrust; dimensionless). The
            paper's unbounded gains command kilonewtons in the first seconds, hence
            the small default.
        success_formation_error: an episode succeeds if it ends without collision
            and with the formation error below this, m.
        success_barycenter_error: ... and the barycenter error below this, m (the
            paper's station keeping settles |w| / (k_p1 lambda_b) = 0.79 m downstream).
    """

    formation_error: float = 0.02
    barycenter_error: float = 0.02
    clearance_violation: float = 1.0
    collision: float = 10.0
    control_effort: float = 0.001
    success_formation_error: float = 2.0
    success_barycenter_error: float = 3.0

    def __post_init__(self) -> None:
        owner = "RewardConfig"
        for name in ("formation_error", "barycenter_error", "clearance_violation", "collision", "control_effort"):
            _non_negative(owner, name, getattr(self, name))
        for name in ("success_formation_error", "success_barycenter_error"):
            _positive(owner, name, getattr(self, name))


ACTION_MODES = ("velocity", "residual", "thrust")
ACTION_FRAMES = ("ned", "heading")
COLLISION_HANDLING = ("penalize", "terminate")


@dataclass(frozen=True, kw_only=True)
class EnvConfig:
    """Settings of the RL environment adapters (all ours, not in the paper).

    One env step is one guidance step ``SimulationConfig.guidance_dt``.

    Attributes:
        action_mode: "velocity" (desired NED velocity, executed by the maneuvering
            controller), "residual" (added to the NSB command) or "thrust" (surge
            force and yaw moment, bypassing the maneuvering controller).
        action_frame: frame of the velocity action and of the residual action:
            "ned" (north, east; the default) or "heading" (the vessel's heading frame,
            x forward along the hull, y to starboard, the frame of the observations:
            the command is R(psi) times the action). In the heading frame a policy that
            steers a vessel towards its slot is linear in the observations; in NED it
            needs the product of the heading and the slot vector. The thrust action is
            in the body frame either way.
        velocity_scale: speed of a velocity action of 1 along either axis of its frame, m/s.
            The paper's unit gains command tens of m/s while the fleet forms up (the
            formation error is tens of metres at the start) and in the funnel of
            ``paper2006``: the largest NSB command component over whole episodes has
            median 47.5 m/s and maximum 63.2 m/s over seeds 0-199, so with 60 m/s
            the NSB baseline saturates in one step of one of those 200 episodes.
            Larger commands are shrunk along their direction (the course is kept).
        residual_scale: speed of a residual action of 1 along north or east, m/s.
        thrust_surge_limit: surge force of a thrust action of 1, N (3 times the
            31.6 N that holds station against the paper's current).
        thrust_yaw_limit: yaw moment of a thrust action of 1, N m (the default yaw
            loop's moment for a 1.6 rad course error, k_p3 = 25 N m/rad).
        k_nearest_vessels: other vessels in each observation, nearest first
            (padded with a zero mask when the fleet is smaller).
        k_nearest_obstacles: obstacle points in each observation, nearest first.
        collision_handling: "penalize" (default) keeps the episode running and
            charges the collision term at every step of contact; "terminate" also
            ends the episode at the first contact. Penalising is the default because
            every reward term is a penalty: terminating would let a learner cut its
            accumulated penalties short by crashing.
        render_width, render_height: size of a rendered frame, pixels.
        render_fps: frames per second of "human" rendering and of saved videos.
    """

    action_mode: Literal["velocity", "residual", "thrust"] = "velocity"
    action_frame: Literal["ned", "heading"] = "ned"
    velocity_scale: float = 60.0
    residual_scale: float = 2.0
    thrust_surge_limit: float = 100.0
    thrust_yaw_limit: float = 40.0
    k_nearest_vessels: int = 3
    k_nearest_obstacles: int = 2
    collision_handling: Literal["penalize", "terminate"] = "penalize"
    render_width: int = 640
    render_height: int = 640
    render_fps: int = 10

    def __post_init__(self) -> None:
        owner = "EnvConfig"
        _choice(owner, "action_mode", self.action_mode, ACTION_MODES)
        _choice(owner, "action_frame", self.action_frame, ACTION_FRAMES)
        _choice(owner, "collision_handling", self.collision_handling, COLLISION_HANDLING)
        for name in ("velocity_scale", "residual_scale", "thrust_surge_limit", "thrust_yaw_limit"):
            _positive(owner, name, getattr(self, name))
        for name in ("k_nearest_vessels", "k_nearest_obstacles"):
            _integer(owner, name, getattr(self, name), 0)
        for name in ("render_width", "render_height"):
            _integer(owner, name, getattr(self, name), 16)
        _integer(owner, "render_fps", self.render_fps, 1)


def _fault_vessel(owner: str, name: str, value: Any) -> None:
    if value is None or value == "random":
        return
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        _fail(owner, name, value, 'must be None (no fault), "random" (drawn per episode) or a vessel index >= 0')


def _fault_time(owner: str, name: str, value: Any) -> float | tuple[float, float]:
    """A time in s (a number >= 0) or a range (low, high) with 0 <= low <= high, normalised to float(s)."""
    if isinstance(value, Sequence) and not isinstance(value, str):
        if len(value) != 2:
            _fail(owner, name, value, "expected a time in s or a range [low, high] of two times")
        low, high = (_finite(owner, name, v) for v in value)
        if not 0.0 <= low <= high:
            _fail(owner, name, value, "a range [low, high] needs 0 <= low <= high")
        return (low, high)
    time = _finite(owner, name, value)
    if time < 0.0:
        _fail(owner, name, value, "must be >= 0 s")
    return time


def _probability(owner: str, name: str, value: Any, closed: bool) -> None:
    p = _finite(owner, name, value)
    if not (0.0 <= p <= 1.0 if closed else 0.0 <= p < 1.0):
        _fail(owner, name, value, "must be in [0, 1]" if closed else "must be in [0, 1)")


@dataclass(frozen=True, kw_only=True)
class FaultConfig:
    """Faults of the fleet and an uncertain sea (all ours, not in the paper; every one off by default).

    Each episode draws its faults at reset from its own generator stream of the episode
    seed (:func:`usv_formation_env.faults.episode_fault_rng`), apart from the streams of
    the initial poses and of the world, so that switching a fault on or off never
    changes the initial configuration or the world of a seed. :mod:`usv_formation_env.faults`
    and ``docs/faults.md`` describe the models.

    Vessel loss (the paper's "loss of vehicles to the formation"): at the loss time the
    vessel's thrust drops to zero for good; it drifts with the current, stays a hull that
    the others avoid (their vessel-avoidance task keeps seeing it) and leaves the
    formation, which re-forms with the survivors (template and slot assignment re-made
    for n - 1 slots).

    Attributes:
        loss_vessel: which vessel is lost: None (no loss), "random" (drawn uniformly per
            episode) or a vessel index in [0, n_vessels).
        loss_time: when, s of mission time: a time, or a range [low, high] drawn
            uniformly per episode.
        loss_probability: probability that an episode has the loss at all, in [0, 1].
        actuator_vessel: which vessel's actuators degrade (a fouled propeller, a stuck
            rudder): None (none), "random" or a vessel index in [0, n_vessels).
        actuator_time: when, s: a time or a range [low, high] drawn uniformly.
        actuator_probability: probability that an episode has the degradation, in [0, 1].
        surge_limit_fraction: after the degradation the vessel's surge force is limited
            to this fraction of its limit (``ControllerConfig.max_surge_force``, or when
            that is None the thrust action's full scale ``EnvConfig.thrust_surge_limit``),
            in [0, 1].
        yaw_limit_fraction: the same for the yaw moment (``max_yaw_moment``, else
            ``EnvConfig.thrust_yaw_limit``), in [0, 1].
        position_noise: standard deviation of the Gaussian noise on every observed
            position (north and east, each vessel's own included), m. Drawn afresh at
            every guidance step for every observer and every observed vessel.
        velocity_noise: standard deviation of the Gaussian noise on every observed
            velocity (surge u and sway v of the observed vessel), m/s.
        neighbour_delay_steps: the other vessels' positions and velocities reach each
            vessel this many guidance steps late (an integer >= 0); its own arrive at once.
        neighbour_drop_probability: probability that one vessel's update of one other
            vessel is lost in a guidance step; the last value received is held, in [0, 1).
        current_magnitude_std: stationary standard deviation of the first-order
            Gauss-Markov variation of the current's magnitude |w|, N (Fossen, Handbook of
            Marine Craft Hydrodynamics and Motion Control, 2011, sec. 8.3:
            V_dot + mu V = white noise); the magnitude stays >= 0.
        current_direction_std: the same for the current's direction, rad.
        current_time_constant: 1 / mu of both processes, s. The processes start at 0
            (the constant current) and are stepped exactly once per guidance step.
    """

    loss_vessel: int | Literal["random"] | None = None
    loss_time: float | tuple[float, float] = 30.0
    loss_probability: float = 1.0
    actuator_vessel: int | Literal["random"] | None = None
    actuator_time: float | tuple[float, float] = 0.0
    actuator_probability: float = 1.0
    surge_limit_fraction: float = 1.0
    yaw_limit_fraction: float = 1.0
    position_noise: float = 0.0
    velocity_noise: float = 0.0
    neighbour_delay_steps: int = 0
    neighbour_drop_probability: float = 0.0
    current_magnitude_std: float = 0.0
    current_direction_std: float = 0.0
    current_time_constant: float = 60.0

    def __post_init__(self) -> None:
        owner = "FaultConfig"
        for name in ("loss_vessel", "actuator_vessel"):
            _fault_vessel(owner, name, getattr(self, name))
        for name in ("loss_time", "actuator_time"):
            object.__setattr__(self, name, _fault_time(owner, name, getattr(self, name)))
        for name in ("loss_probability", "actuator_probability", "surge_limit_fraction", "yaw_limit_fraction"):
            _probability(owner, name, getattr(self, name), closed=True)
        _probability(owner, "neighbour_drop_probability", self.neighbour_drop_probability, closed=False)
        for name in ("position_noise", "velocity_noise", "current_magnitude_std", "current_direction_std"):
            _non_negative(owner, name, getattr(self, name))
        _integer(owner, "neighbour_delay_steps", self.neighbour_delay_steps, 0)
        _positive(owner, "current_time_constant", self.current_time_constant)

    @property
    def vessel_loss(self) -> bool:
        """A vessel may be lost."""
        return self.loss_vessel is not None and self.loss_probability > 0.0

    @property
    def actuator_degradation(self) -> bool:
        """A vessel's actuators may degrade."""
        return self.actuator_vessel is not None and self.actuator_probability > 0.0

    @property
    def degraded_sensing(self) -> bool:
        """Observations are noisy, delayed or dropped."""
        return (
            self.position_noise > 0.0
            or self.velocity_noise > 0.0
            or self.neighbour_delay_steps > 0
            or self.neighbour_drop_probability > 0.0
        )

    @property
    def varying_current(self) -> bool:
        """The current varies (Gauss-Markov in magnitude or direction)."""
        return self.current_magnitude_std > 0.0 or self.current_direction_std > 0.0

    @property
    def active(self) -> bool:
        """Any fault model is on (False with the defaults: the fault-free step path runs)."""
        return self.vessel_loss or self.actuator_degradation or self.degraded_sensing or self.varying_current


_NESTED.update(reward=RewardConfig, env=EnvConfig, faults=FaultConfig)
