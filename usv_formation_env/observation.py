"""Egocentric per-vessel observations and the global state vector, batched, numpy only.

The RL adapters (:mod:`usv_formation_env.env`) only cast and split what this module
builds; the tables of the fields, units and bounds are in the docstring of
:mod:`usv_formation_env.env.parallel`. Vectors are expressed in the vessel's heading
frame: x forward along the hull, y to starboard (the body axes of Fossen, rotated from
NED by R(psi)^T). Every field is clipped to its bound, a sensor range: a value at the
bound means "at least this much". Everything is computed in float64 and cast to
float32 at the end, the only place where the precision drops.

The layout is defined once, as field groups (:data:`OWN_FIELDS`, :data:`VESSEL_FIELDS`
per observed vessel, :data:`OBSTACLE_FIELDS` per observed obstacle, :data:`NSB_FIELDS`
in the residual mode): :func:`observation_layout` names and bounds them,
:func:`observation_offsets` places them, and the values of each group come from one
elementwise function (:func:`own_fields`, :func:`vessel_fields`, :func:`obstacle_fields`).
:func:`build_observations` runs those functions broadcast over the batch; the compiled
backend (:class:`usv_formation_env.kernels.NumbaBackend`) runs them per vessel, with the
same offsets and the same nearest-k selection rule
(:func:`~usv_formation_env.geometry.precedes`); the two agree to round-off.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .config import EnvConfig, FleetConfig
from .geometry import k_smallest, select
from .obstacles import ObstacleField, closest_obstacle_points
from .state import FleetState

__all__ = [
    "NSB_FIELDS",
    "OBSTACLE_FIELDS",
    "OWN_FIELDS",
    "POSITION_BOUND_M",
    "SPEED_BOUND_M_S",
    "STATE_FIELDS",
    "STATE_POSITION_BOUND_M",
    "STATE_VESSEL_FIELDS",
    "VESSEL_FIELDS",
    "YAW_RATE_BOUND_RAD_S",
    "FieldGroup",
    "Layout",
    "ObservationOffsets",
    "build_observations",
    "build_state",
    "check_layout",
    "heading_frame",
    "ned_velocity",
    "observation_layout",
    "observation_offsets",
    "observed",
    "obstacle_fields",
    "own_fields",
    "state_layout",
    "vessel_fields",
]

POSITION_BOUND_M = 1000.0
"""Range of relative positions in an observation, m."""
SPEED_BOUND_M_S = 100.0
"""Range of speeds in an observation, m/s (above the steady speed of any admissible action)."""
YAW_RATE_BOUND_RAD_S = 100.0
"""Range of yaw rates in an observation, rad/s."""
STATE_POSITION_BOUND_M = 10000.0
"""Range of absolute positions in the global state, m."""
CURRENT_BOUND_N = 1000.0
"""Range of the environmental force in the global state, N."""


@dataclass(frozen=True)
class Layout:
    """Names and bounds of the fields of a flat vector.

    Attributes:
        names: field names, in order.
        low, high: bounds, float64, shape (len(names),).
    """

    names: tuple[str, ...]
    low: np.ndarray
    high: np.ndarray

    @property
    def size(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Position of the field ``name`` (ValueError listing the fields if unknown)."""
        try:
            return self.names.index(name)
        except ValueError:
            raise ValueError(f"unknown field {name!r}; fields: {list(self.names)}") from None


@dataclass(frozen=True, kw_only=True)
class FieldGroup:
    """A run of fields that stands once, or once per observed neighbour or obstacle.

    Attributes:
        prefix: put before each field name; ``{j}`` becomes the index of the repeat.
        fields: (name, bound) of each field, in order; the bound is a key of the
            bounds that :func:`observation_layout` and :func:`state_layout` give.
    """

    prefix: str
    fields: tuple[tuple[str, str], ...]

    @property
    def width(self) -> int:
        return len(self.fields)


OWN_FIELDS = FieldGroup(
    prefix="",
    fields=(
        ("u", "speed"), ("v", "speed"), ("r", "yaw_rate"), ("cos_psi", "unit"), ("sin_psi", "unit"),
        ("slot_x", "position"), ("slot_y", "position"), ("barycenter_error_x", "position"),
        ("barycenter_error_y", "position"), ("barycenter_rate_x", "speed"), ("barycenter_rate_y", "speed"),
    ),
)  # fmt: skip
"""The vessel's own fields, values from :func:`own_fields`."""
VESSEL_FIELDS = FieldGroup(
    prefix="vessel{j}_",
    fields=(("x", "position"), ("y", "position"), ("vx", "relative_speed"), ("vy", "relative_speed"), ("present", "flag")),
)
"""One observed vessel, the j-th nearest; values from :func:`vessel_fields`."""
OBSTACLE_FIELDS = FieldGroup(prefix="obstacle{j}_", fields=(("x", "position"), ("y", "position"), ("present", "flag")))
"""One observed obstacle, the j-th nearest; values from :func:`obstacle_fields`."""
NSB_FIELDS = FieldGroup(prefix="nsb_", fields=(("x", "command"), ("y", "command")))
"""The NSB command of the residual action mode in the heading frame (:func:`heading_frame`)."""
STATE_FIELDS = FieldGroup(
    prefix="",
    fields=(
        ("time", "time"), ("sigma_bd_n", "position"), ("sigma_bd_e", "position"), ("sigma_dot_bd_n", "speed"),
        ("sigma_dot_bd_e", "speed"), ("current_n", "force"), ("current_e", "force"),
    ),
)  # fmt: skip
"""The fields of the global state that stand once."""
STATE_VESSEL_FIELDS = FieldGroup(
    prefix="vessel{j}_",
    fields=(
        ("n", "position"), ("e", "position"), ("cos_psi", "unit"), ("sin_psi", "unit"), ("u", "speed"),
        ("v", "speed"), ("r", "yaw_rate"), ("slot_n", "position"), ("slot_e", "position"),
    ),
)  # fmt: skip
"""The fields of the global state per vessel."""


class ObservationOffsets(NamedTuple):
    """First column of each field group in an observation, and its size (from :data:`OWN_FIELDS` on).

    The numpy builder and the compiled loop both place the groups by these offsets.
    """

    vessels: int
    obstacles: int
    nsb: int
    size: int


def _observation_groups(k_vessels: int, k_obstacles: int, include_nsb: bool) -> tuple[tuple[FieldGroup, int], ...]:
    """The field groups of an observation, in order, with their repeat counts."""
    return ((OWN_FIELDS, 1), (VESSEL_FIELDS, k_vessels), (OBSTACLE_FIELDS, k_obstacles), (NSB_FIELDS, int(include_nsb)))


def observation_offsets(env: EnvConfig, include_nsb: bool) -> ObservationOffsets:
    """Where each group of :func:`observation_layout` starts, and the observation size."""
    return _offsets(env.k_nearest_vessels, env.k_nearest_obstacles, bool(include_nsb))


@functools.cache
def _offsets(k_vessels: int, k_obstacles: int, include_nsb: bool) -> ObservationOffsets:
    groups = _observation_groups(k_vessels, k_obstacles, include_nsb)
    return ObservationOffsets(*(int(x) for x in np.cumsum([group.width * count for group, count in groups])))


def _layout(groups: tuple[tuple[FieldGroup, int], ...], bounds: dict[str, tuple[float, float]]) -> Layout:
    fields = [
        (group.prefix.format(j=j) + name, *bounds[bound])
        for group, count in groups
        for j in range(count)
        for name, bound in group.fields
    ]
    return Layout(
        names=tuple(f[0] for f in fields),
        low=np.array([f[1] for f in fields], dtype=float),
        high=np.array([f[2] for f in fields], dtype=float),
    )


def _symmetric(**bounds: float) -> dict[str, tuple[float, float]]:
    return {key: (-bound, bound) for key, bound in bounds.items()}


def observation_layout(env: EnvConfig, include_nsb: bool) -> Layout:
    """Fields of one vessel's observation for the given env settings.

    ``include_nsb`` adds the NSB command (the residual action mode); its bound is the
    largest decoded velocity action, sqrt(2) ``env.velocity_scale`` in the heading frame.
    """
    bounds = _symmetric(
        position=POSITION_BOUND_M,
        speed=SPEED_BOUND_M_S,
        yaw_rate=YAW_RATE_BOUND_RAD_S,
        unit=1.0,
        relative_speed=2 * SPEED_BOUND_M_S,
        command=float(np.sqrt(2.0) * env.velocity_scale),
    )
    groups = _observation_groups(env.k_nearest_vessels, env.k_nearest_obstacles, include_nsb)
    return _layout(groups, {**bounds, "flag": (0.0, 1.0)})


def state_layout(config: FleetConfig) -> Layout:
    """Fields of the global state vector of a fleet of ``config.n_vessels``."""
    sim = config.simulation
    bounds = _symmetric(
        position=STATE_POSITION_BOUND_M, speed=SPEED_BOUND_M_S, yaw_rate=YAW_RATE_BOUND_RAD_S, unit=1.0, force=CURRENT_BOUND_N
    )
    bounds["time"] = (0.0, float(sim.guidance_steps * sim.guidance_dt))
    return _layout(((STATE_FIELDS, 1), (STATE_VESSEL_FIELDS, config.n_vessels)), bounds)


def heading_frame(cos_psi, sin_psi, x_n, x_e):
    """R(psi)^T [x_n, x_e], elementwise: an NED vector as (forward, starboard) components.

    The same source runs broadcast over numpy arrays and compiled per vessel by
    :mod:`usv_formation_env.kernels`.
    """
    return cos_psi * x_n + sin_psi * x_e, -sin_psi * x_n + cos_psi * x_e


def ned_velocity(cos_psi, sin_psi, u, v):
    """Velocity over ground R(psi) [u, v] (m/s), elementwise: (north, east)."""
    return cos_psi * u - sin_psi * v, sin_psi * u + cos_psi * v


def own_fields(u, v, r, cos_psi, sin_psi, slot_n, slot_e, error_n, error_e, rate_n, rate_e):
    """The values of :data:`OWN_FIELDS`, elementwise, in their order.

    ``u, v, r``: body velocities (m/s, rad/s); ``slot``: the vessel's slot minus its
    position, NED, m; ``error``: sigma_b,d minus the barycenter, NED, m; ``rate``:
    sigma_dot_b,d, NED, m/s. The NED vectors come out in the heading frame.
    """
    slot_x, slot_y = heading_frame(cos_psi, sin_psi, slot_n, slot_e)
    error_x, error_y = heading_frame(cos_psi, sin_psi, error_n, error_e)
    rate_x, rate_y = heading_frame(cos_psi, sin_psi, rate_n, rate_e)
    return u, v, r, cos_psi, sin_psi, slot_x, slot_y, error_x, error_y, rate_x, rate_y


def observed(key):
    """Whether a selected neighbour or obstacle is observed, elementwise: its sort key is finite.

    The vessel itself and padding obstacle slots have key +inf; a slot beyond them reads
    as absent (all its fields 0).
    """
    return key < np.inf


def vessel_fields(cos_psi, sin_psi, rel_n, rel_e, rel_vel_n, rel_vel_e, present):
    """The values of :data:`VESSEL_FIELDS`, elementwise: position and velocity over ground relative to the vessel, heading frame (m, m/s); 0 where not ``present``."""
    x, y = heading_frame(cos_psi, sin_psi, rel_n, rel_e)
    vx, vy = heading_frame(cos_psi, sin_psi, rel_vel_n, rel_vel_e)
    return (
        select(present, x, 0.0),
        select(present, y, 0.0),
        select(present, vx, 0.0),
        select(present, vy, 0.0),
        select(present, 1.0, 0.0),
    )


def obstacle_fields(cos_psi, sin_psi, rel_n, rel_e, present):
    """The values of :data:`OBSTACLE_FIELDS`, elementwise: the closest obstacle point relative to the vessel, heading frame, m; 0 where not ``present``."""
    x, y = heading_frame(cos_psi, sin_psi, rel_n, rel_e)
    return select(present, x, 0.0), select(present, y, 0.0), select(present, 1.0, 0.0)


def _stacked(values: tuple[np.ndarray, ...]) -> np.ndarray:
    return np.stack(np.broadcast_arrays(*values), axis=-1)


def _clip_cast(values: np.ndarray, layout: Layout) -> np.ndarray:
    return np.clip(values, layout.low, layout.high).astype(np.float32)


def check_layout(layout: Layout, env: EnvConfig, nsb_velocity: np.ndarray | None) -> ObservationOffsets:
    """The :func:`observation_offsets` of ``layout``; ValueError unless it is :func:`observation_layout` of ``env`` with the NSB fields iff ``nsb_velocity``."""
    has_nsb = "nsb_x" in layout.names
    if has_nsb != (nsb_velocity is not None):
        raise ValueError("nsb_velocity must be given exactly when the layout includes the NSB command (residual mode)")
    offsets = observation_offsets(env, has_nsb)
    if offsets.size != layout.size:
        raise ValueError(f"observation has {offsets.size} fields, layout has {layout.size}: layout built for other env settings?")
    return offsets


def build_observations(
    layout: Layout,
    env: EnvConfig,
    state: FleetState,
    sigma_bd: np.ndarray,
    sigma_dot_bd: np.ndarray,
    field: ObstacleField,
    nsb_velocity: np.ndarray | None = None,
) -> np.ndarray:
    """Observations of every vessel, float32, shape (B, n, layout.size).

    Args:
        layout: from :func:`observation_layout` with the same ``env``.
        env: env settings (k nearest vessels and obstacles).
        state: fleet state.
        sigma_bd, sigma_dot_bd: desired barycenter (m) and its rate (m/s) at ``state.time``, (B, 2).
        field: the obstacles of the batch.
        nsb_velocity: the NSB command the residual mode adds to, NED, m/s, (B, n, 2);
            required exactly when the layout has the ``nsb`` fields.
    """
    cols = check_layout(layout, env, nsb_velocity)
    bsz, n = state.eta.shape[:2]
    psi = state.eta[..., 2]
    c, s = np.cos(psi), np.sin(psi)
    positions, nu = state.positions, state.nu
    barycenter = positions.mean(axis=1)
    slot = barycenter[:, None, :] + state.offsets - positions
    error = (sigma_bd - barycenter)[:, None, :]
    rate = sigma_dot_bd[:, None, :]
    values = np.zeros((bsz, n, cols.size))
    own = own_fields(
        nu[..., 0], nu[..., 1], nu[..., 2], c, s, slot[..., 0], slot[..., 1], error[..., 0], error[..., 1],
        rate[..., 0], rate[..., 1],
    )  # fmt: skip
    values[..., : cols.vessels] = _stacked(own)
    cc, ss = c[..., None], s[..., None]

    k_v = env.k_nearest_vessels
    if k_v:
        rel = positions[:, None, :, :] - positions[:, :, None, :]  # [b, i, j] = p_j - p_i
        dist = np.where(np.eye(n, dtype=bool), np.inf, rel[..., 0] ** 2 + rel[..., 1] ** 2)  # squared: a sort key
        order = k_smallest(dist, k_v)
        velocity = np.stack(ned_velocity(c, s, nu[..., 0], nu[..., 1]), axis=-1)
        rel_vel = velocity[:, None, :, :] - velocity[:, :, None, :]
        rel = np.take_along_axis(rel, order[..., None], axis=2)
        rel_vel = np.take_along_axis(rel_vel, order[..., None], axis=2)
        present = observed(np.take_along_axis(dist, order, axis=-1))
        near = vessel_fields(cc, ss, rel[..., 0], rel[..., 1], rel_vel[..., 0], rel_vel[..., 1], present)
        m = order.shape[-1]
        values[..., cols.vessels : cols.vessels + m * VESSEL_FIELDS.width] = _stacked(near).reshape(bsz, n, -1)

    k_o = env.k_nearest_obstacles
    if k_o and field.num_obstacles:
        points, distance, _ = closest_obstacle_points(field, positions)
        order = k_smallest(distance, k_o)
        rel = np.take_along_axis(points, order[..., None], axis=2) - positions[:, :, None, :]
        present = observed(np.take_along_axis(distance, order, axis=-1))
        near = obstacle_fields(cc, ss, rel[..., 0], rel[..., 1], present)
        m = order.shape[-1]
        values[..., cols.obstacles : cols.obstacles + m * OBSTACLE_FIELDS.width] = _stacked(near).reshape(bsz, n, -1)

    if nsb_velocity is not None:
        values[..., cols.nsb :] = _stacked(heading_frame(c, s, nsb_velocity[..., 0], nsb_velocity[..., 1]))
    return _clip_cast(values, layout)


def build_state(
    layout: Layout, state: FleetState, sigma_bd: np.ndarray, sigma_dot_bd: np.ndarray, current: np.ndarray
) -> np.ndarray:
    """Global state vectors (NED, absolute), float32, shape (B, layout.size).

    ``sigma_bd``, ``sigma_dot_bd``: the barycenter reference at ``state.time`` (B, 2);
    ``current``: the environmental force w of each episode, N, (B, 2).
    """
    bsz, n = state.eta.shape[:2]
    psi = state.eta[..., 2]
    per_vessel = np.concatenate(
        [state.positions, np.cos(psi)[..., None], np.sin(psi)[..., None], state.nu, state.offsets], axis=-1
    ).reshape(bsz, 9 * n)
    values = np.concatenate([state.time[:, None], sigma_bd, sigma_dot_bd, current, per_vessel], axis=-1)
    if values.shape[-1] != layout.size:
        raise ValueError(f"state has {values.shape[-1]} fields, layout has {layout.size}: layout built for another fleet size?")
    return _clip_cast(values, layout)
