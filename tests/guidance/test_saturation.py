"""Priority-respecting speed saturation (guidance/saturation.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import usv_formation_env as usv
from usv_formation_env.config import ConfigError, GuidanceConfig, config_from_dict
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


# --------------------------------------------------------------------------- the speed-limited NSB guidance

OBSTACLES = [
    {"type": "segment", "start": (30.0, -20.0), "end": (35.0, 25.0)},
    {"type": "point", "position": (-10.0, 5.0)},
    {"type": "polygon", "vertices": [(0.0, 0.0), (8.0, 0.0), (8.0, 6.0), (0.0, 6.0)]},
    {"type": "polyline", "vertices": [(-30.0, -30.0), (-25.0, -10.0), (-28.0, 10.0)]},
]
BATCH = 24


def _guidance(backend: str, projection: str, max_speed: float | None, obstacles=OBSTACLES, seed: int = 0, late=80.0, safe=25.0):
    """The NSB output of ``backend`` for BATCH random fleets among ``obstacles``, at times up to ``late`` s."""
    base = usv.make_config("paper2006", obstacles=obstacles, safe_distance=safe)
    config = config_from_dict(
        {"guidance": {"projection": projection, "max_speed": max_speed}, "simulation": {"backend": backend}}, base=base
    )
    sim = usv.FleetSimulation(config, batch_size=BATCH)
    state = sim.reset(list(range(seed, seed + BATCH)))
    rng = np.random.default_rng(seed)
    eta = state.eta.copy()
    eta[..., :2] = rng.uniform(-40.0, 40.0, size=eta[..., :2].shape)
    eta[::2, 1, :2] = eta[::2, 0, :2] + rng.normal(scale=3.0, size=(BATCH // 2, 2))  # two vessels close together
    state = dataclasses.replace(state, eta=eta, time=rng.uniform(0.0, late, BATCH))
    return sim.guidance(state)


@pytest.mark.parametrize("bad", [0.0, -2.0, float("inf"), float("nan"), "fast"])
def test_max_speed_is_validated(bad):
    with pytest.raises(ConfigError, match="max_speed"):
        GuidanceConfig(max_speed=bad)
    assert GuidanceConfig().max_speed is None
    assert GuidanceConfig(max_speed=6).max_speed == 6.0


@pytest.mark.parametrize("projection", ["sequential", "augmented"])
@pytest.mark.parametrize("limit", [2.0, 6.0])
def test_the_limit_is_never_exceeded(backend, projection, limit):
    out = _guidance(backend, projection, limit)
    speed = np.linalg.norm(out.velocity, axis=-1)
    assert np.all(speed <= limit * (1.0 + 1e-12))
    assert np.mean(np.isclose(speed, limit, rtol=1e-12)) > 0.5  # random fleets: most commands are cut


@pytest.mark.parametrize("projection", ["sequential", "augmented"])
def test_the_highest_priority_task_is_met_exactly_where_it_alone_fits(backend, projection):
    limit = 6.0
    limited = _guidance(backend, projection, limit)
    tasks = limited.obstacle_tasks
    first = tasks.active[..., 0]
    # The avoidance velocity of the first level, eq. (13): where it alone fits the limit,
    # the command's component along r_hat is exactly that task's velocity lambda_o (d - sigma_o).
    wanted = 25.0 - tasks.distance[..., 0]
    fits = first & (wanted <= limit)
    assert fits.sum() >= 20
    along = np.einsum("...i,...i->...", limited.velocity, tasks.r_hat[..., 0, :])
    np.testing.assert_allclose(along[fits], wanted[fits], rtol=1e-9, atol=1e-9)
    # Where it does not fit, the vessel runs from that obstacle at the full limited speed, straight away from it.
    alone = first & (wanted > limit * 1.5) & (tasks.active.sum(axis=-1) == 1)
    if alone.any():
        np.testing.assert_allclose(along[alone], limit, rtol=1e-9)


def test_in_open_water_the_barycenter_task_is_kept_and_the_formation_scaled(backend):
    limit = 30.0
    free = _guidance(backend, "sequential", None, obstacles=[], late=0.0, safe=1.0)
    limited = _guidance(backend, "sequential", limit, obstacles=[], late=0.0, safe=1.0)
    v_b = free.barycenter_velocity[:, None, :]
    v_f = free.formation_velocity
    assert np.array_equal(limited.barycenter_velocity, free.barycenter_velocity)
    vessel_free = ~limited.obstacle_tasks.active.any(axis=-1) & (np.linalg.norm(v_b, axis=-1) <= limit)
    assert vessel_free.sum() > BATCH
    rest = (limited.velocity - v_b)[vessel_free]
    f = v_f[vessel_free]
    # v = v_b + s v_f with 0 <= s <= 1: the formation task gives way, in its own direction.
    s = np.einsum("ki,ki->k", rest, f) / np.einsum("ki,ki->k", f, f)
    np.testing.assert_allclose(rest, s[:, None] * f, atol=1e-9)
    assert np.all((s >= -1e-12) & (s <= 1.0 + 1e-12)) and np.any(s < 0.5)


@pytest.mark.parametrize("projection", ["sequential", "augmented"])
def test_a_limit_above_every_command_is_the_unbounded_guidance_bit_for_bit(backend, projection):
    free = _guidance(backend, projection, None)
    big = float(np.linalg.norm(free.velocity, axis=-1).max()) * 1.001
    limited = _guidance(backend, projection, big)
    assert np.array_equal(limited.velocity, free.velocity)
    for name in ("barycenter_velocity", "formation_velocity", "obstacle_error"):
        assert np.array_equal(getattr(limited, name), getattr(free, name))


@pytest.mark.parametrize("projection", ["sequential", "augmented"])
@pytest.mark.parametrize("limit", [1.0, 6.0])
def test_numpy_and_numba_agree(projection, limit):
    pytest.importorskip("numba")
    for seed in (0, 100):
        a, b = (_guidance(backend, projection, limit, seed=seed) for backend in ("numpy", "numba"))
        np.testing.assert_allclose(b.velocity, a.velocity, rtol=1e-10, atol=1e-10)
