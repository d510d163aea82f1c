"""The batched env: slot b equals a PettingZoo env reset with episode b's seed, step for step, exactly."""

import subprocess
import sys

import numpy as np
import pytest

import usv_formation_env as usv
from usv_formation_env.batched import METRICS, BatchedFleetEnv
from usv_formation_env.config import ConfigError, PointObstacle
from usv_formation_env.kernels import PARALLEL_MIN_BATCH
from usv_formation_env.reward import REWARD_TERMS
from usv_formation_env.scenarios import world_sampler_for
from usv_formation_env.world import World

MODES = ("velocity", "residual", "thrust")


def _random_actions(rng, batch, n, mode):
    actions = rng.uniform(-1.0, 1.0, size=(batch, n, 2)).astype(np.float32)
    if mode == "residual":
        actions *= np.float32(0.3)
    return actions


def _assert_slot_equals_pettingzoo(benv, make_env, seed, steps, mode, rng):
    """Drive the batched env and one PettingZoo env per slot with the same actions; compare exactly."""
    batch, n = benv.num_envs, benv.n_vessels
    envs = [make_env() for _ in range(batch)]
    obs = benv.reset(seed=seed)
    assert obs.shape == (batch, n, benv.obs_dim) and obs.dtype == np.float32
    single = [env.reset(seed=seed + b) for b, env in enumerate(envs)]
    for b, (o, infos) in enumerate(single):
        assert np.array_equal(obs[b], np.stack([o[a] for a in envs[b].possible_agents]))
        for name in METRICS:
            assert benv.reset_infos["metrics"][name][b] == infos["usv_0"]["metrics"][name], name
    agents = envs[0].possible_agents
    ended = 0
    for _ in range(steps):
        actions = _random_actions(rng, batch, n, mode)
        obs, rewards, terminated, truncated, infos = benv.step(actions)
        assert rewards.shape == terminated.shape == truncated.shape == (batch,)
        for b, env in enumerate(envs):
            seed_b = env.episode_seed
            o, r, te, tr, inf = env.step({a: actions[b, i] for i, a in enumerate(agents)})
            last = np.stack([o[a] for a in agents])
            assert rewards[b] == r["usv_0"] and terminated[b] == te["usv_0"] and truncated[b] == tr["usv_0"]
            assert infos["episode_seed"][b] == seed_b
            info = inf["usv_3"]
            assert infos["cost"][b] == info["cost"]
            assert all(infos["reward_terms"][k][b] == info["reward_terms"][k] for k in REWARD_TERMS)
            assert all(infos["metrics"][k][b] == info["metrics"][k] for k in METRICS)
            if te["usv_0"] or tr["usv_0"]:
                ended += 1
                assert np.array_equal(infos["final_observation"][b], last)
                o, _ = env.reset()  # the next seed from the slot's generator, as the batched env draws it
                assert benv.episode_seeds[b] == env.episode_seed
                last = np.stack([o[a] for a in agents])
            assert np.array_equal(obs[b], last), (b, env.episode_seed)
            assert np.array_equal(benv.fleet_state.eta[b], env.fleet_state.eta[0])
    return ended


@pytest.mark.parametrize("mode", MODES)
def test_slots_equal_pettingzoo_envs_across_autoresets(mode):
    # Batches of PARALLEL_MIN_BATCH and more run the multi-threaded kernels, the PettingZoo env the serial ones.
    batch = PARALLEL_MIN_BATCH + 1
    benv = usv.batched_env(num_envs=batch, action_mode=mode, max_time=1.5)
    ended = _assert_slot_equals_pettingzoo(
        benv, lambda: usv.parallel_env(action_mode=mode, max_time=1.5), 40, 35, mode, np.random.default_rng(1)
    )
    assert ended == 2 * batch


def _varying_obstacles(config, rng):
    """A test sampler: 0 to 3 point obstacles and a random current, so the obstacle field grows and shrinks."""
    world = World.from_config(config)
    count = int(rng.integers(0, 4))
    points = tuple(PointObstacle(position=(float(rng.uniform(60, 140)), float(rng.uniform(-40, 40)))) for _ in range(count))
    cfg = usv.make_config("paper2006", obstacles=[*config.obstacles, *points])
    sampled = World.from_config(cfg)
    return World(
        current=rng.uniform(-30, 30, size=(1, 2)),
        obstacles=sampled.obstacles,
        path_start=world.path_start,
        path_goal=world.path_goal,
        path_duration=world.path_duration,
        template=world.template,
        rotate_formation=world.rotate_formation,
    )


def test_sampled_worlds_per_episode_equal_pettingzoo():
    benv = usv.batched_env(num_envs=5, world_sampler=_varying_obstacles, max_time=1.0)
    ended = _assert_slot_equals_pettingzoo(
        benv,
        lambda: usv.parallel_env(world_sampler=_varying_obstacles, max_time=1.0),
        3,
        32,
        "velocity",
        np.random.default_rng(2),
    )
    assert ended == 15
    counts = benv.simulation.world.obstacles.valid.sum(axis=1)
    assert len(set(counts.tolist())) > 1  # the episodes hold different obstacle fields


PROCEDURAL = [name for name in usv.SCENARIOS if world_sampler_for(name) is not None]


@pytest.mark.skipif(not PROCEDURAL, reason="no procedural scenario is registered")
@pytest.mark.parametrize("scenario", PROCEDURAL)
def test_procedural_scenarios_equal_pettingzoo(scenario):
    benv = usv.batched_env(scenario=scenario, num_envs=3, action_mode="residual", max_time=1.0)
    _assert_slot_equals_pettingzoo(
        benv,
        lambda: usv.parallel_env(scenario=scenario, action_mode="residual", max_time=1.0),
        7,
        15,
        "residual",
        np.random.default_rng(3),
    )


def test_nsb_in_residual_mode_with_zero_actions_is_the_core_rollout():
    benv = usv.batched_env(num_envs=2, action_mode="residual", max_time=2.0)
    benv.reset(seed=[4, 9])
    sim = usv.FleetSimulation(usv.make_config("paper2006", max_time=2.0), batch_size=2)
    state = sim.reset([4, 9])
    for _ in range(19):
        from usv_formation_env.actions import action_to_velocity, velocity_to_action

        command = action_to_velocity(velocity_to_action(sim.guidance(state).velocity, 60.0), 60.0)
        state, _ = sim.step(state, command)
        benv.step(np.zeros((2, 8, 2), np.float32))
        assert np.array_equal(benv.fleet_state.eta, state.eta)


def test_same_seed_same_rollout_and_exclusions():
    runs = []
    for _ in range(2):
        benv = usv.batched_env(num_envs=4, max_time=0.5, exclude_seeds={11, 12})
        rng = np.random.default_rng(5)
        obs = [benv.reset(seed=10)]
        seeds = [benv.episode_seeds.copy()]
        for _ in range(12):
            obs.append(benv.step(rng.uniform(-1, 1, (4, 8, 2)).astype(np.float32))[0])
            seeds.append(benv.episode_seeds.copy())
        runs.append((obs, seeds))
    assert all(np.array_equal(a, b) for a, b in zip(runs[0][0], runs[1][0]))
    assert all(np.array_equal(a, b) for a, b in zip(runs[0][1], runs[1][1]))
    first = runs[0][1][0]
    assert first[0] == 10 and first[3] == 13 and not {11, 12} & set(first.tolist())
    assert not any({11, 12} & set(s.tolist()) for s in runs[0][1])
    assert not np.array_equal(runs[0][1][0], runs[0][1][-1])  # autoreset drew new seeds


def test_without_autoreset_finished_episodes_wait_for_reset():
    benv = usv.batched_env(num_envs=2, max_time=0.3, autoreset=False)
    benv.reset(seed=0)
    for _ in range(3):
        _, _, _, truncated, infos = benv.step(np.zeros((2, 8, 2), np.float32))
    assert truncated.all() and "final_observation" not in infos and benv.finished.all()
    with pytest.raises(RuntimeError, match=r"episode\(s\) \[0, 1\] are over"):
        benv.step(np.zeros((2, 8, 2), np.float32))
    benv.reset()
    benv.step(np.zeros((2, 8, 2), np.float32))


@pytest.fixture
def benv():
    env = usv.batched_env(num_envs=3, max_time=1.0)
    env.reset(seed=0)
    return env


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda a: a[:2], r"shape \(2, 8, 2\): expected \(num_envs, n_vessels, 2\) = \(3, 8, 2\)"),
        (lambda a: a.reshape(3, 16), r"shape \(3, 16\)"),
        (lambda a: a.astype(bool), "dtype bool"),
        (lambda a: a.astype(complex), "dtype complex"),
        (lambda a: [[[0.0]], [[0.0, 1.0]]], "dtype object"),
        (lambda a: np.where(np.arange(48).reshape(3, 8, 2) == 21, np.nan, a), r"actions\[1, 2\] .* not finite"),
        (lambda a: np.where(np.arange(48).reshape(3, 8, 2) == 45, 1.5, a), r"actions\[2, 6\] .* outside the action space"),
        (lambda a: np.where(np.arange(48).reshape(3, 8, 2) == 1, -np.inf, a), r"actions\[0, 0\] .* not finite"),
    ],
)
def test_bad_actions_are_rejected_and_change_nothing(benv, make, match):
    before = benv.fleet_state
    with pytest.raises(ValueError, match=match):
        benv.step(make(np.zeros((3, 8, 2), np.float32)))
    assert benv.fleet_state is before
    benv.step(np.zeros((3, 8, 2), np.float64))  # other real dtypes in range are accepted
    assert benv.fleet_state is not before


def test_bad_arguments():
    with pytest.raises(RuntimeError, match=r"before reset\(\)"):
        usv.batched_env(num_envs=2).step(np.zeros((2, 8, 2), np.float32))
    with pytest.raises(ValueError, match="num_envs=0 is invalid"):
        usv.batched_env(num_envs=0)
    with pytest.raises(ConfigError, match=r"unknown override\(s\) \['n_vesels'\]"):
        usv.batched_env(num_envs=2, n_vesels=4)
    with pytest.raises(ConfigError, match="action_mode='torque'"):
        usv.batched_env(num_envs=2, action_mode="torque")
    with pytest.raises(ValueError, match="exclude_seeds entry=-1"):
        usv.batched_env(exclude_seeds=[-1])
    env = usv.batched_env(num_envs=2, max_time=1.0)
    with pytest.raises(ValueError, match=r"seed=-1 is invalid"):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match=r"seed\[1\]=1.5 is invalid"):
        env.reset(seed=[0, 1.5])
    with pytest.raises(ValueError, match="got 3 seeds for num_envs=2"):
        env.reset(seed=[0, 1, 2])
    with pytest.raises(ValueError, match=r"eta must be finite poses .* \(2, 8, 3\)"):
        env.reset(seed=0, eta=np.zeros((1, 8, 3)))
    with pytest.raises(TypeError, match="World of batch size 1"):
        usv.batched_env(num_envs=2, world_sampler=lambda config, rng: None).reset(seed=0)
    with pytest.raises(TypeError, match="config must be a FleetConfig"):
        BatchedFleetEnv({"n_vessels": 3})


def test_reset_with_poses_and_a_ready_config():
    config = usv.make_config("paper2006", n_vessels=4, max_time=1.0)
    env = usv.batched_env(config=config, num_envs=2)
    eta = np.zeros((2, 4, 3))
    eta[..., 0] = 20.0 * np.arange(4)
    obs = env.reset(seed=0, eta=eta)
    assert obs.shape == (2, 4, 32) and np.array_equal(env.fleet_state.eta, eta)
    assert env.state().shape == (2, 7 + 9 * 4)


def test_core_import_and_batched_env_need_no_rl_libraries():
    code = (
        "import sys, numpy as np, usv_formation_env as usv;"
        "env = usv.batched_env(num_envs=2, max_time=1.0); env.reset(seed=0); env.step(np.zeros((2, 8, 2), np.float32));"
        "bad = [m for m in ('pettingzoo', 'gymnasium', 'torch', 'stable_baselines3', 'matplotlib') if m in sys.modules];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
