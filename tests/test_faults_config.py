"""FaultConfig: every fault is off by default, reachable by --set, and rejects bad values naming the field."""

from __future__ import annotations

import pytest

from usv_formation_env.config import ConfigError, FaultConfig, FleetConfig, apply_overrides, config_from_dict, config_to_dict
from usv_formation_env.scenarios import make_config


def test_every_fault_is_off_by_default() -> None:
    faults = FleetConfig().faults
    assert faults == FaultConfig()
    assert not (faults.vessel_loss or faults.actuator_degradation or faults.degraded_sensing or faults.varying_current)
    assert not faults.active


@pytest.mark.parametrize(
    "override, flag",
    [
        ("faults.loss_vessel=2", "vessel_loss"),
        ('faults.loss_vessel="random"', "vessel_loss"),
        ("faults.actuator_vessel=0", "actuator_degradation"),
        ("faults.position_noise=0.5", "degraded_sensing"),
        ("faults.velocity_noise=0.1", "degraded_sensing"),
        ("faults.neighbour_delay_steps=3", "degraded_sensing"),
        ("faults.neighbour_drop_probability=0.2", "degraded_sensing"),
        ("faults.current_magnitude_std=5", "varying_current"),
        ("faults.current_direction_std=0.2", "varying_current"),
    ],
)
def test_each_fault_switches_on_through_set(override: str, flag: str) -> None:
    config = apply_overrides(make_config("paper2006"), [override])
    assert getattr(config.faults, flag)
    assert config.faults.active
    assert config_from_dict(config_to_dict(config)) == config


def test_a_loss_with_zero_probability_is_off() -> None:
    assert not FaultConfig(loss_vessel=1, loss_probability=0.0).vessel_loss


def test_time_ranges_become_tuples_and_survive_a_round_trip() -> None:
    config = apply_overrides(make_config("paper2006"), ["faults.loss_time=[10, 20]", "faults.actuator_time=5"])
    assert config.faults.loss_time == (10.0, 20.0)
    assert config.faults.actuator_time == 5.0
    assert config_from_dict(config_to_dict(config)) == config


BAD = [
    ("loss_vessel", -1),
    ("loss_vessel", "first"),
    ("loss_vessel", True),
    ("loss_vessel", 1.5),
    ("loss_time", -1.0),
    ("loss_time", [20.0, 10.0]),
    ("loss_time", [1.0, 2.0, 3.0]),
    ("loss_time", float("nan")),
    ("loss_time", "soon"),
    ("loss_probability", 1.5),
    ("loss_probability", -0.1),
    ("actuator_vessel", "x"),
    ("actuator_time", float("inf")),
    ("actuator_probability", 2.0),
    ("surge_limit_fraction", 1.1),
    ("yaw_limit_fraction", -0.5),
    ("position_noise", -1.0),
    ("velocity_noise", float("nan")),
    ("neighbour_delay_steps", -1),
    ("neighbour_delay_steps", 1.5),
    ("neighbour_drop_probability", 1.0),
    ("current_magnitude_std", -2.0),
    ("current_direction_std", "a lot"),
    ("current_time_constant", 0.0),
]


@pytest.mark.parametrize("name, value", BAD)
def test_bad_values_raise_naming_the_field(name: str, value) -> None:
    with pytest.raises(ConfigError, match=f"FaultConfig.{name}="):
        FaultConfig(**{name: value})
    with pytest.raises(ConfigError, match=name):
        config_from_dict({"faults": {name: value}})


@pytest.mark.parametrize("name", ["loss_vessel", "actuator_vessel"])
def test_a_vessel_index_beyond_the_fleet_is_rejected(name: str) -> None:
    with pytest.raises(ConfigError, match=f"faults.{name}=8"):
        config_from_dict({"faults": {name: 8}})
    assert getattr(config_from_dict({"n_vessels": 9, "faults": {name: 8}}).faults, name) == 8


def test_unknown_fault_keys_are_rejected() -> None:
    with pytest.raises(ConfigError, match="unknown key"):
        apply_overrides(make_config("paper2006"), ["faults.vessel_lost=1"])
