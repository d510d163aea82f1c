"""The Motor Schema baseline: NSB's task velocities summed with weights, checked against an independent computation."""

import numpy as np
import pytest

import usv_formation_env as usv
from baselines import MotorSchemaPolicy, MotorSchemaWeights, NSBPolicy, RandomPolicy
from usv_formation_env.actions import velocity_to_action

SAFE = 15.0


def _env(eta, obstacles=(), **kwargs):
    env = usv.parallel_env(n_vessels=len(eta), obstacles=list(obstacles), max_time=5.0, **kwargs)
    obs, _ = env.reset(seed=0, options={"eta": np.asarray(eta, dtype=float)})
    return env, obs


def _nominal(env):
    """v_b + v_f from the paper's eqs. (9) and (12), written out independently of the core."""
    state = env.fleet_state
    p = state.positions[0]
    start = np.asarray(env.config.path.start)
    v_b = 0.0 + 1.0 * (start - p.mean(axis=0))  # sigma_dot_bd = 0 and sigma_bd = start at t = 0
    error = state.offsets[0] - (p - p.mean(axis=0))
    return v_b + (error - error.mean(axis=0))


FAR_APART = [(0.0, 0.0, 0.0), (0.0, 60.0, 1.0), (60.0, 0.0, 2.0), (-50.0, -40.0, 3.0)]


def test_without_active_tasks_it_commands_what_nsb_commands():
    env, obs = _env(FAR_APART)
    policy = MotorSchemaPolicy(env)
    assert not env.nsb_guidance().obstacle_tasks.active.any()
    np.testing.assert_allclose(policy.velocity(), NSBPolicy(env).velocity(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(policy.velocity(), _nominal(env), rtol=1e-12, atol=1e-12)
    actions = policy(obs)
    assert set(actions) == set(env.agents)
    for agent, action in actions.items():
        assert action.dtype == np.float32 and env.action_space(agent).contains(action)


def test_active_schemas_are_summed_with_their_weight():
    # Vessel 0 is 5 m from a point obstacle and 12 m from vessel 1: both schemas act, neither has priority.
    eta = [(0.0, 0.0, 0.0), (0.0, 12.0, 0.0), (60.0, 0.0, 0.0), (-50.0, -40.0, 0.0)]
    env, _ = _env(eta, obstacles=[{"type": "point", "position": (0.0, -5.0)}])  # 17 m from vessel 1
    nominal = _nominal(env)
    for w_o in (3.0, 0.5):
        v = MotorSchemaPolicy(env, weights={"obstacle": w_o}).velocity()
        from_obstacle = (SAFE - 5.0) * np.array([0.0, 1.0])  # lambda_o (d - 5) r_hat, r_hat from the obstacle to vessel 0
        from_vessel_1 = (SAFE - 12.0) * np.array([0.0, -1.0])
        np.testing.assert_allclose(v[0], nominal[0] + w_o * (from_obstacle + from_vessel_1), atol=1e-9)
        np.testing.assert_allclose(v[1], nominal[1] + w_o * (SAFE - 12.0) * np.array([0.0, 1.0]), atol=1e-9)
        np.testing.assert_allclose(v[2:], nominal[2:], atol=1e-9)
    weighted = MotorSchemaPolicy(env, weights=MotorSchemaWeights(barycenter=2.0, formation=0.0, obstacle=0.0)).velocity()
    v_b = np.asarray(env.config.path.start) - env.fleet_state.positions[0].mean(axis=0)
    np.testing.assert_allclose(weighted, np.broadcast_to(2.0 * v_b, weighted.shape), atol=1e-12)


def test_every_active_schema_counts_beyond_nsbs_task_limit():
    # Five vessels within the safe distance of vessel 0: NSB keeps at most max_obstacle_tasks, the sum keeps all.
    eta = [(0.0, 0.0, 0.0)] + [(10.0 * np.cos(a), 10.0 * np.sin(a), 0.0) for a in np.linspace(0, 2 * np.pi, 6)[:-1]]
    env, _ = _env(eta, config={"guidance": {"max_obstacle_tasks": 2}})
    v = MotorSchemaPolicy(env, weights={"obstacle": 1.0}).velocity()
    p = env.fleet_state.positions[0]
    push = sum((SAFE - np.linalg.norm(p[0] - q)) * (p[0] - q) / np.linalg.norm(p[0] - q) for q in p[1:])
    assert env.nsb_guidance().obstacle_tasks.active[0, 0].sum() == 2
    np.testing.assert_allclose(v[0], _nominal(env)[0] + push, atol=1e-9)


def test_encoding_saturates_like_nsb():
    env, obs = _env(FAR_APART)
    policy = MotorSchemaPolicy(env, weights={"barycenter": 1.0e3})
    actions = policy(obs)
    expected = velocity_to_action(policy.velocity(), env.config.env.velocity_scale)
    assert all(np.array_equal(actions[a], expected[i]) for i, a in enumerate(env.possible_agents))
    assert policy.saturated_steps == 1


def test_bad_weights_and_modes_are_rejected():
    env, _ = _env(FAR_APART)
    with pytest.raises(ValueError, match="unknown motor schema weight"):
        MotorSchemaPolicy(env, weights={"obstacles": 2.0})
    with pytest.raises(ValueError, match=r"obstacle=-1\.0"):
        MotorSchemaPolicy(env, weights={"obstacle": -1.0})
    with pytest.raises(TypeError, match="MotorSchemaWeights"):
        MotorSchemaPolicy(env, weights=[1.0, 1.0, 3.0])
    for mode in ("residual", "thrust"):
        with pytest.raises(ValueError, match="needs action_mode 'velocity'"):
            MotorSchemaPolicy(usv.parallel_env(action_mode=mode))


def test_motor_schema_crosses_the_funnel_without_collision(run_policy):
    # A capped episode (60 s: start, funnel and re-forming) with assertions, LunarLander style.
    env = usv.parallel_env(max_time=60.0)
    cap = env.config.simulation.guidance_steps + 1
    out = run_policy(env, MotorSchemaPolicy(env), seed=0, max_steps=cap)
    assert not env.agents, "the episode must end by truncation within the cap"
    metrics = out["infos"][-1]["usv_0"]["metrics"]
    assert metrics["collisions"] == 0
    assert metrics["formation_error_m"] < 1.0
    rnd = run_policy(env, RandomPolicy(env, seed=0), seed=0, max_steps=cap)
    assert metrics["return"] > rnd["infos"][-1]["usv_0"]["metrics"]["return"] + 100.0
