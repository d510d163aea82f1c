"""The compiled observation and reward kernels run the same elementwise functions as numpy: they agree to round-off."""

import dataclasses

import numpy as np
import pytest

from usv_formation_env import FleetSimulation, make_config
from usv_formation_env.config import config_from_dict
from usv_formation_env.metrics import EpisodeTally
from usv_formation_env.observation import observation_layout
from usv_formation_env.reward import REWARD_TERMS

pytest.importorskip("numba")

OBSTACLES = [
    {"type": "segment", "start": (30.0, -20.0), "end": (35.0, 25.0)},
    {"type": "point", "position": (-10.0, 5.0)},
    {"type": "polygon", "vertices": [(0.0, 0.0), (8.0, 0.0), (8.0, 6.0), (0.0, 6.0)]},
    {"type": "polyline", "vertices": [(-30.0, -30.0), (-25.0, -10.0), (-28.0, 10.0)]},
]


def _pair(batch, **env):
    base = make_config("paper2006", obstacles=OBSTACLES, config={"env": env})
    sims = [
        FleetSimulation(config_from_dict({"simulation": {"backend": b}}, base=base), batch_size=batch) for b in ("numpy", "numba")
    ]
    # Episode 1 holds only two of the obstacles (padding slots are invalid).
    world = sims[0].world
    valid = world.obstacles.valid.copy()
    valid[1, 2:] = False
    world = dataclasses.replace(world, obstacles=dataclasses.replace(world.obstacles, valid=valid))
    return [FleetSimulation(s.config, world=world) for s in sims]


def _observations(sim, layout, state, nsb=None):
    sigma_bd, sigma_dot_bd = sim.barycenter_reference(state.time)
    return sim.backend.observations(layout, state, sigma_bd, sigma_dot_bd, sim.world.obstacles, nsb)


def _random_state(sim, rng):
    state = sim.reset(list(range(sim.batch_size)))
    eta = state.eta.copy()
    eta[..., :2] = rng.uniform(-40, 40, size=eta[..., :2].shape)
    eta[0, 0, :2] = (4.0, 3.0)  # inside the polygon
    eta[0, 1, :2] = eta[0, 2, :2] + 1.0  # two vessels in contact
    eta[-1, 3, :2] = (-10.0, 5.3)  # touching the point obstacle
    nu = rng.normal(scale=[2.0, 0.5, 0.5], size=state.nu.shape)
    return dataclasses.replace(state, eta=eta, nu=nu, time=rng.uniform(0, 100, size=state.time.shape))


@pytest.mark.parametrize(
    "env", [{}, {"k_nearest_vessels": 9, "k_nearest_obstacles": 6}, {"k_nearest_vessels": 0, "k_nearest_obstacles": 0}]
)
@pytest.mark.parametrize("batch", [3, 20])  # serial and multi-threaded kernels
def test_observations_agree(env, batch):
    rng = np.random.default_rng(0)
    numpy_sim, numba_sim = _pair(batch, **env)
    state = _random_state(numpy_sim, rng)
    for include_nsb in (False, True):
        layout = observation_layout(numpy_sim.config.env, include_nsb=include_nsb)
        nsb = rng.normal(scale=30.0, size=(batch, 8, 2)) if include_nsb else None
        a, b = (_observations(sim, layout, state, nsb) for sim in (numpy_sim, numba_sim))
        assert a.dtype == b.dtype == np.float32 and a.shape == b.shape == (batch, 8, layout.size)
        np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-5)
        present = [k for k, name in enumerate(layout.names) if name.endswith("_present")]
        assert np.array_equal(a[..., present], b[..., present])


def test_observations_without_obstacles_agree():
    base = make_config("paper2006", obstacles=[])
    sims = [
        FleetSimulation(config_from_dict({"simulation": {"backend": b}}, base=base), batch_size=2) for b in ("numpy", "numba")
    ]
    state = _random_state(sims[0], np.random.default_rng(1))
    layout = observation_layout(base.env, include_nsb=False)
    a, b = (_observations(s, layout, state) for s in sims)
    np.testing.assert_allclose(b, a, rtol=1e-6, atol=1e-5)


@pytest.mark.parametrize("batch", [3, 20])
def test_reward_and_tally_agree(batch):
    rng = np.random.default_rng(2)
    numpy_sim, numba_sim = _pair(batch)
    state = _random_state(numpy_sim, rng)
    command = rng.normal(scale=5.0, size=(batch, 8, 2))
    new_state, record = numpy_sim.step(state, command)
    sigma_bd = numpy_sim.barycenter_reference(new_state.time)[0]
    tally = EpisodeTally.empty(batch, 8, numpy_sim.world.obstacles.num_obstacles)
    for _ in range(3):  # the second and third calls see the contacts of the previous one
        out_a, tally_a = numpy_sim.backend.score(new_state, record, sigma_bd, tally)
        out_b, tally_b = numba_sim.backend.score(new_state, record, sigma_bd, tally)
        assert out_a.contacts.sum() > 0
        for name in (
            "reward",
            "cost",
            "formation_error_m",
            "barycenter_error_m",
            "clearance_m",
            "clearance_violation",
            "control_effort",
        ):
            np.testing.assert_allclose(getattr(out_b, name), getattr(out_a, name), rtol=1e-12, atol=1e-12, err_msg=name)
        for name in REWARD_TERMS:
            np.testing.assert_allclose(out_b.terms[name], out_a.terms[name], rtol=1e-12, atol=1e-12, err_msg=name)
        assert np.array_equal(out_a.vessel_contact, out_b.vessel_contact)
        assert np.array_equal(out_a.obstacle_contact, out_b.obstacle_contact)
        for field in dataclasses.fields(EpisodeTally):
            np.testing.assert_allclose(getattr(tally_b, field.name), getattr(tally_a, field.name), rtol=1e-12, err_msg=field.name)
        tally = tally_a
