"""Planar geometry helpers against brute force and numpy references."""

from __future__ import annotations

import numpy as np
import pytest

from usv_formation_env.geometry import (
    closest_point_on_segments,
    k_smallest,
    later_precedes,
    pinv_sym2,
    precedes,
    rotation_2d,
    unit_or_default,
    wrap_angle,
)


def test_wrap_angle_maps_to_half_open_interval() -> None:
    angles = np.linspace(-20.0, 20.0, 4001)
    wrapped = wrap_angle(angles)
    assert np.all(wrapped >= -np.pi) and np.all(wrapped < np.pi)
    np.testing.assert_allclose(np.exp(1j * wrapped), np.exp(1j * angles), atol=1e-12)
    assert wrap_angle(np.pi) == pytest.approx(-np.pi)
    assert wrap_angle(-np.pi) == pytest.approx(-np.pi)
    assert wrap_angle(0.5) == pytest.approx(0.5)


def test_rotation_matrices_are_proper_and_map_body_to_ned() -> None:
    angles = np.random.default_rng(0).uniform(-np.pi, np.pi, (3, 4))
    rot = rotation_2d(angles)
    assert rot.shape == (3, 4, 2, 2)
    np.testing.assert_allclose(rot @ np.swapaxes(rot, -1, -2), np.broadcast_to(np.eye(2), rot.shape), atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-15)
    # Heading east (psi = 90 deg): body surge points east.
    np.testing.assert_allclose(rotation_2d(np.pi / 2) @ [1.0, 0.0], [0.0, 1.0], atol=1e-15)


def test_closest_point_on_segments_matches_dense_sampling() -> None:
    rng = np.random.default_rng(1)
    p = rng.uniform(-10.0, 10.0, (100, 2))
    a = rng.uniform(-10.0, 10.0, (100, 2))
    b = rng.uniform(-10.0, 10.0, (100, 2))
    closest = closest_point_on_segments(p, a, b)
    t = np.linspace(0.0, 1.0, 20001)
    samples = a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]
    brute = np.linalg.norm(samples - p[:, None, :], axis=-1).min(axis=-1)
    np.testing.assert_allclose(np.linalg.norm(closest - p, axis=-1), brute, atol=1e-6)
    # The closest point lies on the segment.
    cross = (closest - a)[:, 0] * (b - a)[:, 1] - (closest - a)[:, 1] * (b - a)[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-10)


def test_degenerate_segment_is_its_point() -> None:
    p = np.array([[3.0, 4.0]])
    a = np.array([[1.0, 1.0]])
    np.testing.assert_array_equal(closest_point_on_segments(p, a, a.copy()), a)


def test_unit_or_default_guards_zero_vectors() -> None:
    vec = np.array([[3.0, 4.0], [0.0, 0.0], [1e-12, 0.0]])
    unit, norm = unit_or_default(vec)
    np.testing.assert_allclose(unit, [[0.6, 0.8], [1.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(norm, [5.0, 0.0, 1e-12])


@pytest.mark.parametrize("rank", [0, 1, 2])
def test_pinv_sym2_matches_numpy(rank: int) -> None:
    rng = np.random.default_rng(rank)
    basis = rng.normal(size=(500, 2, rank))
    mats = basis @ np.swapaxes(basis, -1, -2)
    np.testing.assert_allclose(pinv_sym2(mats), np.linalg.pinv(mats, hermitian=True), rtol=1e-7, atol=1e-9)


def test_pinv_sym2_of_projector_sums() -> None:
    # S = sum of null projectors I - r r^T: the matrix the augmented NSB mode inverts.
    rng = np.random.default_rng(3)
    angles = rng.uniform(-np.pi, np.pi, (100, 5))
    r = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    mats = (np.eye(2) - r[..., :, None] * r[..., None, :]).sum(axis=1)
    np.testing.assert_allclose(pinv_sym2(mats), np.linalg.pinv(mats), rtol=1e-10, atol=1e-12)
    isotropic = np.broadcast_to(2.0 * np.eye(2), (3, 2, 2))
    np.testing.assert_allclose(pinv_sym2(isotropic), 0.5 * np.eye(2) * np.ones((3, 1, 1)), atol=1e-15)


def _keys_with_ties_and_nans(rng: np.random.Generator, length: int) -> np.ndarray:
    keys = rng.integers(0, 4, length).astype(float)  # few values: many ties
    keys[rng.random(length) < 0.25] = np.nan
    keys[rng.random(length) < 0.1] = np.inf
    return keys


def test_k_smallest_is_the_stable_sort_with_nan_last() -> None:
    rng = np.random.default_rng(3)
    for length in (1, 2, 5, 9):
        keys = np.stack([_keys_with_ties_and_nans(rng, length) for _ in range(200)])
        for k in range(length + 1):
            np.testing.assert_array_equal(k_smallest(keys, k), np.argsort(keys, axis=-1, kind="stable")[:, :k])


def test_precedes_is_a_strict_total_order_built_on_later_precedes() -> None:
    keys = np.array([0.0, 0.0, 1.0, np.nan, np.nan, np.inf])
    index = np.arange(keys.size)
    a, b = np.meshgrid(index, index, indexing="ij")
    before = precedes(keys[a], a, keys[b], b)
    off_diagonal = a != b
    np.testing.assert_array_equal(before[off_diagonal], ~before.T[off_diagonal])  # exactly one of two precedes
    later = a > b
    np.testing.assert_array_equal(before[later], later_precedes(keys[a], keys[b])[later])


def test_compiled_k_smallest_matches_numpy() -> None:
    pytest.importorskip("numba")
    from usv_formation_env.kernels import _k_smallest

    rng = np.random.default_rng(4)
    for length in (1, 3, 8):
        for _ in range(100):
            keys = _keys_with_ties_and_nans(rng, length)
            for k in range(length + 1):
                order = np.full(length, -1, dtype=np.int64)
                count = _k_smallest(keys, k, order)
                assert count == k
                np.testing.assert_array_equal(order[:count], k_smallest(keys, k))
