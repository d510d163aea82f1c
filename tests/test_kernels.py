"""The compiled backend runs the same elementwise functions as numpy: one step must agree to round-off."""

import dataclasses

import numpy as np
import pytest

from usv_formation_env import FleetSimulation, make_config
from usv_formation_env.config import ConfigError, config_from_dict
from usv_formation_env.simulation import resolve_backend

pytest.importorskip("numba")

from usv_formation_env import kernels  # needs numba

OBSTACLES = [
    {"type": "segment", "start": (30.0, -20.0), "end": (35.0, 25.0)},
    {"type": "point", "position": (-10.0, 5.0)},
    {"type": "polygon", "vertices": [(0.0, 0.0), (8.0, 0.0), (8.0, 6.0), (0.0, 6.0)]},
    {"type": "polyline", "vertices": [(-30.0, -30.0), (-25.0, -10.0), (-28.0, 10.0)]},
]


def _pair(controller=None, **overrides):
    base = make_config("paper2006", obstacles=OBSTACLES, **overrides)
    if controller:
        base = config_from_dict({"controller": controller}, base=base)
    return [
        FleetSimulation(config_from_dict({"simulation": {"backend": b}}, base=base), batch_size=4) for b in ("numpy", "numba")
    ]


def _random_state(sim, rng):
    state = sim.reset([11, 12, 13, 14])
    eta = state.eta.copy()
    eta[..., :2] = rng.uniform(-40, 40, size=eta[..., :2].shape)
    eta[0, 0, :2] = (4.0, 3.0)  # inside the polygon
    nu = rng.normal(scale=[2.0, 0.5, 0.5], size=state.nu.shape)
    nu[1, :, 0] = -np.abs(nu[1, :, 0])  # moving astern
    ctrl = dataclasses.replace(state.controller, yaw_integral=rng.normal(size=state.controller.yaw_integral.shape))
    return dataclasses.replace(state, eta=eta, nu=nu, controller=ctrl)


@pytest.mark.parametrize(
    "controller",
    [None, {"surge_speed": "unsigned", "course_lead_gain": 0.0}, {"max_surge_force": 20.0, "max_yaw_moment": 3.0, "k_i1": 1.0}],
)
@pytest.mark.parametrize("thrust", [False, True])
def test_one_guidance_step_agrees(controller, thrust):
    rng = np.random.default_rng(3)
    numpy_sim, numba_sim = _pair(controller)
    state = _random_state(numpy_sim, rng)
    command = rng.normal(scale=5.0, size=(4, 8, 2))
    command[2, 3] = 0.0  # vanishing command: the held course is used
    step = "step_thrust" if thrust else "step"
    a, rec_a = getattr(numpy_sim, step)(state, command)
    b, rec_b = getattr(numba_sim, step)(state, command)
    for x, y in [(a.eta, b.eta), (a.nu, b.nu), (a.controller.surge_integral, b.controller.surge_integral),
                 (a.controller.yaw_integral, b.controller.yaw_integral), (a.controller.course_command, b.controller.course_command),
                 (rec_a.tau_mean_square, rec_b.tau_mean_square), (rec_a.min_vessel_distance, rec_b.min_vessel_distance),
                 (rec_a.min_obstacle_distance, rec_b.min_obstacle_distance)]:  # fmt: skip
        np.testing.assert_allclose(y, x, rtol=1e-11, atol=1e-11)
    assert rec_a.min_obstacle_distance[0, 0, 2] < 0.0  # signed distance inside the polygon


@pytest.mark.parametrize("threads", [1, 3])
def test_numba_mission_is_deterministic_and_independent_of_batch(threads, monkeypatch):
    """The parallel loops on one chunk and on three uneven ones (20 episodes; the tests run one numba thread, so the
    chunks are counted as if there were three threads, and run one after the other) give the serial loops' states."""
    monkeypatch.setattr(kernels.numba, "get_num_threads", lambda: threads)
    _, sim = _pair()
    big = FleetSimulation(sim.config, batch_size=20)  # runs on the parallel loop
    state_big = big.reset(list(range(20)))
    state = sim.reset([0, 1, 2, 3])
    for _ in range(30):
        state_big, _ = big.step(state_big, big.guidance(state_big).velocity)
        state, _ = sim.step(state, sim.guidance(state).velocity)
    assert np.array_equal(state_big.eta[:4], state.eta)


def test_backend_is_validated_and_resolved():
    with pytest.raises(ConfigError, match="backend"):
        config_from_dict({"simulation": {"backend": "cuda"}})
    assert resolve_backend("numpy") == "numpy"
    assert resolve_backend("auto") == "numba"


@pytest.mark.parametrize(
    "guidance",
    [
        {},
        {"projection": "augmented"},
        {"priority_rule": "literal"},
        {"activation": "set_based", "max_obstacle_tasks": 2},
        {"projection": "augmented", "priority_rule": "literal", "max_obstacle_tasks": 6},
    ],
)
def test_nsb_guidance_agrees(guidance):
    rng = np.random.default_rng(7)
    base = make_config("paper2006", obstacles=OBSTACLES, safe_distance=25.0)
    sims = [
        FleetSimulation(config_from_dict({"guidance": guidance, "simulation": {"backend": b}}, base=base), batch_size=4)
        for b in ("numpy", "numba")
    ]
    for trial in range(5):
        state = _random_state(sims[0], rng)
        if trial % 2:
            eta = state.eta.copy()
            eta[:, 1, :2] = eta[:, 0, :2] + rng.normal(scale=2.0, size=(4, 2))  # two vessels close together
            state = dataclasses.replace(state, eta=eta, time=np.full(4, 10.0 * trial))
        a, b = (sim.guidance(state) for sim in sims)
        np.testing.assert_allclose(b.velocity, a.velocity, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(b.barycenter_velocity, a.barycenter_velocity, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.formation_velocity, a.formation_velocity, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(b.obstacle_error, a.obstacle_error, rtol=1e-12, atol=1e-12)
        ta, tb = a.obstacle_tasks, b.obstacle_tasks
        assert ta.active.any()
        for name in ("active", "is_vessel", "source", "dropped"):
            assert np.array_equal(getattr(ta, name), getattr(tb, name)), name
        for name in ("distance", "r_hat", "point"):
            np.testing.assert_allclose(getattr(tb, name), getattr(ta, name), rtol=1e-12, atol=1e-12, err_msg=name)


def test_compiled_loop_caches_are_stamped_with_the_inlined_sources(tmp_path):
    """Loops are cached apart per compile option, and an edit of an inlined module (dynamics.py, ...) recompiles."""
    from usv_formation_env import kernels

    loops = ("_serial", "_parallel", "_nsb_serial", "_nsb_parallel", "_observation_serial", "_observation_parallel")
    caches = [getattr(kernels, name)._cache for name in (*loops, "_score_serial", "_score_parallel")]
    for cache in caches:
        assert cache._cache_file._source_stamp[1] == kernels.SOURCE_FINGERPRINT
    # A serial and a parallel version never share cache entries.
    assert len({cache._cache_file._index_path for cache in caches}) == len(caches)
    names = {path.name for path in kernels.INLINED_SOURCES}
    assert {"kernels.py", "dynamics.py", "control.py", "obstacles.py", "nsb.py", "observation.py"} <= names
    copies = []
    for k, path in enumerate(kernels.INLINED_SOURCES):
        copy = tmp_path / f"{k}_{path.name}"
        copy.write_bytes(path.read_bytes())
        copies.append(copy)
    assert kernels.source_fingerprint(copies) == kernels.SOURCE_FINGERPRINT
    dynamics_copy = next(c for c in copies if c.name.endswith("_dynamics.py"))
    dynamics_copy.write_bytes(dynamics_copy.read_bytes() + b"# edited\n")
    assert kernels.source_fingerprint(copies) != kernels.SOURCE_FINGERPRINT
