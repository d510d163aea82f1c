"""Batched slot assignment: equal to the batch of one, optimal, and per episode in the simulation."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from usv_formation_env import simulation
from usv_formation_env.guidance.tasks import assign_slots, assign_slots_batched, formation_template
from usv_formation_env.scenarios import make_config
from usv_formation_env.simulation import FleetSimulation, FleetState


def _problems(rng: np.random.Generator, episodes: int, n: int, candidates: int) -> tuple[np.ndarray, ...]:
    """Random templates of every shape, vessels near (first half) or far from their slots, candidate angles."""
    shapes = ("circle", "line", "wedge")
    template = np.stack([formation_template(shapes[e % 3], n, rng.uniform(10.0, 50.0)) for e in range(episodes)])
    relative = rng.normal(0.0, 40.0, (episodes, n, 2))
    near = episodes // 2
    relative[:near] = template[:near] @ np.array([[0.6, -0.8], [0.8, 0.6]]).T + rng.normal(0.0, 3.0, (near, n, 2))
    relative -= relative.mean(axis=1, keepdims=True)
    angles = rng.uniform(-np.pi, np.pi, (episodes, 1)) + 2.0 * np.pi / n * np.arange(candidates) / candidates
    return relative, template, angles


def _brute_force_costs(relative: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """Summed squared distance of every permutation, (n!,), m^2."""
    perms = np.array(list(itertools.permutations(range(len(relative)))))
    return np.sum((relative[None] - slots[perms]) ** 2, axis=(1, 2))


def _rotate(template: np.ndarray, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return template @ np.array([[c, -s], [s, c]]).T


@pytest.mark.parametrize("n", [3, 5, 8, 12])
@pytest.mark.parametrize("candidates", [1, 3, 12])
@pytest.mark.parametrize("refine", [False, True])
def test_batched_assignment_equals_the_batch_of_one(n: int, candidates: int, refine: bool) -> None:
    rng = np.random.default_rng(100 * n + 10 * candidates + refine)
    relative, template, angles = _problems(rng, 40, n, candidates)
    offsets, angle, cost = assign_slots_batched(relative, template, angles, refine)
    assert offsets.shape == (40, n, 2) and angle.shape == (40,) and cost.shape == (40,)
    for e in range(40):
        single_offsets, single_angle, single_cost = assign_slots(relative[e], template[e], angles[e], refine)
        np.testing.assert_array_equal(offsets[e], single_offsets)
        assert angle[e] == single_angle
        assert cost[e] == single_cost
    # The offsets are a permutation of the rotated template, and the cost is theirs.
    for e in range(40):
        slots = _rotate(template[e], angle[e])
        distance = np.linalg.norm(offsets[e][:, None] - slots[None], axis=-1)
        np.testing.assert_allclose(np.sort(distance.min(axis=1)), 0.0, atol=1e-9)
        assert len(set(distance.argmin(axis=1))) == n
    np.testing.assert_allclose(cost, np.sum((relative - offsets) ** 2, axis=(1, 2)), rtol=1e-12)


@pytest.mark.parametrize("n", [2, 3, 4, 5, 6])
def test_assignment_is_the_brute_force_optimum(n: int) -> None:
    rng = np.random.default_rng(n)
    relative, template, angles = _problems(rng, 12, n, 4)
    offsets, angle, cost = assign_slots_batched(relative, template, angles, refine_rotation=False)
    refined_offsets, refined_angle, refined_cost = assign_slots_batched(relative, template, angles, refine_rotation=True)
    for e in range(12):
        per_candidate = [_brute_force_costs(relative[e], _rotate(template[e], a)).min() for a in angles[e]]
        best = int(np.argmin(per_candidate))
        assert angle[e] == angles[e, best]
        assert cost[e] == pytest.approx(per_candidate[best], rel=1e-12)
        # The refit keeps the best candidate unless it is strictly better, and is then optimal for its own angle.
        assert refined_cost[e] <= cost[e]
        refit_optimum = _brute_force_costs(relative[e], _rotate(template[e], refined_angle[e])).min()
        assert refined_cost[e] == pytest.approx(refit_optimum, rel=1e-12)
        if refined_cost[e] == cost[e]:
            assert refined_angle[e] == angle[e]
            np.testing.assert_array_equal(refined_offsets[e], offsets[e])


def test_single_assignment_accepts_a_scalar_angle() -> None:
    rng = np.random.default_rng(7)
    relative, template, angles = _problems(rng, 1, 5, 1)
    from_scalar = assign_slots(relative[0], template[0], float(angles[0, 0]), refine_rotation=True)
    from_array = assign_slots(relative[0], template[0], angles[0], refine_rotation=True)
    np.testing.assert_array_equal(from_scalar[0], from_array[0])
    assert from_scalar[1:] == from_array[1:]
    assert isinstance(from_scalar[1], float) and isinstance(from_scalar[2], float)


# ----------------------------------------------------------- FleetSimulation level
BATCH = 6
WHICH = np.array([True, False, True, True, False, True])
SWAPPED = np.array([True, True, False, True, False, False])  # vessels 0 and 1 trade places


def _perturbed(sim: FleetSimulation) -> FleetState:
    """Vessels near their slots; in the SWAPPED episodes two vessels trade places.

    Each vessel is off its slot along the slot's offset only, so that no rotation of the
    formation fits the others markedly better and the hysteresis keeps their slots.
    """
    state = sim.reset(seed=list(range(20, 20 + BATCH)))
    rng = np.random.default_rng(3)
    stretch = 1.0 + rng.uniform(-0.05, 0.05, (BATCH, sim.n_vessels, 1))
    positions = state.positions.mean(axis=1, keepdims=True) + stretch * state.offsets
    positions[SWAPPED, :2] = positions[SWAPPED, 1::-1]
    eta = state.eta.copy()
    eta[..., :2] = positions
    return replace(state, eta=eta, time=np.full(BATCH, 4.0))


def _alone(sim: FleetSimulation, state: FleetState, full_search: bool) -> list[FleetState]:
    results = []
    for b in range(BATCH):
        one_hot = np.zeros(BATCH, dtype=bool)
        one_hot[b] = True
        results.append(sim.assign_slots(state, one_hot, full_search=full_search))
    return results


@pytest.mark.parametrize("shape, size", [("circle", 40.0), ("line", 80.0)])
@pytest.mark.parametrize("full_search", [False, True])
def test_simulation_reassigns_each_episode_as_if_alone(shape: str, size: float, full_search: bool) -> None:
    sim = FleetSimulation(make_config("paper2006", formation={"shape": shape, "size": size}), batch_size=BATCH)
    state = _perturbed(sim)
    batch = sim.assign_slots(state, WHICH, full_search=full_search)
    alone = _alone(sim, state, full_search)
    for b in range(BATCH):
        source = alone[b] if WHICH[b] else state
        np.testing.assert_array_equal(batch.offsets[b], source.offsets[b])
        assert batch.formation_angle[b] == source.formation_angle[b]
        assert batch.assignment_time[b] == source.assignment_time[b]
    replaced = batch.assignment_time == 4.0
    if full_search:
        np.testing.assert_array_equal(replaced, WHICH)
    else:
        # Both sides of the hysteresis test are exercised: swapped vessels get new slots, noise does not.
        np.testing.assert_array_equal(replaced, WHICH & SWAPPED)


@pytest.mark.parametrize("shape, size", [("circle", 40.0), ("line", 80.0)])
@pytest.mark.parametrize("full_search", [False, True])
def test_simulation_follows_the_candidates_and_the_hysteresis_rule(shape: str, size: float, full_search: bool) -> None:
    config = make_config("paper2006", formation={"shape": shape, "size": size})
    sim = FleetSimulation(config, batch_size=BATCH)
    # Vessels scattered round the start, where the candidate angles change the outcome.
    state = sim.reset(seed=list(range(40, 40 + BATCH)))
    eta = state.eta.copy()
    eta[..., :2] += np.random.default_rng(5).normal(0.0, 15.0, eta[..., :2].shape)
    state = replace(state, eta=eta, time=np.full(BATCH, 4.0))
    batch = sim.assign_slots(state, WHICH, full_search=full_search)
    guidance, rotate = config.guidance, shape == "circle"
    samples, sector = guidance.rotation_samples, 2.0 * np.pi / sim.n_vessels
    for b in np.flatnonzero(WHICH):
        if not rotate:
            candidates = sim.world.path_angle[b : b + 1]
        elif full_search:
            candidates = state.formation_angle[b] + sector * np.arange(samples) / samples
        else:
            candidates = state.formation_angle[b : b + 1]
        relative = state.positions[b] - state.positions[b].mean(axis=0)
        offsets, angle, cost = assign_slots(relative, sim.world.template[b], candidates, rotate)
        current = np.sum((relative - state.offsets[b]) ** 2)
        if full_search or cost < (1.0 - guidance.reassign_hysteresis) * current:
            np.testing.assert_allclose(batch.offsets[b], offsets, rtol=0, atol=1e-12)
            assert batch.formation_angle[b] == pytest.approx(angle, abs=1e-15)
        else:
            np.testing.assert_array_equal(batch.offsets[b], state.offsets[b])
            assert batch.formation_angle[b] == state.formation_angle[b]


@pytest.mark.parametrize("shape, size", [("circle", 40.0), ("line", 80.0)])
@pytest.mark.parametrize("full_search", [False, True])
def test_simulation_solves_the_selected_episodes_in_one_call(
    shape: str, size: float, full_search: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    sim = FleetSimulation(make_config("paper2006", formation={"shape": shape, "size": size}), batch_size=BATCH)
    state = _perturbed(sim)
    calls = []

    def spy(relative, template, angles, refine_rotation):
        calls.append((relative, template, angles, refine_rotation))
        return assign_slots_batched(relative, template, angles, refine_rotation)

    monkeypatch.setattr(simulation, "assign_slots_batched", spy)
    sim.assign_slots(state, WHICH, full_search=full_search)
    assert len(calls) == 1
    relative, template, angles, refine = calls[0]
    chosen = np.flatnonzero(WHICH)
    np.testing.assert_allclose(relative, state.positions[chosen] - state.positions[chosen].mean(axis=1, keepdims=True))
    np.testing.assert_array_equal(template, sim.world.template[chosen])
    assert refine == (shape == "circle")
    samples = sim.config.guidance.rotation_samples
    if shape != "circle":
        expected = sim.world.path_angle[chosen, None]
    elif full_search:
        expected = state.formation_angle[chosen, None] + 2.0 * np.pi / sim.n_vessels * np.arange(samples) / samples
    else:
        expected = state.formation_angle[chosen, None]
    np.testing.assert_array_equal(angles, expected)


def test_simulation_with_no_episode_to_reassign_keeps_the_state() -> None:
    sim = FleetSimulation(make_config("paper2006"), batch_size=BATCH)
    state = _perturbed(sim)
    for full_search in (False, True):
        kept = sim.assign_slots(state, np.zeros(BATCH, dtype=bool), full_search=full_search)
        np.testing.assert_array_equal(kept.offsets, state.offsets)
        np.testing.assert_array_equal(kept.formation_angle, state.formation_angle)
        np.testing.assert_array_equal(kept.assignment_time, state.assignment_time)
