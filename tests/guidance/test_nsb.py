"""The closed-form batched NSB law of ``guidance/nsb.py`` against the generic pinv oracle.

Random scenes place vessels among segment, point, polyline and polygon obstacles, with
one pair of vessels a few metres apart, so that several obstacle tasks are active per
vessel and across the fleet. The selection of the active tasks is shared
(``select_obstacle_tasks``); the algebra is computed twice, independently.
"""

from __future__ import annotations

import dataclasses
import zlib
from typing import NamedTuple

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usv_formation_env.config import (
    GuidanceConfig,
    Obstacle,
    PointObstacle,
    PolygonObstacle,
    PolylineObstacle,
    SegmentObstacle,
)
from usv_formation_env.guidance.generic import (
    EpisodeScene,
    barycenter_jacobian,
    barycenter_task,
    compose,
    formation_task,
    generic_compose,
    generic_nsb_command,
    nsb_task_stack,
)
from usv_formation_env.guidance.nsb import barycenter_velocity, formation_velocity, nsb_velocity
from usv_formation_env.guidance.tasks import formation_template
from usv_formation_env.obstacles import ObstacleField, obstacle_field

MODES = ["sequential", "augmented"]
# Closed form vs pinv oracle, m/s (relative and absolute). The augmented mode inverts
# S = sum_i N_i in closed form; when S is nearly singular (eigenvalue ~5e-4 in one of
# these scenes) the two paths differ by up to ~1e-10 from amplified round-off.
TOL = 1e-9

OBSTACLE_SETS: dict[str, tuple[Obstacle, ...]] = {
    "none": (),
    "segments": (
        SegmentObstacle(start=(-5.0, -20.0), end=(5.0, 20.0)),
        SegmentObstacle(start=(20.0, -25.0), end=(28.0, 5.0)),
        SegmentObstacle(start=(-25.0, 15.0), end=(-10.0, 18.0)),
    ),
    "points": (
        PointObstacle(position=(0.0, 0.0)),
        PointObstacle(position=(15.0, 10.0)),
        PointObstacle(position=(-12.0, 8.0)),
        PointObstacle(position=(-10.0, -15.0)),
    ),
    "polygons": (
        PolygonObstacle(vertices_ne=((-20.0, -20.0), (-10.0, -20.0), (-10.0, -10.0), (-20.0, -10.0))),
        PolygonObstacle(vertices_ne=((10.0, 5.0), (25.0, 10.0), (12.0, 20.0))),
        PolylineObstacle(vertices_ne=((-25.0, 10.0), (-5.0, 25.0), (5.0, 12.0))),
    ),
    "mixed": (
        SegmentObstacle(start=(-5.0, -20.0), end=(5.0, 20.0)),
        PointObstacle(position=(18.0, 12.0)),
        PolygonObstacle(vertices_ne=((-22.0, -22.0), (-12.0, -20.0), (-15.0, -10.0))),
        PolylineObstacle(vertices_ne=((15.0, -25.0), (25.0, -15.0), (20.0, -5.0))),
    ),
}

CONFIG_VARIANTS = {
    "paper": {},
    "gains": {"lambda_b": 0.7, "lambda_f": 1.3, "lambda_o": 0.6, "safe_distance": 18.0},
    "literal_set_based": {"priority_rule": "literal", "activation": "set_based"},
    "one_task": {"max_obstacle_tasks": 1},
    "many_tasks": {"max_obstacle_tasks": 6, "safe_distance": 25.0},
    "speed_limit": {"max_speed": 4.0},
    "speed_limit_many_tasks": {"max_speed": 9.0, "max_obstacle_tasks": 6, "safe_distance": 25.0},
}


class Scenes(NamedTuple):
    """A batch of B random scenes of n vessels sharing one obstacle set."""

    positions: np.ndarray  # (B, n, 2), m
    offsets: np.ndarray  # (B, n, 2), m
    sigma_bd: np.ndarray  # (B, 2), m
    sigma_dot_bd: np.ndarray  # (B, 2), m/s
    field: ObstacleField


def random_scenes(seed: int, n: int, count: int, obstacles: tuple[Obstacle, ...]) -> Scenes:
    """Vessels uniform in a 60 m square among the obstacles; vessels 0 and 1 are 1.5-6 m apart.

    Half of the scenes use a rotated and permuted circle (zero-mean offsets), the other
    half arbitrary offsets (the formation task then also removes their mean).
    """
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-30.0, 30.0, (count, n, 2))
    angle = rng.uniform(-np.pi, np.pi, count)
    gap = rng.uniform(1.5, 6.0, count)
    positions[:, 1] = positions[:, 0] + gap[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    offsets = rng.normal(0.0, 15.0, (count, n, 2))
    circle = formation_template("circle", n, 30.0)
    for b in range(0, count, 2):
        rot = rng.uniform(-np.pi, np.pi)
        c, s = np.cos(rot), np.sin(rot)
        offsets[b] = (circle @ np.array([[c, s], [-s, c]]))[rng.permutation(n)]
    return Scenes(
        positions=positions,
        offsets=offsets,
        sigma_bd=rng.uniform(-10.0, 10.0, (count, 2)),
        sigma_dot_bd=rng.normal(0.0, 2.0, (count, 2)),
        field=obstacle_field(obstacles, batch_size=count),
    )


def episode_scene(scenes: Scenes, b: int) -> EpisodeScene:
    """The guidance inputs of scene b, for the generic oracle."""
    return EpisodeScene(scenes.positions[b], scenes.offsets[b], scenes.sigma_bd[b], scenes.sigma_dot_bd[b])


def closed_form(config: GuidanceConfig, scenes: Scenes):
    return nsb_velocity(config, scenes.positions, scenes.offsets, scenes.sigma_bd, scenes.sigma_dot_bd, scenes.field)


@pytest.mark.parametrize("variant", sorted(CONFIG_VARIANTS))
@pytest.mark.parametrize("obstacles", sorted(OBSTACLE_SETS))
@pytest.mark.parametrize("n", [2, 3, 8])
@pytest.mark.parametrize("mode", MODES)
def test_closed_form_matches_generic_pinv_path(mode: str, n: int, obstacles: str, variant: str) -> None:
    config = GuidanceConfig(projection=mode, **CONFIG_VARIANTS[variant])
    scenes = random_scenes(
        seed=zlib.crc32(f"{n}-{obstacles}-{variant}".encode()), n=n, count=16, obstacles=OBSTACLE_SETS[obstacles]
    )
    out = closed_form(config, scenes)
    tasks = out.obstacle_tasks
    for b in range(len(scenes.positions)):
        scene = episode_scene(scenes, b)
        expected = generic_compose(config, nsb_task_stack(config, scene, tasks, b))
        np.testing.assert_allclose(out.velocity[b], expected, rtol=TOL, atol=TOL, err_msg=f"scene {b}")
        # The oracle's own selection (generic nominal velocity for set-based activation) agrees.
        velocity, own_tasks = generic_nsb_command(config, scene, scenes.field, episode=b)
        np.testing.assert_array_equal(own_tasks.active[0], tasks.active[b])
        np.testing.assert_allclose(out.velocity[b], velocity, rtol=TOL, atol=TOL, err_msg=f"scene {b}")
    # The random scenes must exercise what they are meant to.
    if n >= 3 and variant != "one_task":
        assert np.any(tasks.active.sum(axis=-1) >= 2), "no vessel with two active obstacle tasks"
    if n == 8:
        assert np.any(tasks.active & tasks.is_vessel), "no active vessel-vessel task"
        if obstacles != "none":
            assert np.any(tasks.active & ~tasks.is_vessel), "no active environmental-obstacle task"


def test_barycenter_and_formation_closed_forms_match_generic() -> None:
    config = GuidanceConfig(lambda_b=0.6, lambda_f=1.4)
    scenes = random_scenes(seed=11, n=7, count=8, obstacles=())
    v_b = barycenter_velocity(config, scenes.positions, scenes.sigma_bd, scenes.sigma_dot_bd)
    v_f = formation_velocity(config, scenes.positions, scenes.offsets)
    for b in range(8):
        generic_b = barycenter_task(config, scenes.positions[b], scenes.sigma_bd[b], scenes.sigma_dot_bd[b]).velocity
        generic_f = formation_task(config, scenes.positions[b], scenes.offsets[b]).velocity
        np.testing.assert_allclose(np.broadcast_to(v_b[b], (7, 2)), generic_b.reshape(7, 2), rtol=0, atol=1e-12)
        np.testing.assert_allclose(v_f[b], generic_f.reshape(7, 2), rtol=0, atol=1e-12)


@pytest.mark.parametrize("mode", MODES)
def test_without_obstacle_tasks_velocity_is_barycenter_plus_formation(mode: str) -> None:
    # Vessels near their circle slots (adjacent slots 30.6 m apart): no vessel-vessel task.
    config = GuidanceConfig(projection=mode)
    rng = np.random.default_rng(5)
    count, n = 10, 8
    slots = formation_template("circle", n, 40.0)
    positions = slots + rng.uniform(-3.0, 3.0, (count, n, 2)) + rng.uniform(-50.0, 50.0, (count, 1, 2))
    offsets = np.broadcast_to(slots, (count, n, 2)).copy()
    sigma_bd, sigma_dot_bd = rng.normal(0.0, 5.0, (count, 2)), rng.normal(0.0, 1.0, (count, 2))
    out = nsb_velocity(config, positions, offsets, sigma_bd, sigma_dot_bd, obstacle_field((), count))
    assert not out.obstacle_tasks.active.any()
    np.testing.assert_allclose(out.velocity, out.barycenter_velocity[:, None, :] + out.formation_velocity, rtol=0, atol=1e-12)
    # The barycenter task is met exactly: J_b v = sigma_dot_b,d + Lambda_b sigma_tilde_b.
    jac_b = barycenter_jacobian(n)
    for b in range(count):
        expected = sigma_dot_bd[b] + config.lambda_b * (sigma_bd[b] - positions[b].mean(axis=0))
        np.testing.assert_allclose(jac_b @ out.velocity[b].reshape(-1), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("obstacles", ["segments", "points", "polygons", "mixed"])
@pytest.mark.parametrize("mode", MODES)
def test_highest_priority_task_is_met_exactly(mode: str, obstacles: str) -> None:
    """J_1 v = J_1 v_1 for the level-1 obstacle rows of every vessel that has one."""
    config = GuidanceConfig(projection=mode)
    scenes = random_scenes(seed=21, n=8, count=16, obstacles=OBSTACLE_SETS[obstacles])
    out = closed_form(config, scenes)
    tasks = out.obstacle_tasks
    checked = 0
    for b in range(16):
        stack = nsb_task_stack(config, episode_scene(scenes, b), tasks, b)
        if not tasks.active[b, :, 0].any():
            continue
        jac_1, v_1 = stack[0]
        v = out.velocity[b].reshape(-1)
        np.testing.assert_allclose(jac_1 @ v, jac_1 @ v_1, rtol=0, atol=1e-10)
        # The same statement without the oracle: r_hat . v_i = lambda_o (d - sigma_o) (eq. 13).
        act = tasks.active[b, :, 0]
        along = np.einsum("nc,nc->n", tasks.r_hat[b, act, 0], out.velocity[b, act])
        np.testing.assert_allclose(along, config.lambda_o * (config.safe_distance - tasks.distance[b, act, 0]), atol=1e-10)
        checked += 1
    assert checked >= 8


@pytest.mark.parametrize("obstacles", ["segments", "mixed"])
def test_augmented_mode_keeps_every_task_undisturbed_by_lower_ones(obstacles: str) -> None:
    """Strict priority: J_k v = J_k (v_1 + ... + N^A_{k-1} v_k) for every task k, barycenter included."""
    config = GuidanceConfig(projection="augmented")
    scenes = random_scenes(seed=31, n=8, count=12, obstacles=OBSTACLE_SETS[obstacles])
    out = closed_form(config, scenes)
    for b in range(12):
        stack = nsb_task_stack(config, episode_scene(scenes, b), out.obstacle_tasks, b)
        v = out.velocity[b].reshape(-1)
        for k in range(len(stack) - 1):
            partial = compose(stack[: k + 1], "augmented")
            np.testing.assert_allclose(stack[k].jacobian @ v, stack[k].jacobian @ partial, rtol=0, atol=1e-9)


def test_sequential_mode_lets_the_formation_leak_into_the_barycenter() -> None:
    """The paper's eq. (6) projects v_f only past N_b: with an obstacle active, J_b N_o v_f != 0.

    This is the documented difference between the two modes (NSB-NOTES); if it vanished,
    the "augmented" mode would no longer be the strict-priority one.
    """
    scenes = random_scenes(seed=41, n=8, count=12, obstacles=OBSTACLE_SETS["mixed"])
    leaks = {}
    for mode in MODES:
        config = GuidanceConfig(projection=mode)
        out = closed_form(config, scenes)
        worst = 0.0
        for b in range(12):
            stack = nsb_task_stack(config, episode_scene(scenes, b), out.obstacle_tasks, b)
            without_formation = compose(stack[:-1], mode)
            jac_b = stack[-2].jacobian
            worst = max(worst, float(np.abs(jac_b @ (out.velocity[b].reshape(-1) - without_formation)).max()))
        leaks[mode] = worst
    assert leaks["augmented"] < 1e-9
    assert leaks["sequential"] > 1e-3


# ----------------------------------------------------------------- invariances
def _invariance_scene(seed: int, n: int) -> Scenes:
    return random_scenes(seed=seed, n=n, count=1, obstacles=OBSTACLE_SETS["mixed"])


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    data=st.data(),
    mode=st.sampled_from(MODES),
    priority_rule=st.sampled_from(["discounted", "literal"]),
)
def test_vessel_permutation_permutes_the_command(seed: int, data: st.DataObject, mode: str, priority_rule: str) -> None:
    n = 6
    perm = np.array(data.draw(st.permutations(range(n))))
    config = GuidanceConfig(projection=mode, priority_rule=priority_rule)
    scene = _invariance_scene(seed, n)
    out = closed_form(config, scene)
    permuted = scene._replace(positions=scene.positions[:, perm], offsets=scene.offsets[:, perm])
    out_p = closed_form(config, permuted)
    np.testing.assert_allclose(out_p.velocity, out.velocity[:, perm], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(out_p.obstacle_tasks.active, out.obstacle_tasks.active[:, perm])


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    shift=st.tuples(st.floats(-1000.0, 1000.0), st.floats(-1000.0, 1000.0)),
    mode=st.sampled_from(MODES),
    activation=st.sampled_from(["distance", "set_based"]),
)
def test_translation_leaves_the_command_unchanged(seed: int, shift: tuple[float, float], mode: str, activation: str) -> None:
    config = GuidanceConfig(projection=mode, activation=activation)
    scene = _invariance_scene(seed, 6)
    c = np.array(shift)
    moved = scene._replace(
        positions=scene.positions + c,
        sigma_bd=scene.sigma_bd + c,
        field=dataclasses.replace(scene.field, segments=scene.field.segments + c),
    )
    out, out_m = closed_form(config, scene), closed_form(config, moved)
    np.testing.assert_array_equal(out_m.obstacle_tasks.active, out.obstacle_tasks.active)
    np.testing.assert_allclose(out_m.velocity, out.velocity, rtol=0, atol=1e-8)
