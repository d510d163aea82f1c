"""Obstacle fields and batched closest-point queries (paper Sec. III-C)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from usv_formation_env.config import PointObstacle, PolygonObstacle, PolylineObstacle, SegmentObstacle
from usv_formation_env.obstacles import closest_obstacle_points, obstacle_field, stack_fields

SQUARE = PolygonObstacle(vertices_ne=((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)))
OBSTACLES = (
    PointObstacle(position=(-20.0, 5.0)),
    SegmentObstacle(start=(20.0, -10.0), end=(30.0, 15.0)),
    PolylineObstacle(vertices_ne=((-30.0, -30.0), (-10.0, -25.0), (-15.0, -5.0))),
    SQUARE,
)


def _dense_outline(obstacle) -> np.ndarray:
    verts = obstacle.vertices()
    if isinstance(obstacle, PolygonObstacle):
        verts = np.vstack([verts, verts[:1]])
    if len(verts) == 1:
        return verts
    t = np.linspace(0.0, 1.0, 5001)[:, None]
    return np.concatenate([a + t * (b - a) for a, b in itertools.pairwise(verts)])


def test_closest_points_match_dense_sampling_outside() -> None:
    rng = np.random.default_rng(0)
    field = obstacle_field(OBSTACLES, batch_size=2)
    positions = rng.uniform(-40.0, 40.0, (2, 50, 2))
    inside = np.all((positions > 0.0) & (positions < 10.0), axis=-1)
    positions[inside] += 15.0  # keep every vessel outside the square here
    points, distance, r_hat = closest_obstacle_points(field, positions)
    assert points.shape == (2, 50, 4, 2) and distance.shape == (2, 50, 4) and r_hat.shape == (2, 50, 4, 2)
    for k, obstacle in enumerate(OBSTACLES):
        outline = _dense_outline(obstacle)
        brute = np.linalg.norm(positions[:, :, None, :] - outline, axis=-1).min(axis=-1)
        np.testing.assert_allclose(distance[..., k], brute, atol=1e-2)
    np.testing.assert_allclose(distance, np.linalg.norm(positions[:, :, None, :] - points, axis=-1), atol=1e-12)
    np.testing.assert_allclose(r_hat * distance[..., None], positions[:, :, None, :] - points, atol=1e-12)


@pytest.mark.parametrize("reverse", [False, True])
def test_inside_a_polygon_the_distance_is_negative_and_r_hat_points_out(reverse: bool) -> None:
    verts = SQUARE.vertices_ne[::-1] if reverse else SQUARE.vertices_ne
    field = obstacle_field((PolygonObstacle(vertices_ne=verts),))
    positions = np.array([[[2.0, 5.0], [5.0, 9.0], [12.0, 5.0]]])
    _, distance, r_hat = closest_obstacle_points(field, positions)
    np.testing.assert_allclose(distance[0, :, 0], [-2.0, -1.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(r_hat[0, :, 0], [[-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]], atol=1e-12)


def test_stacked_fields_pad_with_obstacles_infinitely_far_away() -> None:
    one = obstacle_field(OBSTACLES[:1], batch_size=1)
    two = obstacle_field(OBSTACLES[1:3], batch_size=2)
    field = stack_fields([one, two])
    assert field.segments.shape[:2] == (3, 2)
    np.testing.assert_array_equal(field.valid, [[True, False], [True, True], [True, True]])
    positions = np.zeros((3, 1, 2))
    _, distance, _ = closest_obstacle_points(field, positions)
    assert distance[0, 0, 1] == np.inf
    _, alone, _ = closest_obstacle_points(two, positions[1:])
    np.testing.assert_allclose(distance[1:], alone, atol=1e-12)


def test_no_obstacles_gives_empty_arrays() -> None:
    field = obstacle_field((), batch_size=3)
    points, distance, r_hat = closest_obstacle_points(field, np.zeros((3, 4, 2)))
    assert points.shape == (3, 4, 0, 2) and distance.shape == (3, 4, 0) and r_hat.shape == (3, 4, 0, 2)
