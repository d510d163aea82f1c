"""Configuration: frozen dataclasses whose errors name the bad field; dict loading rejects unknown keys."""

from __future__ import annotations

import dataclasses

import pytest

from usv_formation_env.config import (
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
)
from usv_formation_env.scenarios import SCENARIOS, make_config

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
