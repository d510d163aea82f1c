"""Egocentric per-vessel observations and the global state vector, batched, numpy only.

The RL adapters (:mod:`usv_formation_env.env`) only cast and split what this module
builds; the tables of the fields, units and bounds are in the docstring of
:mod:`usv_formation_env.env.parallel`. Vectors are expressed in the vessel's heading
frame: x forward along the hull, y to starboard (the body axes of Fossen, rotated from
NED by R(psi)^T). Every field is clipped to its bound, a sensor range: a value at the
bound means "at least this much". Everything is computed in float64 and cast to
float32 at the end, the only place where the precision drops. With the compiled backend
(``SimulationConfig.backend``) :func:`build_observations` runs the same elementwise
functions (:func:`heading_frame`, :func:`ned_velocity`,
:func:`~usv_formation_env.obstacles.segment_offset`) compiled per vessel
(:func:`usv_formation_env.kernels.observation_kernel`); the two agree to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import EnvConfig, FleetConfig
from .obstacles import ObstacleField, closest_obstacle_points
from .state import FleetState

__all__ = [
    "POSITION_BOUND_M",
    "SPEED_BOUND_M_S",
    "STATE_POSITION_BOUND_M",
    "YAW_RATE_BOUND_RAD_S",
    "Layout",
    "build_observations",
    "build_state",
    "heading_frame",
    "ned_velocity",
    "observation_layout",
    "state_layout",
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


def _layout(fields: list[tuple[str, float, float]]) -> Layout:
    return Layout(
        names=tuple(f[0] for f in fields),
        low=np.array([f[1] for f in fields], dtype=float),
        high=np.array([f[2] for f in fields], dtype=float),
    )


def observation_layout(env: EnvConfig, include_nsb: bool) -> Layout:
    """Fields of one vessel's observation for the given env settings.

    ``include_nsb`` adds the NSB command (the residual action mode); its bound is the
    largest decoded velocity action, sqrt(2) ``env.velocity_scale`` in the heading frame.
    """
    p, s, r = POSITION_BOUND_M, SPEED_BOUND_M_S, YAW_RATE_BOUND_RAD_S
    fields = [
        ("u", -s, s),
        ("v", -s, s),
        ("r", -r, r),
        ("cos_psi", -1.0, 1.0),
        ("sin_psi", -1.0, 1.0),
        ("slot_x", -p, p),
        ("slot_y", -p, p),
        ("barycenter_error_x", -p, p),
        ("barycenter_error_y", -p, p),
        ("barycenter_rate_x", -s, s),
        ("barycenter_rate_y", -s, s),
    ]
    for j in range(env.k_nearest_vessels):
        fields += [
            (f"vessel{j}_x", -p, p),
            (f"vessel{j}_y", -p, p),
            (f"vessel{j}_vx", -2 * s, 2 * s),
            (f"vessel{j}_vy", -2 * s, 2 * s),
            (f"vessel{j}_present", 0.0, 1.0),
        ]
    for j in range(env.k_nearest_obstacles):
        fields += [(f"obstacle{j}_x", -p, p), (f"obstacle{j}_y", -p, p), (f"obstacle{j}_present", 0.0, 1.0)]
    if include_nsb:
        bound = float(np.sqrt(2.0) * env.velocity_scale)
        fields += [("nsb_x", -bound, bound), ("nsb_y", -bound, bound)]
    return _layout(fields)


def state_layout(config: FleetConfig) -> Layout:
    """Fields of the global state vector of a fleet of ``config.n_vessels``."""
    p, s, r, w = STATE_POSITION_BOUND_M, SPEED_BOUND_M_S, YAW_RATE_BOUND_RAD_S, CURRENT_BOUND_N
    sim = config.simulation
    end = sim.guidance_steps * sim.guidance_dt
    fields = [
        ("time", 0.0, float(end)),
        ("sigma_bd_n", -p, p),
        ("sigma_bd_e", -p, p),
        ("sigma_dot_bd_n", -s, s),
        ("sigma_dot_bd_e", -s, s),
        ("current_n", -w, w),
        ("current_e", -w, w),
    ]
    for i in range(config.n_vessels):
        fields += [
            (f"vessel{i}_n", -p, p),
            (f"vessel{i}_e", -p, p),
            (f"vessel{i}_cos_psi", -1.0, 1.0),
            (f"vessel{i}_sin_psi", -1.0, 1.0),
            (f"vessel{i}_u", -s, s),
            (f"vessel{i}_v", -s, s),
            (f"vessel{i}_r", -r, r),
            (f"vessel{i}_slot_n", -p, p),
            (f"vessel{i}_slot_e", -p, p),
        ]
    return _layout(fields)


def heading_frame(cos_psi, sin_psi, x_n, x_e):
    """R(psi)^T [x_n, x_e], elementwise: an NED vector as (forward, starboard) components.

    The same source runs broadcast over numpy arrays and compiled per vessel by
    :mod:`usv_formation_env.kernels`.
    """
    return cos_psi * x_n + sin_psi * x_e, -sin_psi * x_n + cos_psi * x_e


def ned_velocity(cos_psi, sin_psi, u, v):
    """Velocity over ground R(psi) [u, v] (m/s), elementwise: (north, east)."""
    return cos_psi * u - sin_psi * v, sin_psi * u + cos_psi * v


def _to_heading_frame(vec: np.ndarray, cos_psi: np.ndarray, sin_psi: np.ndarray) -> np.ndarray:
    """R(psi)^T vec for NED vectors (..., 2), with cos/sin broadcast against vec[..., 0]."""
    return np.stack(heading_frame(cos_psi, sin_psi, vec[..., 0], vec[..., 1]), axis=-1)


def _ned_velocity(state: FleetState) -> np.ndarray:
    """Velocity over ground R(psi) [u, v] of every vessel, m/s, (B, n, 2)."""
    psi = state.eta[..., 2]
    return np.stack(ned_velocity(np.cos(psi), np.sin(psi), state.nu[..., 0], state.nu[..., 1]), axis=-1)


def _clip_cast(values: np.ndarray, layout: Layout) -> np.ndarray:
    return np.clip(values, layout.low, layout.high).astype(np.float32)


def check_layout(layout: Layout, env: EnvConfig, nsb_velocity: np.ndarray | None) -> None:
    """Raise ValueError unless ``layout`` is :func:`observation_layout` of ``env`` with the NSB fields iff ``nsb_velocity``."""
    has_nsb = "nsb_x" in layout.names
    if has_nsb != (nsb_velocity is not None):
        raise ValueError("nsb_velocity must be given exactly when the layout includes the NSB command (residual mode)")
    expected = 11 + 5 * env.k_nearest_vessels + 3 * env.k_nearest_obstacles + 2 * has_nsb
    if expected != layout.size:
        raise ValueError(f"observation has {expected} fields, layout has {layout.size}: layout built for other env settings?")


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
    check_layout(layout, env, nsb_velocity)
    bsz, n = state.eta.shape[:2]
    psi = state.eta[..., 2]
    c, s = np.cos(psi), np.sin(psi)
    positions = state.positions
    barycenter = positions.mean(axis=1)
    slot = barycenter[:, None, :] + state.offsets - positions
    parts = [
        state.nu,
        c[..., None],
        s[..., None],
        _to_heading_frame(slot, c, s),
        _to_heading_frame(np.broadcast_to((sigma_bd - barycenter)[:, None, :], (bsz, n, 2)), c, s),
        _to_heading_frame(np.broadcast_to(sigma_dot_bd[:, None, :], (bsz, n, 2)), c, s),
    ]

    k_v = env.k_nearest_vessels
    if k_v:
        rel = positions[:, None, :, :] - positions[:, :, None, :]  # [b, i, j] = p_j - p_i
        dist = np.where(np.eye(n, dtype=bool), np.inf, rel[..., 0] ** 2 + rel[..., 1] ** 2)  # squared: a sort key
        order = np.argsort(dist, axis=-1, kind="stable")[..., : min(k_v, n - 1)]
        velocity = _ned_velocity(state)
        rel_vel = velocity[:, None, :, :] - velocity[:, :, None, :]
        near = np.zeros((bsz, n, k_v, 5))
        m = order.shape[-1]
        cc, ss = c[..., None], s[..., None]
        near[:, :, :m, 0:2] = _to_heading_frame(np.take_along_axis(rel, order[..., None], axis=2), cc, ss)
        near[:, :, :m, 2:4] = _to_heading_frame(np.take_along_axis(rel_vel, order[..., None], axis=2), cc, ss)
        near[:, :, :m, 4] = 1.0
        parts.append(near.reshape(bsz, n, 5 * k_v))

    k_o = env.k_nearest_obstacles
    if k_o:
        near = np.zeros((bsz, n, k_o, 3))
        if field.num_obstacles:
            points, distance, _ = closest_obstacle_points(field, positions)
            order = np.argsort(distance, axis=-1, kind="stable")[..., :k_o]
            m = order.shape[-1]
            rel = np.take_along_axis(points, order[..., None], axis=2) - positions[:, :, None, :]
            near[:, :, :m, 0:2] = _to_heading_frame(rel, c[..., None], s[..., None])
            near[:, :, :m, 2] = np.isfinite(np.take_along_axis(distance, order, axis=-1))
            near[..., 0:2] = np.where(near[..., 2:3] > 0.0, near[..., 0:2], 0.0)
        parts.append(near.reshape(bsz, n, 3 * k_o))

    if nsb_velocity is not None:
        parts.append(_to_heading_frame(nsb_velocity, c, s))
    return _clip_cast(np.concatenate(parts, axis=-1), layout)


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
