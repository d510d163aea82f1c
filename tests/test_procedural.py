"""Procedural scenarios: the samplers' distributions, their bounds and their seeding, without any env."""

import dataclasses
import json
import random

import numpy as np
import pytest

import usv_formation_env as usv
from usv_formation_env.acceptance import check_mission
from usv_formation_env.config import ConfigError, PointObstacle, PolygonObstacle, PolylineObstacle, SegmentObstacle
from usv_formation_env.procedural import (
    NarrowChannelSampler,
    PathFrame,
    RandomCurrentSampler,
    RandomObstaclesSampler,
    episode_config,
    episode_world_rng,
    obstacle_distance,
    obstacle_window,
)
from usv_formation_env.rollout import run_mission
from usv_formation_env.scenarios import world_sampler_for
from usv_formation_env.world import World

PROCEDURAL = ("random_obstacles", "narrow_channel", "random_current")
DRAWS = 100


def _segments(obs):
    verts = obs.vertices()
    if len(verts) == 1:
        return np.stack([verts, verts], axis=1)
    if isinstance(obs, PolygonObstacle):
        return np.stack([verts, np.roll(verts, -1, axis=0)], axis=1)
    return np.stack([verts[:-1], verts[1:]], axis=1)


def _widest_free_band(frame, obstacles, limit):
    """Widest lateral band within [-limit, limit] that no obstacle's lateral span touches, m."""
    spans = sorted((float(sl[:, 1].min()), float(sl[:, 1].max())) for sl in (frame.to_path(o.vertices()) for o in obstacles))
    widest, edge = 0.0, -limit
    for lo, hi in spans:
        widest = max(widest, min(lo, limit) - edge)
        edge = max(edge, hi)
    return max(widest, limit - edge)


def _draws(name, count=DRAWS, **overrides):
    base = usv.make_config(name, **overrides)
    sampler = world_sampler_for(name)
    return base, [episode_config(sampler, base, seed) for seed in range(count)]


@pytest.mark.parametrize("name", PROCEDURAL)
def test_registered_with_a_sampler_and_drawn_from_the_seed_only(name):
    assert name in usv.SCENARIOS
    sampler = world_sampler_for(name)
    base = usv.make_config(name)
    global_state, stdlib_state = np.random.get_state(), random.getstate()  # noqa: NPY002 - checked untouched
    a = sampler.sample_config(base, episode_world_rng(7))
    b = sampler.sample_config(base, episode_world_rng(7))
    c = sampler.sample_config(base, episode_world_rng(8))
    # No draw from numpy's or Python's global generators.
    assert np.array_equal(np.random.get_state()[1], global_state[1]) and random.getstate() == stdlib_state  # noqa: NPY002
    assert a == b and a != c
    world = sampler(base, episode_world_rng(7))
    assert isinstance(world, World) and world.batch_size == 1
    assert np.array_equal(world.current, World.from_config(a).current)
    assert np.array_equal(world.obstacles.segments, World.from_config(a).obstacles.segments)


def test_random_obstacles_respect_window_corridor_gaps_and_shapes():
    base, configs = _draws("random_obstacles")
    sampler = RandomObstaclesSampler()
    s_min, s_max = obstacle_window(base)
    assert (s_min, s_max) == pytest.approx((60.0, 145.0))
    frame = PathFrame.of(base)
    counts, kinds = [], set()
    for cfg in configs:
        assert cfg.current == base.current
        obstacles = cfg.obstacles
        counts.append(len(obstacles))
        assert sampler.count[0] <= len(obstacles) <= sampler.count[1]
        for obs in obstacles:
            kinds.add(type(obs))
            sl = frame.to_path(obs.vertices())
            assert np.all(sl[:, 0] >= s_min - 1e-9) and np.all(sl[:, 0] <= s_max + 1e-9)
            assert np.all(np.abs(sl[:, 1]) <= sampler.lateral_extent + sampler.polygon_radius[1] + sampler.segment_length[1])
            if isinstance(obs, SegmentObstacle):
                length = np.hypot(*np.subtract(obs.end, obs.start))
                assert sampler.segment_length[0] - 1e-9 <= length <= sampler.segment_length[1] + 1e-9
                d = sl[1] - sl[0]
                angle = np.degrees(np.arctan2(abs(d[1]), abs(d[0])))  # from the path direction, folded
                assert angle <= 45.0 + 1e-6
            if isinstance(obs, PolygonObstacle):
                assert 3 <= len(obs.vertices_ne) <= 6
        # Every pair at least twice the safe distance apart.
        segs = [_segments(o) for o in obstacles]
        for i in range(len(segs)):
            for j in range(i):
                assert obstacle_distance(segs[i], segs[j]) >= 2.0 * base.guidance.safe_distance - 1e-9
        # A straight corridor of 40 m along the whole path, centred within 20 m of it, holds no obstacle.
        assert _widest_free_band(frame, obstacles, limit=20.0 + 0.5 * sampler.corridor_width) >= sampler.corridor_width - 1e-9
    assert kinds == {PointObstacle, SegmentObstacle, PolygonObstacle}
    assert len(set(counts)) > 3, "the number of obstacles should vary between episodes"


def test_narrow_channel_walls_are_a_funnel_into_a_channel_narrower_than_the_formation():
    base, configs = _draws("narrow_channel")
    sampler = NarrowChannelSampler()
    s_min, s_max = obstacle_window(base)
    frame = PathFrame.of(base)
    widths = []
    for cfg in configs:
        assert len(cfg.obstacles) == 2 and all(isinstance(o, PolylineObstacle) for o in cfg.obstacles)
        port, starboard = (frame.to_path(o.vertices()) for o in cfg.obstacles)
        for wall in (port, starboard):
            assert np.all(wall[:, 0] >= s_min - 1e-9) and np.all(wall[:, 0] <= s_max + 1e-9)
        # Straight parts parallel, their distance the channel width.
        axis = port[2] - port[1]
        axis /= np.linalg.norm(axis)
        assert np.allclose(starboard[2] - starboard[1], axis * np.linalg.norm(starboard[2] - starboard[1]), atol=1e-9)
        normal = np.array([-axis[1], axis[0]])
        width = abs(float((port[1] - starboard[1]) @ normal))
        widths.append(width)
        assert sampler.width[0] - 1e-9 <= width <= sampler.width[1] + 1e-9
        assert width < 2.0 * base.formation.size and width > 2.0 * base.guidance.safe_distance
        tilt = np.degrees(np.arctan2(axis[1], axis[0]))
        assert sampler.angle_deg[0] - 1e-9 <= tilt <= sampler.angle_deg[1] + 1e-9
        # The entrance reaches beyond the formation on both sides: the fleet cannot pass outside.
        assert min(abs(port[0, 1]), abs(starboard[0, 1])) > base.formation.size + base.guidance.safe_distance
        assert port[0, 1] * starboard[0, 1] < 0.0
        # The path (l = 0) runs inside the lane that the safe distance leaves between the straight walls.
        for k in (1, 2):
            middle = 0.5 * (port[k] + starboard[k])
            assert abs(middle[1]) < 0.5 * width - base.guidance.safe_distance
    assert max(widths) - min(widths) > 10.0


def test_random_current_direction_and_magnitude():
    base, configs = _draws("random_current")
    sampler = RandomCurrentSampler()
    currents = np.array([cfg.current for cfg in configs])
    magnitude = np.hypot(currents[:, 0], currents[:, 1])
    assert np.all(magnitude >= sampler.magnitude[0] - 1e-9) and np.all(magnitude <= sampler.magnitude[1] + 1e-9)
    direction = np.arctan2(currents[:, 1], currents[:, 0])
    assert np.histogram(direction, bins=4, range=(-np.pi, np.pi))[0].min() > DRAWS / 8, "directions should cover the circle"
    assert all(cfg.obstacles == usv.make_config("paper2006").obstacles for cfg in configs)
    # The sampled mission differs from the scenario's only in its current (and is a fixed world).
    assert all(cfg.world_sampler is None for cfg in configs)
    assert all(dataclasses.replace(cfg, current=base.current, world_sampler=base.world_sampler) == base for cfg in configs)


def test_sampled_obstacles_are_added_to_the_configs_own():
    extra = {"type": "point", "position": (170.0, 60.0)}
    for name in ("random_obstacles", "narrow_channel"):
        base = usv.make_config(name, obstacles=[extra])
        cfg = episode_config(world_sampler_for(name), base, 3)
        assert cfg.obstacles[0] == PointObstacle(position=(170.0, 60.0)) and len(cfg.obstacles) > 1


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: RandomObstaclesSampler(count=(5, 2)), "count"),
        (lambda: RandomObstaclesSampler(segment_length=(0.0, 3.0)), "segment_length"),
        (lambda: RandomObstaclesSampler(corridor_width=-1.0), "corridor_width"),
        (lambda: NarrowChannelSampler(width=(60.0, 50.0)), "width"),
        (lambda: NarrowChannelSampler(angle_deg=(-50.0, 0.0)), "angle_deg"),
        (lambda: NarrowChannelSampler(entrance_half_width=20.0), "entrance_half_width"),
        (lambda: RandomCurrentSampler(magnitude=(-1.0, 3.0)), "magnitude"),
        (lambda: RandomCurrentSampler(magnitude="strong"), "magnitude"),
    ],
)
def test_bad_sampler_bounds_are_rejected(make, match):
    with pytest.raises(ConfigError, match=match):
        make()


def test_channel_bounds_are_checked_against_the_config():
    rng = episode_world_rng(0)
    with pytest.raises(ConfigError, match="2 \\* safe_distance"):
        NarrowChannelSampler().sample_config(usv.make_config("narrow_channel", safe_distance=30.0), rng)
    with pytest.raises(ConfigError, match="formation's width"):
        NarrowChannelSampler().sample_config(usv.make_config("narrow_channel", formation={"size": 30.0}), rng)
    with pytest.raises(ConfigError, match="obstacle window"):
        NarrowChannelSampler().sample_config(usv.make_config("narrow_channel", path={"goal": (120.0, 0.0)}), rng)


def test_samplers_follow_the_path_direction():
    # The same draw on a path turned from north to east: the obstacles turn with it.
    base = usv.make_config("random_obstacles")
    turned = usv.make_config("random_obstacles", path={"goal": (0.0, 200.0)})
    a = RandomObstaclesSampler().sample_obstacles(base, episode_world_rng(4))
    b = RandomObstaclesSampler().sample_obstacles(turned, episode_world_rng(4))
    assert len(a) == len(b) > 0
    turn = np.array([[0.0, -1.0], [1.0, 0.0]])  # (n, e) -> (-e, n): north onto east, east onto south
    for x, y in zip(a, b):
        assert type(x) is type(y)
        assert np.allclose(x.vertices() @ turn.T, y.vertices(), atol=1e-9)


@pytest.mark.parametrize(("name", "seed"), [("random_obstacles", 0), ("narrow_channel", 0), ("random_current", 0)])
def test_nsb_passes_the_acceptance_checks_on_one_seed(name, seed):
    cfg = episode_config(world_sampler_for(name), usv.make_config(name), seed)
    (result,) = check_mission(run_mission(cfg, seed=seed))
    assert result["passed"], result


@pytest.mark.slow
@pytest.mark.extended
@pytest.mark.parametrize(
    ("name", "max_collision_episodes"), [("random_obstacles", 0), ("narrow_channel", 3), ("random_current", 0)]
)
def test_nsb_is_collision_free_on_most_seeds(name, max_collision_episodes):
    # Measured on seeds 1000-1019 (README scenario table): NSB through the core, as `usv-formation check` runs it.
    # Twenty worlds one at a time (~20 s of CPU per scenario): extended; CI runs one seed of each above.
    base, sampler = usv.make_config(name), world_sampler_for(name)
    results = [check_mission(run_mission(episode_config(sampler, base, s), seed=s))[0] for s in range(1000, 1020)]
    assert sum(r["collisions"] > 0 for r in results) <= max_collision_episodes
    assert sum(r["passed"] for r in results) >= 17


def test_check_command_runs_each_seed_in_its_sampled_world(tmp_path, capsys):
    from usv_formation_env.cli import main

    out = tmp_path / "check.json"
    assert main(["check", "--scenario", "random_current", "--seeds", "2", "--first-seed", "5", "--json", str(out)]) == 0
    episodes = json.loads(out.read_text())["episodes"]
    base = usv.make_config("random_current")
    for e in episodes:
        current = episode_config(world_sampler_for("random_current"), base, e["seed"]).current
        expected = np.hypot(*current) / (base.controller.k_p1 * base.guidance.lambda_b)
        assert e["expected_offset_m"] == pytest.approx(expected), "each seed must be checked against its own current"
    assert "(per seed)" in capsys.readouterr().out
