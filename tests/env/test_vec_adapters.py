"""The SB3 VecEnv and the Gymnasium VectorEnv of the batched env, against the routes built from the single envs."""

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import usv_formation_env as usv
from usv_formation_env.env import CENTRALIZED_ENV_ID, CentralizedEnv
from usv_formation_env.env.vector import CentralizedVectorEnv

pytestmark = pytest.mark.filterwarnings("ignore:ignoring unknown reset option")


def _assert_tree_equal(a, b, path="infos"):
    assert type(a) is type(b) or (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)), path
    if isinstance(a, dict):
        assert a.keys() == b.keys(), (path, sorted(a), sorted(b))
        for key in a:
            _assert_tree_equal(a[key], b[key], f"{path}[{key!r}]")
    elif isinstance(a, np.ndarray) and a.dtype == object:
        assert a.shape == b.shape, path
        for x, y in zip(a, b):
            assert (x is None and y is None) or np.array_equal(x, y), path
    else:
        assert a.dtype == b.dtype and np.array_equal(a, b), (path, a, b)


# ------------------------------------------------------------------------- Gymnasium
@pytest.mark.parametrize("mode", ["velocity", "residual"])
def test_vector_env_equals_sync_vector_env_of_the_centralised_env(mode):
    kwargs = {"action_mode": mode, "max_time": 0.8}
    batch = 3
    ours = CentralizedVectorEnv(num_envs=batch, **kwargs)
    sync = SyncVectorEnv([lambda: CentralizedEnv(**kwargs) for _ in range(batch)], autoreset_mode=AutoresetMode.SAME_STEP)
    assert ours.single_observation_space == sync.single_observation_space
    assert ours.single_action_space == sync.single_action_space
    assert ours.observation_space == sync.observation_space and ours.action_space == sync.action_space
    assert ours.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    obs_a, info_a = ours.reset(seed=5)
    obs_b, info_b = sync.reset(seed=5)
    assert np.array_equal(obs_a, obs_b)
    _assert_tree_equal(info_a, info_b)
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(20):
        actions = rng.uniform(-0.5, 0.5, size=ours.action_space.shape).astype(np.float32)
        out_a, out_b = ours.step(actions), sync.step(actions)
        for x, y in zip(out_a[:4], out_b[:4]):
            assert x.dtype == y.dtype and np.array_equal(x, y)
        _assert_tree_equal(out_a[4], out_b[4])
        finished += int(out_a[3].sum())
        assert ours.observation_space.contains(out_a[0])
    assert finished == 2 * batch


def test_make_vec_with_the_vector_entry_point():
    import usv_formation_env.env  # noqa: F401 - registers the env

    venv = gymnasium.make_vec(CENTRALIZED_ENV_ID, num_envs=4, vectorization_mode="vector_entry_point", max_time=1.0)
    assert isinstance(venv.unwrapped, CentralizedVectorEnv) and venv.num_envs == 4
    obs, _ = venv.reset(seed=0)
    assert obs.shape == (4, 8 * 32)
    obs, rewards, *_ = venv.step(venv.action_space.sample())
    assert rewards.shape == (4,)
    with pytest.raises(ValueError, match=r"actions have shape \(4, 8\)"):
        venv.step(np.zeros((4, 8), np.float32))
    with pytest.raises(ValueError, match="render"):
        CentralizedVectorEnv(num_envs=2, render_mode="rgb_array")


# ------------------------------------------------------------------------- stable-baselines3
sb3 = pytest.importorskip("stable_baselines3")
ss = pytest.importorskip("supersuit")


def _supersuit_venv(batch, seed, **kwargs):
    """SuperSuit's route, seeded through the concatenated env (its SB3 wrapper's seed() fails)."""
    env = ss.pettingzoo_env_to_vec_env_v1(usv.parallel_env(**kwargs))
    venv = ss.concat_vec_envs_v1(env, batch, num_cpus=0, base_class="stable_baselines3")
    obs, _ = venv.venv.reset(seed=seed)  # env k from seed + k
    return venv, obs


@pytest.mark.parametrize("mode", ["velocity", "residual", "thrust"])
def test_sb3_vec_env_equals_the_supersuit_route_slot_for_slot(mode):
    batch, kwargs = 3, {"action_mode": mode, "max_time": 0.8}
    ours = usv.make_vec_env(num_envs=batch, seed=7, **kwargs)
    theirs, first = _supersuit_venv(batch, 7, **kwargs)
    assert ours.num_envs == theirs.num_envs == batch * 8
    assert ours.observation_space == theirs.observation_space and ours.action_space == theirs.action_space
    assert np.array_equal(ours.reset(), first)
    rng = np.random.default_rng(1)
    dones_seen = 0
    for _ in range(20):
        actions = rng.uniform(-1, 1, size=(ours.num_envs, 2)).astype(np.float32)
        obs_a, rew_a, done_a, info_a = ours.step(actions)
        obs_b, rew_b, done_b, info_b = theirs.step(actions)
        assert np.array_equal(obs_a, obs_b) and np.array_equal(rew_a, rew_b) and np.array_equal(done_a, done_b)
        assert rew_a.dtype == np.float32 and done_a.dtype == bool
        for slot in np.flatnonzero(done_a):
            assert np.array_equal(info_a[slot]["terminal_observation"], info_b[slot]["terminal_observation"])
            assert info_a[slot]["TimeLimit.truncated"]
            # SuperSuit overwrites the last step's infos with the next episode's reset infos; ours keep the last step's.
            assert info_a[slot]["metrics"]["time_s"] == pytest.approx(0.8) and info_b[slot]["metrics"]["time_s"] == 0.0
        dones_seen += int(done_a.sum())
    assert dones_seen == 2 * batch * 8


def test_sb3_wrappers_and_a_short_ppo_run(tmp_path):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor, VecNormalize

    torch.manual_seed(0)
    venv = VecNormalize(VecCheckNan(VecMonitor(usv.make_vec_env(num_envs=2, action_mode="residual", seed=0, max_time=1.0))))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, verbose=0, device="cpu")
    model.learn(total_timesteps=2 * 8 * 16 * 2)
    assert model.num_timesteps == 2 * 8 * 16 * 2
    assert len(model.ep_info_buffer) > 0  # VecMonitor saw whole episodes through the autoresets
    model.save(tmp_path / "ppo")
    actions, _ = model.predict(venv.reset(), deterministic=True)
    assert actions.shape == (16, 2)


def test_sb3_vec_env_plumbing():
    venv = usv.make_vec_env(num_envs=2, seed=3, max_time=1.0)
    assert venv.seed(10) == [10] * 8 + [11] * 8
    venv.reset()
    assert venv.batch.episode_seeds.tolist() == [10, 11]
    assert venv.get_attr("n_vessels") == [8] * 16 and venv.get_attr("render_mode", [0, 1]) == [None, None]
    assert venv.env_method("nsb_action")[0].shape == (2, 8, 2)
    assert venv.env_is_wrapped(gymnasium.Wrapper) == [False] * 16
    with pytest.raises(ValueError, match=r"expected \(num_envs \* n_vessels, 2\) = \(16, 2\)"):
        venv.step(np.zeros((15, 2), np.float32))
    with pytest.raises(ValueError, match="outside the action space"):
        venv.step(np.full((16, 2), 2.0, np.float32))


def test_pettingzoo_env_through_supersuit_trains_with_ppo_seeded_by_env_and_torch():
    """SuperSuit's standard route; PPO(seed=...) fails on SuperSuit's vec env, so seed the env and torch."""
    import torch
    from stable_baselines3 import PPO

    torch.manual_seed(0)
    venv, _ = _supersuit_venv(2, 0, action_mode="residual", max_time=1.0)
    with pytest.raises(AttributeError):
        venv.seed(0)  # what PPO(seed=...) calls
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=64, n_epochs=1, verbose=0, device="cpu")
    model.learn(total_timesteps=2 * 8 * 16)
    assert model.num_timesteps == 2 * 8 * 16
