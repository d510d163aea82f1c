"""Configuration: frozen dataclasses whose errors name the bad field; dict loading rejects unknown keys.

The bounds: extreme but finite values are ConfigErrors naming the field, and the stability bounds are where the
simulation really diverges (the sampled controller loops against the controller and the RK4 integrator themselves).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usv_formation_env.config import (
    MAX_LENGTH,
    MAX_SUBSTEPS,
    ConfigError,
    ControllerConfig,
    FleetConfig,
    FormationConfig,
    GuidanceConfig,
    PathConfig,
    PolygonObstacle,
    SegmentObstacle,
    SimulationConfig,
    VesselConfig,
    apply_overrides,
    config_from_dict,
    config_to_dict,
    obstacle_from_dict,
    sampled_loop_radii,
)
from usv_formation_env.control import initial_controller_state, maneuvering_control
from usv_formation_env.dynamics import VesselModel, rk4_step
from usv_formation_env.scenarios import SCENARIOS, make_config
from usv_formation_env.simulation import FleetSimulation

PAPER_M = ((25.8, 0.0, 0.0), (0.0, 33.8, 1.01), (0.0, 1.01, 2.76))


def test_defaults_are_the_papers_values() -> None:
    config = FleetConfig()
    assert config.n_vessels == 8
    assert config.current == (-10.0, -30.0)
    assert config.vessel.mass_matrix == PAPER_M
    assert config.vessel.damping_matrix == ((2.0, 0.0, 0.0), (0.0, 7.0, 0.1), (0.0, 0.1, 0.5))
    assert (config.controller.k_p1, config.controller.k_i1) == (40.0, 0.0)
    assert config.guidance.safe_distance == 15.0
    assert config.guidance.projection == "sequential"
    assert (config.path.start, config.path.goal, config.path.duration) == ((0.0, 0.0), (200.0, 0.0), 80.0)
    assert (config.formation.shape, config.formation.size) == ("circle", 40.0)


def test_configs_are_frozen_and_keyword_only() -> None:
    config = FleetConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.n_vessels = 3  # type: ignore[misc]
    with pytest.raises(TypeError):
        VesselConfig(PAPER_M)  # type: ignore[misc]


def _with_entry(matrix, row: int, col: int, value: float):
    rows = [list(r) for r in matrix]
    rows[row][col] = value
    return tuple(tuple(r) for r in rows)


BAD_VALUES = [
    # (factory, field name that the message must name)
    (lambda: VesselConfig(mass_matrix=_with_entry(PAPER_M, 0, 0, 0.0)), "mass_matrix"),
    (lambda: VesselConfig(mass_matrix=_with_entry(PAPER_M, 0, 0, -25.8)), "mass_matrix"),
    (lambda: VesselConfig(mass_matrix=_with_entry(PAPER_M, 2, 2, -1.0)), "mass_matrix"),
    (lambda: VesselConfig(mass_matrix=((1.0, 0.0), (0.0, 1.0))), "mass_matrix"),
    (lambda: VesselConfig(mass_matrix=_with_entry(PAPER_M, 0, 1, 1.0)), "mass_matrix"),
    (
        lambda: VesselConfig(damping_matrix=_with_entry(((2.0, 0.0, 0.0), (0.0, 7.0, 0.1), (0.0, 0.1, 0.5)), 0, 0, -2.0)),
        "damping_matrix",
    ),
    (lambda: VesselConfig(hull_radius=-1.0), "hull_radius"),
    (lambda: VesselConfig(hull_radius=0.0), "hull_radius"),
    (lambda: VesselConfig(hull_radius=float("nan")), "hull_radius"),
    (lambda: SimulationConfig(dt=0.0), "dt"),
    (lambda: SimulationConfig(dt=-0.01), "dt"),
    (lambda: SimulationConfig(dt=0.01, control_dt=0.015), "control_dt"),
    (lambda: SimulationConfig(dt=0.01, control_dt=0.005), "control_dt"),
    (lambda: SimulationConfig(control_dt=0.02, guidance_dt=0.05), "guidance_dt"),
    (lambda: SimulationConfig(duration=0.0), "duration"),
    (lambda: FleetConfig(n_vessels=1), "n_vessels"),
    (lambda: FleetConfig(n_vessels=0), "n_vessels"),
    (lambda: FleetConfig(n_vessels=2.5), "n_vessels"),
    (lambda: FleetConfig(n_vessels=True), "n_vessels"),
    (lambda: FleetConfig(current=(1.0, 2.0, 3.0)), "current"),
    (lambda: FleetConfig(obstacles=({"type": "point", "position": (0, 0)},)), "obstacles[0]"),
    (lambda: FleetConfig(vessel={"hull_radius": 1.0}), "vessel"),
    (lambda: GuidanceConfig(projection="foo"), "projection"),
    (lambda: GuidanceConfig(priority_rule="closest"), "priority_rule"),
    (lambda: GuidanceConfig(activation="always"), "activation"),
    (lambda: GuidanceConfig(safe_distance=-15.0), "safe_distance"),
    (lambda: GuidanceConfig(lambda_o=0.0), "lambda_o"),
    (lambda: GuidanceConfig(max_obstacle_tasks=0), "max_obstacle_tasks"),
    (lambda: GuidanceConfig(reassign_hysteresis=1.0), "reassign_hysteresis"),
    (lambda: ControllerConfig(k_p1=0.0), "k_p1"),
    (lambda: ControllerConfig(k_d3=-0.5), "k_d3"),
    (lambda: ControllerConfig(surge_speed="absolute"), "surge_speed"),
    (lambda: ControllerConfig(max_surge_force=-1.0), "max_surge_force"),
    (lambda: FormationConfig(shape="square"), "shape"),
    (lambda: FormationConfig(size=0.0), "size"),
    (lambda: PathConfig(duration=-80.0), "duration"),
    (lambda: PathConfig(goal=(float("inf"), 0.0)), "goal"),
]


@pytest.mark.parametrize(("factory", "field_name"), BAD_VALUES, ids=[f"{i}-{f}" for i, (_, f) in enumerate(BAD_VALUES)])
def test_bad_values_are_rejected_naming_the_field(factory, field_name: str) -> None:
    with pytest.raises(ConfigError) as info:
        factory()
    message = str(info.value)
    assert f"{field_name}=" in message or f"{field_name} " in message or f".{field_name}" in message, message


def test_error_message_names_owner_value_and_rule() -> None:
    with pytest.raises(
        ConfigError, match=r"GuidanceConfig\.projection='foo' is invalid: must be one of \['sequential', 'augmented'\]"
    ):
        GuidanceConfig(projection="foo")
    with pytest.raises(ConfigError, match=r"SimulationConfig\.control_dt=0\.015 .*whole multiple.*dt=0\.01"):
        SimulationConfig(dt=0.01, control_dt=0.015)


def test_config_error_is_a_value_error() -> None:
    assert issubclass(ConfigError, ValueError)


@pytest.mark.parametrize(
    ("data", "unknown"),
    [
        ({"n_vesels": 8}, "n_vesels"),
        ({"vessel": {"mass": 25.8}}, "mass"),
        ({"guidance": {"projection": "augmented", "lambda": 1.0}}, "lambda"),
        ({"simulation": {"step": 0.01}}, "step"),
    ],
)
def test_config_from_dict_rejects_unknown_keys(data: dict, unknown: str) -> None:
    with pytest.raises(ConfigError, match=rf"unknown key\(s\) \['{unknown}'\].*allowed keys"):
        config_from_dict(data)


def test_config_from_dict_updates_only_the_named_keys_and_round_trips() -> None:
    config = config_from_dict({"guidance": {"projection": "augmented"}, "n_vessels": 5})
    assert config.guidance.projection == "augmented"
    assert config.guidance.safe_distance == 15.0
    assert config.n_vessels == 5
    original = make_config("paper2006")
    assert config_from_dict(config_to_dict(original)) == original


def test_config_from_dict_validates_values() -> None:
    with pytest.raises(ConfigError, match="projection='foo'"):
        config_from_dict({"guidance": {"projection": "foo"}})
    with pytest.raises(ConfigError, match="hull_radius"):
        config_from_dict({"vessel": {"hull_radius": -0.5}})


def test_make_config_rejects_unknown_scenarios_listing_the_known_ones() -> None:
    assert "paper2006" in SCENARIOS
    with pytest.raises(ConfigError) as info:
        make_config("paper2007")
    message = str(info.value)
    assert "'paper2007'" in message
    for name in SCENARIOS:
        assert name in message


def test_make_config_rejects_unknown_overrides() -> None:
    with pytest.raises(ConfigError, match=r"unknown override\(s\) \['vessels'\]"):
        make_config("paper2006", vessels=4)
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['radius'\] in override formation"):
        make_config("paper2006", formation={"radius": 30.0})


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        ({"type": "circle", "position": (0, 0)}, r"type='circle' is invalid.*point.*polygon"),
        ({"position": (0, 0)}, r"'type' key"),
        ("segment", r"'type' key"),
        ({"type": "point"}, r"position"),
        ({"type": "point", "position": (0, 0), "radius": 3.0}, r"unknown key\(s\) \['radius'\]"),
        ({"type": "point", "position": (0, float("nan"))}, r"position"),
        ({"type": "point", "position": (0, 1, 2)}, r"position"),
        ({"type": "segment", "start": (0, 0)}, r"end"),
        ({"type": "segment", "start": (1, 1), "end": (1, 1)}, r"end=.*must differ from start"),
        ({"type": "polyline", "vertices": [(0, 0)]}, r"vertices_ne.*at least 2"),
        ({"type": "polygon", "vertices": [(0, 0), (1, 0)]}, r"vertices_ne.*at least 3"),
        ({"type": "polygon", "vertices": [(0, 0), (2, 0), (1, 0.5), (2, 2), (0, 2)]}, r"vertices_ne.*convex"),
        ({"type": "polygon", "points": [(0, 0), (1, 0), (0, 1)]}, r"'vertices'"),
        ({"type": "polygon", "vertices": 5}, r"vertices"),
    ],
)
def test_bad_obstacle_dicts_are_rejected(data, pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern):
        obstacle_from_dict(data)


def test_obstacle_errors_name_their_position_in_the_config() -> None:
    with pytest.raises(ConfigError, match=r"config\.obstacles\[1\]\.type='wall'"):
        config_from_dict({"obstacles": [{"type": "point", "position": (0, 0)}, {"type": "wall"}]})
    with pytest.raises(ConfigError, match=r"obstacles\[0\]"):
        make_config("paper2006", obstacles=[{"type": "segment", "start": (0, 0)}])


def test_good_obstacle_dicts_build_the_right_types() -> None:
    seg = obstacle_from_dict({"type": "segment", "start": [0, 0], "end": [10, 5]})
    assert seg == SegmentObstacle(start=(0.0, 0.0), end=(10.0, 5.0))
    poly = obstacle_from_dict({"type": "polygon", "vertices": [[0, 0], [1, 0], [0, 1]]})
    assert isinstance(poly, PolygonObstacle)
    assert obstacle_from_dict(seg) is seg


def test_apply_overrides_sets_dotted_fields_and_names_bad_keys() -> None:
    base = make_config("paper2006")
    config = apply_overrides(base, ["n_vessels=5", "guidance.activation=set_based", "current=[1, 2]", "env.action_mode=thrust"])
    assert (config.n_vessels, config.guidance.activation, config.current) == (5, "set_based", (1.0, 2.0))
    assert config.env.action_mode == "thrust" and config.guidance.safe_distance == base.guidance.safe_distance
    assert apply_overrides(base, ()) is base
    for bad, pattern in [
        ("guidance.bogus=1", r"unknown key\(s\) \['bogus'\] in config.guidance"),
        ("bogus=1", r"unknown key\(s\) \['bogus'\] in config"),
        ("=1", "KEY=VALUE"),
        ("guidance..activation=x", "KEY=VALUE"),
        ("n_vessels=1", "n_vessels=1 is invalid"),
    ]:
        with pytest.raises(ConfigError, match=pattern):
            apply_overrides(base, [bad])
    with pytest.raises(ConfigError, match="conflicts"):
        apply_overrides(base, ["guidance=1", "guidance.activation=set_based"])
    with pytest.raises(ConfigError, match="sequence of KEY=VALUE strings"):
        apply_overrides(base, "n_vessels=5")


def test_the_cli_uses_the_library_apply_overrides() -> None:
    from usv_formation_env import cli

    assert cli.apply_overrides is apply_overrides


def test_world_sampler_round_trips_through_plain_data() -> None:
    for name in SCENARIOS:
        config = make_config(name, n_vessels=5)
        data = config_to_dict(config)
        assert (data["world_sampler"] is None) == (config.world_sampler is None)
        assert config_from_dict(data) == config


# --------------------------------------------------------------------------- bounds
def _fleet(**parts) -> FleetConfig:
    return FleetConfig(**parts)


EXTREMES = [
    (lambda: _fleet(controller=ControllerConfig(k_p1=1e300)), "controller.k_p1"),
    (lambda: _fleet(controller=ControllerConfig(k_p3=1e300)), "controller.k_p3"),
    (lambda: _fleet(controller=ControllerConfig(k_d3=1e300)), "controller.k_d3"),
    (lambda: _fleet(guidance=GuidanceConfig(lambda_b=1e300)), "guidance.lambda_b"),
    (lambda: _fleet(guidance=GuidanceConfig(lambda_f=20.0)), "guidance.lambda_f"),
    (lambda: _fleet(guidance=GuidanceConfig(lambda_o=1e300)), "guidance.lambda_o"),
    (
        lambda: _fleet(simulation=SimulationConfig(dt=1e300, control_dt=1e300, guidance_dt=1e300, duration=1e301)),
        "controller.k_p1",
    ),
    (lambda: SimulationConfig(guidance_dt=1e300), "SimulationConfig.control_dt"),
    (lambda: SimulationConfig(dt=1e-300), "SimulationConfig.dt"),
    (lambda: SimulationConfig(dt=5e-324), "SimulationConfig.dt"),
    (lambda: SimulationConfig(control_dt=1e-300, dt=1e-300), "SimulationConfig.control_dt"),
    (lambda: SimulationConfig(duration=1e300), "SimulationConfig.duration"),
    (lambda: SimulationConfig(duration=1e300, dt=1e-10, control_dt=1e-10, guidance_dt=1e-10), "SimulationConfig.duration"),
    (lambda: SimulationConfig(duration=1e-300), "SimulationConfig.duration"),
    (lambda: FormationConfig(size=1e300), "FormationConfig.size"),
    (lambda: PathConfig(goal=(1e300, 0.0)), "PathConfig.goal"),
    (lambda: VesselConfig(hull_radius=2 * MAX_LENGTH), "VesselConfig.hull_radius"),
    (lambda: GuidanceConfig(safe_distance=1e300), "GuidanceConfig.safe_distance"),
]


@pytest.mark.parametrize(("build", "field"), EXTREMES)
def test_extreme_finite_values_are_config_errors_naming_the_field(build, field) -> None:
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        build()


def test_the_substep_bound_is_inclusive() -> None:
    SimulationConfig(dt=0.5 / MAX_SUBSTEPS, control_dt=0.5, guidance_dt=0.5)
    with pytest.raises(ConfigError, match=r"SimulationConfig\.dt"):
        SimulationConfig(dt=0.5 / (MAX_SUBSTEPS + 1), control_dt=0.5, guidance_dt=0.5)


def test_every_scenario_is_well_inside_the_bounds() -> None:
    for name in SCENARIOS:
        config = make_config(name)
        sim = config.simulation
        radii = sampled_loop_radii(
            config.vessel.mass_matrix,
            config.vessel.damping_matrix,
            (config.controller.k_p1, config.controller.k_p3, config.controller.k_d3),
            sim.dt,
            sim.physics_steps_per_control,
        )
        assert max(radii) < 1.0, name
        assert max(config.guidance.lambda_b, config.guidance.lambda_f, config.guidance.lambda_o) * sim.guidance_dt < 1.0


def _critical(gain: str, control_dt: float) -> float:
    """The gain at which its loop's radius crosses 1, by bisection (the others at their defaults)."""
    base = ControllerConfig()
    vessel = VesselConfig()
    index = {"k_p1": 0, "k_d3": 2}[gain]
    low, high = 1.0, 1e7
    for _ in range(80):
        mid = np.sqrt(low * high)
        gains = [base.k_p1, 0.0, base.k_d3]
        gains[index] = mid
        radius = sampled_loop_radii(vessel.mass_matrix, vessel.damping_matrix, tuple(gains), control_dt, 1)
        loop = radius[0] if gain == "k_p1" else radius[2]
        low, high = (mid, high) if loop < 1.0 else (low, mid)
    return low


def _rest_perturbation_growth(controller: ControllerConfig, control_dt: float, start: np.ndarray, steps: int = 400) -> float:
    """|nu| after ``steps`` control steps over |nu| at the start: the real controller and RK4, one vessel from rest."""
    model = VesselModel.from_config(VesselConfig())
    eta = np.zeros((1, 1, 3))
    nu = start.reshape(1, 1, 3).copy()
    state = initial_controller_state(eta)
    command = np.zeros((1, 1, 2))
    current = np.zeros((1, 2))
    for _ in range(steps):
        tau, state = maneuvering_control(controller, eta, nu, command, state, control_dt)
        eta, nu = rk4_step(model, eta, nu, tau, current, control_dt)
    return float(np.linalg.norm(nu) / np.linalg.norm(start))


@pytest.mark.parametrize("control_dt", [0.01, 0.1])
def test_the_surge_bound_is_where_the_real_loop_diverges(control_dt) -> None:
    critical = _critical("k_p1", control_dt)
    start = np.array([1e-4, 0.0, 0.0])  # below the course threshold: the heading loop is quiet
    assert _rest_perturbation_growth(ControllerConfig(k_p1=0.97 * critical), control_dt, start) < 1.0
    assert _rest_perturbation_growth(ControllerConfig(k_p1=1.03 * critical), control_dt, start) > 1e3
    steps = SimulationConfig(dt=control_dt, control_dt=control_dt, guidance_dt=control_dt)
    FleetConfig(controller=ControllerConfig(k_p1=0.97 * critical), simulation=steps)
    with pytest.raises(ConfigError, match=r"controller\.k_p1"):
        FleetConfig(controller=ControllerConfig(k_p1=1.03 * critical), simulation=steps)


def test_the_yaw_rate_bound_is_where_the_real_loop_diverges() -> None:
    control_dt = 0.1
    critical = _critical("k_d3", control_dt)
    start = np.array([0.0, 0.0, 1e-5])
    quiet = {"k_p3": 1e-9, "k_i3": 0.0}
    assert _rest_perturbation_growth(ControllerConfig(k_d3=0.97 * critical, **quiet), control_dt, start) < 1.0
    assert _rest_perturbation_growth(ControllerConfig(k_d3=1.03 * critical, **quiet), control_dt, start) > 1e3
    steps = SimulationConfig(dt=control_dt, control_dt=control_dt, guidance_dt=control_dt)
    with pytest.raises(ConfigError, match=r"controller\.k_d3"):
        FleetConfig(controller=ControllerConfig(k_d3=1.03 * critical), simulation=steps)


def test_a_limited_actuator_admits_any_gain_and_stays_finite() -> None:
    controller = ControllerConfig(k_p1=1e12, k_p3=1e12, k_d3=1e12, max_surge_force=100.0, max_yaw_moment=20.0)
    config = dataclasses.replace(make_config("paper2006"), controller=controller)
    sim = FleetSimulation(config)
    state = sim.reset(0)
    for _ in range(30):
        state, _ = sim.step(state, sim.guidance(state).velocity)
    assert np.all(np.isfinite(state.eta)) and np.all(np.isfinite(state.nu))
