"""Environmental obstacles as batched segment sets, and closest-point queries.

Every obstacle (point, segment, polyline, convex polygon) is stored as up to K
segments, padded by repeating its last segment (which leaves the minimum distance
unchanged); points are degenerate segments. Arrays lead with the batch axis so that
each episode of a batch may hold its own obstacle field (padding obstacles are
marked invalid and lie infinitely far away).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import Obstacle, PolygonObstacle
from .geometry import select, unit_entries

__all__ = [
    "ObstacleField",
    "closest_distances",
    "closest_obstacle_points",
    "obstacle_candidate",
    "obstacle_field",
    "signed_distance",
    "stack_fields",
    "vessel_candidate",
    "vessel_candidates",
]


@dataclass(frozen=True)
class ObstacleField:
    """Obstacles of a batch of episodes.

    Attributes:
        segments: segment end points, shape (B, O, K, 2, 2) as [..., start/end, n/e], m.
        valid: which obstacle slots are real, shape (B, O).
        orientation: +1 / -1 for a counter-clockwise / clockwise convex polygon (in
            north-east axes; its inside counts as negative distance), 0 otherwise, (B, O).
    """

    segments: np.ndarray
    valid: np.ndarray
    orientation: np.ndarray

    @property
    def num_obstacles(self) -> int:
        return self.segments.shape[1]


def _obstacle_segments(obs: Obstacle) -> tuple[np.ndarray, int]:
    verts = obs.vertices()
    if isinstance(obs, PolygonObstacle):
        ends = np.roll(verts, -1, axis=0)
        edges = ends - verts
        cross = edges[0, 0] * edges[1, 1] - edges[0, 1] * edges[1, 0]
        return np.stack([verts, ends], axis=1), (1 if cross > 0 else -1)
    if len(verts) == 1:
        return np.stack([verts, verts], axis=1), 0
    return np.stack([verts[:-1], verts[1:]], axis=1), 0


def obstacle_field(obstacles: Sequence[Obstacle], batch_size: int = 1, max_segments: int | None = None) -> ObstacleField:
    """The same obstacles in every episode of a batch of ``batch_size``."""
    fields = [_obstacle_segments(o) for o in obstacles]
    k = max([len(s) for s, _ in fields] + [1, max_segments or 1])
    segs = np.zeros((len(fields), k, 2, 2))
    for idx, (s, _) in enumerate(fields):
        segs[idx, : len(s)] = s
        segs[idx, len(s) :] = s[-1]
    orient = np.array([o for _, o in fields], dtype=float)
    return ObstacleField(
        segments=np.broadcast_to(segs, (batch_size, *segs.shape)).copy(),
        valid=np.ones((batch_size, len(fields)), dtype=bool),
        orientation=np.broadcast_to(orient, (batch_size, len(fields))).copy(),
    )


def stack_fields(fields: Sequence[ObstacleField]) -> ObstacleField:
    """Concatenate fields along the batch axis, padding obstacle and segment counts."""
    num_obs = max(f.segments.shape[1] for f in fields)
    num_seg = max(f.segments.shape[2] for f in fields)
    parts = []
    for f in fields:
        b, o, k = f.segments.shape[:3]
        segs = np.zeros((b, num_obs, num_seg, 2, 2))
        segs[:, :o, :k] = f.segments
        if k:
            segs[:, :o, k:] = f.segments[:, :, -1:]
        valid = np.zeros((b, num_obs), dtype=bool)
        valid[:, :o] = f.valid
        orient = np.zeros((b, num_obs))
        orient[:, :o] = f.orientation
        parts.append((segs, valid, orient))
    return ObstacleField(
        segments=np.concatenate([p[0] for p in parts]),
        valid=np.concatenate([p[1] for p in parts]),
        orientation=np.concatenate([p[2] for p in parts]),
    )


def segment_offset(p_n, p_e, a_n, a_e, b_n, b_e):
    """Offset of point p from the closest point of segment [a, b], elementwise.

    Returns (d_n, d_e, cross): p minus its closest point on the segment (the projection
    clamped to the segment; a degenerate segment is the point a), and the cross product
    (b - a) x (p - a), positive when p lies to the left of a -> b in north-east axes. The
    same source runs broadcast over numpy arrays and compiled per vessel by
    :mod:`usv_formation_env.kernels`.
    """
    e_n = b_n - a_n
    e_e = b_e - a_e
    r_n = p_n - a_n
    r_e = p_e - a_e
    length_sq = e_n * e_n + e_e * e_e
    t = (r_n * e_n + r_e * e_e) / select(length_sq > 0.0, length_sq, 1.0)
    t = np.minimum(np.maximum(t, 0.0), 1.0)
    return r_n - t * e_n, r_e - t * e_e, e_n * r_e - e_e * r_n


def closest_obstacle_points(field: ObstacleField, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest point of each obstacle to each vessel (paper Sec. III-C, convex obstacles).

    Args:
        field: obstacles, batch size B.
        positions: vessel positions (north, east), m, shape (B, n, 2).

    Returns:
        points: closest obstacle points p_o, shape (B, n, O, 2).
        distance: signed distance |p - p_o|, m, shape (B, n, O); negative inside a
            polygon, +inf for invalid obstacle slots.
        r_hat: unit vectors pointing from the obstacle away from it through the
            vessel (outwards when the vessel is inside a polygon), shape (B, n, O, 2).
    """
    seg = field.segments[:, None]  # (B, 1, O, K, 2, 2)
    p = positions[:, :, None, None, :]  # (B, n, 1, 1, 2)
    d_n, d_e, cross = segment_offset(p[..., 0], p[..., 1], seg[..., 0, 0], seg[..., 0, 1], seg[..., 1, 0], seg[..., 1, 1])
    d2 = d_n * d_n + d_e * d_e  # (B, n, O, K)
    best = np.argmin(d2, axis=-1)[..., None] if d2.shape[-1] else np.zeros((*d2.shape[:-1], 1), dtype=int)
    off_n = np.take_along_axis(d_n, best, axis=-1)[..., 0]
    off_e = np.take_along_axis(d_e, best, axis=-1)[..., 0]
    points = np.stack([positions[..., None, 0] - off_n, positions[..., None, 1] - off_e], axis=-1)
    # Inside a convex polygon: every edge sees the point on its inner side.
    orient = field.orientation[:, None, :]
    inside = (orient != 0.0) & np.all(cross * orient[..., None] > 0.0, axis=-1)
    r_n, r_e, distance = obstacle_candidate(off_n, off_e, inside, field.valid[:, None, :])
    return points, distance, np.stack([r_n, r_e], axis=-1)


def obstacle_candidate(offset_n, offset_e, inside, valid):
    """An obstacle as an avoidance candidate, elementwise, from the offset of the vessel from its closest point (m).

    Returns (r_n, r_e, distance): the unit vector from the obstacle through the vessel
    (outwards when ``inside`` a polygon) and the signed distance, negative inside, +inf
    for an invalid (padding) obstacle slot.
    """
    r_n, r_e, norm = unit_entries(offset_n, offset_e)
    return select(inside, -r_n, r_n), select(inside, -r_e, r_e), signed_distance(norm, inside, valid)


def signed_distance(norm, inside, valid):
    """The signed distance of :func:`obstacle_candidate` from the norm of the offset (m), elementwise.

    Negative ``inside`` a polygon, +inf for an invalid (padding) obstacle slot.
    """
    return select(valid, select(inside, -norm, norm), np.inf)


def vessel_candidate(own_n, own_e, other_n, other_e, same):
    """Another vessel as an avoidance candidate, elementwise: (r_n, r_e, distance).

    The unit vector from the other vessel to this one and their centre distance, m;
    +inf when the two are the ``same`` vessel.
    """
    r_n, r_e, norm = unit_entries(own_n - other_n, own_e - other_e)
    return r_n, r_e, select(same, np.inf, norm)


def vessel_candidates(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every vessel as a candidate of every vessel, as :func:`closest_obstacle_points` returns the obstacles.

    Returns points (B, n, n, 2) (``[b, i, j]`` the position of vessel j), distance
    (B, n, n) (+inf on the diagonal) and r_hat (B, n, n, 2) (from j towards i).
    """
    bsz, n, _ = positions.shape
    own, other = positions[:, :, None, :], positions[:, None, :, :]
    r_n, r_e, distance = vessel_candidate(own[..., 0], own[..., 1], other[..., 0], other[..., 1], np.eye(n, dtype=bool))
    return np.broadcast_to(other, (bsz, n, n, 2)), distance, np.stack([r_n, r_e], axis=-1)


def closest_distances(field: ObstacleField, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances of every vessel to every other vessel (B, n, n; +inf to itself) and signed to every obstacle (B, n, O), m.

    The distances of a :class:`~usv_formation_env.state.StepRecord`, at one instant.
    """
    vessels = vessel_candidates(positions)[1]
    if not field.num_obstacles:
        return vessels, np.zeros((*positions.shape[:2], 0))
    return vessels, closest_obstacle_points(field, positions)[1]
