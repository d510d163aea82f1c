"""Priority-respecting speed saturation (guidance/saturation.py)."""

from __future__ import annotations

import numpy as np
import pytest

from usv_formation_env.guidance.saturation import fit_scale, limit_speed


def _components(rng: np.random.Generator, size: int, scales: tuple[float, ...]) -> tuple[np.ndarray, ...]:
    return tuple(rng.normal(size=(size, 2)) * s for s in scales)


def test_fit_scale_is_the_largest_scale_that_fits():
    rng = np.random.default_rng(0)
    limit = 3.0
    acc = rng.normal(size=(2000, 2))
    acc *= np.minimum(1.0, limit / np.linalg.norm(acc, axis=-1))[:, None] * rng.uniform(0, 1, size=(2000, 1))
    c = rng.normal(size=(2000, 2)) * 4.0
    s = fit_scale(acc[:, 0], acc[:, 1], c[:, 0], c[:, 1], limit)
    assert np.all((s >= 0.0) & (s <= 1.0))
    speed = np.linalg.norm(acc + s[:, None] * c, axis=-1)
    assert np.all(speed <= limit * (1 + 1e-12))
    # Below 1 the budget is used up: the sum sits on the limit.
    partial = s < 1.0
    assert partial.any()
    np.testing.assert_allclose(speed[partial], limit, rtol=1e-12)
    # Brute force: no larger scale on a fine grid fits.
    grid = np.linspace(0.0, 1.0, 4001)
    fits = np.linalg.norm(acc[:, None, :] + grid[None, :, None] * c[:, None, :], axis=-1) <= limit
    best = np.where(fits, grid[None, :], -1.0).max(axis=1)
    assert np.all(s >= best - 1e-12)


def test_fit_scale_of_a_zero_component_and_of_a_full_budget():
    assert fit_scale(0.0, 0.0, 0.0, 0.0, 2.0) == 1.0
    assert fit_scale(2.0, 0.0, 1.0, 0.0, 2.0) == 0.0  # budget used up, pointing outwards
    assert fit_scale(2.0, 0.0, -1.0, 0.0, 2.0) == 1.0  # pointing inwards fits
    assert fit_scale(0.0, 0.0, 4.0, 0.0, 2.0) == pytest.approx(0.5, rel=1e-15)


@pytest.mark.parametrize("limit", [0.5, 2.0, 5.0])
def test_limit_is_never_exceeded_and_priorities_fill_in_order(limit):
    rng = np.random.default_rng(1)
    parts = _components(rng, 5000, (1.0, 3.0, 6.0))
    velocity = sum(parts)
    out = limit_speed(velocity, parts, limit)
    speed = np.linalg.norm(out, axis=-1)
    assert np.all(speed <= limit * (1 + 1e-12))
    first_fits = np.linalg.norm(parts[0], axis=-1) <= limit
    over = np.linalg.norm(velocity, axis=-1) > limit
    # The highest-priority component is kept whole wherever it alone fits the limit.
    kept = first_fits & over
    residual = out[kept] - parts[0][kept]
    # What is left is a non-negative combination of the lower components, scaled into the rest of the budget.
    a = np.stack([parts[1][kept], parts[2][kept]], axis=-1)  # (k, 2, 2)
    coef = np.linalg.solve(a, residual[..., None])[..., 0]
    assert np.all(coef >= -1e-9) and np.all(coef <= 1 + 1e-9)
    # Strict order: where the second component is scaled down, the third gets nothing.
    second_cut = coef[:, 0] < 1.0 - 1e-9
    np.testing.assert_allclose(coef[second_cut, 1], 0.0, atol=1e-9)
    # Where the first component alone is too fast, it is scaled onto the limit along its own direction.
    alone = ~first_fits & over
    expect = parts[0][alone] * (limit / np.linalg.norm(parts[0][alone], axis=-1))[:, None]
    np.testing.assert_allclose(out[alone], expect, rtol=1e-12, atol=1e-12)


def test_commands_that_fit_are_unchanged_bit_for_bit():
    rng = np.random.default_rng(2)
    parts = _components(rng, 1000, (1.0, 1.0, 1.0))
    velocity = sum(parts) + 1e-13  # not exactly the sum of the parts: the input must be passed through
    big = float(np.linalg.norm(velocity, axis=-1).max()) + 1.0
    out = limit_speed(velocity, parts, big)
    assert np.array_equal(out, velocity)
    assert limit_speed(velocity, parts, None) is velocity
