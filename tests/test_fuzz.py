"""Property tests over the config space and over action sequences, for the PettingZoo env and the batched env.

- Legal missions (drawn from the soak's :data:`~usv_formation_env.soak.CONFIG_SPACE`, every
  scenario) step without NaN or inf anywhere; a combination the env refuses raises
  :class:`ConfigError` naming a field.
- An illegal value of any config field (found by walking the config dataclasses, nested
  sections included) raises :class:`ConfigError` naming that field, through
  ``config_from_dict``, ``--set`` overrides and the env constructors alike.
- A bad action mid-episode (wrong shape, NaN, inf, outside the box, a wrong dtype, an
  unknown or missing agent) is rejected with a ``ValueError`` saying what is wrong, and
  leaves the env exactly as it was: the state, every random generator and the next
  observation equal those of a twin env that never saw the bad action.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import types
import typing

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import usv_formation_env as usv
from usv_formation_env.batched import BatchedFleetEnv
from usv_formation_env.config import ConfigError, FleetConfig, Obstacle, apply_overrides, config_from_dict
from usv_formation_env.scenarios import make_config
from usv_formation_env.soak import (
    ACTION_KINDS,
    CONFIG_SPACE,
    INFINITE_MEANS_NONE,
    Choice,
    Integers,
    Uniform,
    Vector,
    nonfinite_arrays,
    random_actions,
)

FUZZ = settings(
    max_examples=25,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

# --------------------------------------------------------------------------- legal missions step without NaN

_KEEP = object()  # the scenario's own value


def _dimension_strategy(dim) -> st.SearchStrategy:
    if dim.key == "simulation.duration":  # short episodes: the few steps below cross an episode end
        return st.floats(0.1, 1.0)
    if isinstance(dim, Choice):
        values = st.sampled_from(dim.values)
    elif isinstance(dim, Uniform):
        values = st.floats(dim.low, dim.high)
    elif isinstance(dim, Integers):
        values = st.integers(dim.low, dim.high)
    elif isinstance(dim, Vector):
        values = st.lists(st.floats(dim.low, dim.high), min_size=2, max_size=2)
    else:
        raise TypeError(f"no strategy for {dim!r}")
    return values if dim.p >= 1.0 and dim.group == "core" else st.just(_KEEP) | values


@st.composite
def legal_missions(draw) -> tuple[str, list[str]]:
    """A scenario and ``KEY=VALUE`` overrides drawn from the soak's config space."""
    values = {}
    for dim in CONFIG_SPACE:
        value = draw(_dimension_strategy(dim))
        if value is not _KEEP:
            values.update(dim.assign(value))
    scenario = values.pop("scenario")
    return scenario, [f"{key}={json.dumps(value)}" for key, value in values.items()]


def _build(mission: tuple[str, list[str]], build, seed: int):
    """The env ``build(config)`` of ``mission``, reset with ``seed``; a refusal must name a field, and is skipped."""
    scenario, overrides = mission
    try:
        env = build(apply_overrides(make_config(scenario), overrides))
        env.reset(seed=seed)
    except ConfigError as exc:
        assert re.search(r"[A-Za-z_]+\.[a-z_]+", str(exc)), f"the refusal names no field: {exc}"
        assume(False)
    return env


@FUZZ
@given(mission=legal_missions(), num_envs=st.integers(1, 3), seed=st.integers(0, 2**31 - 2), kinds=st.data())
def test_legal_missions_step_without_nan_in_the_batched_env(mission, num_envs, seed, kinds):
    env = _build(mission, lambda c: BatchedFleetEnv(c, num_envs=num_envs), seed)
    rng = np.random.default_rng(seed)
    for _ in range(8):
        kind = kinds.draw(st.sampled_from(ACTION_KINDS))
        obs, rewards, _, _, infos = env.step(random_actions(rng, env, kind))
        bad = [
            *nonfinite_arrays({"obs": obs, "rewards": rewards}, "step"),
            *nonfinite_arrays(infos, "infos"),
            *nonfinite_arrays(env.state(), "state"),
            *nonfinite_arrays(env.fleet_state, "fleet_state", INFINITE_MEANS_NONE),
        ]
        assert not bad, f"{mission}: non-finite {bad}"


@FUZZ
@given(mission=legal_missions(), seed=st.integers(0, 2**31 - 2))
def test_legal_missions_step_without_nan_in_the_pettingzoo_env(mission, seed):
    env = _build(mission, lambda c: usv.parallel_env(config=c), seed)
    rng = np.random.default_rng(seed)
    for _ in range(8):
        if not env.agents:
            observations, infos = env.reset()
            rewards = {}
        else:
            actions = {a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in env.agents}
            observations, rewards, _, _, infos = env.step(actions)
        bad = nonfinite_arrays({"obs": observations, "rewards": rewards, "infos": infos, "state": env.state()}, "step")
        assert not bad, f"{mission}: non-finite {bad}"


# --------------------------------------------------------------------------- illegal values name their field


def _leaf_fields(cls: type = FleetConfig, prefix: str = "") -> list[tuple[str, typing.Any]]:
    """(dotted path, resolved type) of every field of the config, nested config sections included."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            out.extend(_leaf_fields(kind, f"{prefix}{f.name}."))
        elif f.name != "world_sampler":  # a callable: checked in tests/env
            out.append((f"{prefix}{f.name}", kind))
    return out


LEAVES = _leaf_fields()
NOT_A_NUMBER = st.sampled_from([math.nan, math.inf, -math.inf, "abc", "", "1.5", [1.0, 2.0], {"x": 1.0}, True])


def _illegal_values(kind: typing.Any) -> st.SearchStrategy:
    """Values that no field of type ``kind`` may take."""
    args = typing.get_args(kind)
    origin = typing.get_origin(kind)
    optional = type(None) in args
    plain = [a for a in args if a is not type(None)] if origin in (typing.Union, types.UnionType) else [kind]
    if origin is typing.Literal:
        return st.text(max_size=12).filter(lambda s: s not in args) | st.sampled_from([None, 1, 2.5, ["velocity"]])
    if plain == [bool]:
        return st.sampled_from(["yes", 2, 1.5, [True]] + ([] if optional else [None]))
    if plain == [int]:
        return st.sampled_from([1.5, math.nan, "3", True, -(10**6)] + ([] if optional else [None]))
    if plain == [float]:
        return NOT_A_NUMBER if optional else NOT_A_NUMBER | st.just(None)
    if origin is tuple and args == (float, float):  # a (north, east) pair
        return st.sampled_from([[math.nan, 0.0], [0.0, math.inf], [1.0, 2.0, 3.0], [1.0], "ab", None, 5.0])
    if origin is tuple and len(args) == 3 and all(typing.get_origin(a) is tuple for a in args):  # a 3x3 matrix
        return st.sampled_from([[[1.0, 0.0], [0.0, 1.0]], "abc", None, [[math.nan] * 3] * 3])
    if origin is tuple and args == (Obstacle, Ellipsis):
        return st.sampled_from([[{"type": "blob"}], [{"type": "point", "position": [math.nan, 0.0]}], "abc", 5, [5]])
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis and args[0] in (int, float):
        return st.sampled_from([[math.nan], ["a"], [[1.0]], 5, None])
    if set(plain) == {int, typing.Literal["random"]}:  # a fault's vessel: an index, "random" or None
        return st.sampled_from(["sometimes", 1.5, -1, [0], True, math.nan])
    if set(plain) == {float, tuple[float, float]}:  # a fault's time: s, or a range [low, high]
        return st.sampled_from([math.nan, math.inf, "abc", [5.0, 1.0], [-1.0, 2.0], [1.0, 2.0, 3.0], None, -1.0, True])
    raise TypeError(f"no illegal values for {kind!r}: add them here")


def _nested(path: str, value: typing.Any) -> dict:
    *sections, name = path.split(".")
    data: dict = {name: value}
    for section in reversed(sections):
        data = {section: data}
    return data


def test_every_config_field_is_fuzzed():
    assert {path for path, _ in LEAVES} >= {"n_vessels", "current", "obstacles", "controller.max_yaw_moment", "env.action_mode"}
    for _, kind in LEAVES:
        _illegal_values(kind)  # raises for a field type without illegal values


@FUZZ
@given(data=st.data())
def test_illegal_values_raise_config_errors_naming_the_field(data):
    path, kind = data.draw(st.sampled_from(LEAVES))
    value = data.draw(_illegal_values(kind))
    name = path.split(".")[-1]
    with pytest.raises(ConfigError) as info:
        config_from_dict(_nested(path, value))
    assert name in str(info.value), f"{path}={value!r}: {info.value}"
    with pytest.raises(ConfigError, match=re.escape(name)):
        apply_overrides(make_config("paper2006"), [f"{path}={json.dumps(value)}"])
    with pytest.raises(ConfigError, match=re.escape(name)):
        usv.batched_env(num_envs=1, config=_nested(path, value))


@FUZZ
@given(leaf=st.sampled_from(LEAVES), junk=st.from_regex(r"[a-z][a-z_]{0,10}", fullmatch=True))
def test_unknown_keys_raise_config_errors_listing_the_allowed_ones(leaf, junk):
    section = ".".join(leaf[0].split(".")[:-1])
    known = {p.split(".")[-1] for p, _ in LEAVES if ".".join(p.split(".")[:-1]) == section} | {"world_sampler"}
    assume(junk not in known and not (section == "" and junk in {f.name for f in dataclasses.fields(FleetConfig)}))
    key = f"{section}.{junk}" if section else junk
    with pytest.raises(ConfigError, match=rf"unknown key\(s\) \['{junk}'\].*allowed keys"):
        config_from_dict(_nested(key, 1.0))


# --------------------------------------------------------------------------- bad actions change nothing

BAD_BATCH_ACTIONS = {
    "shape": (lambda a, idx: a[:, :-1] if a.shape[1] > 1 else a[..., :1], r"shape"),
    "nan": (lambda a, idx: _put(a, idx, np.nan), r"actions\[\d+, \d+\] = .* is not finite"),
    "inf": (lambda a, idx: _put(a, idx, -np.inf), r"actions\[\d+, \d+\] = .* is not finite"),
    "box": (lambda a, idx: _put(a, idx, 1.0 + 1e-6), r"actions\[\d+, \d+\] = .* outside the action space"),
    "bool": (lambda a, idx: a > 0, r"dtype bool"),
    "complex": (lambda a, idx: a.astype(complex), r"dtype complex"),
    "text": (lambda a, idx: a.astype(str), r"dtype <U"),
    "ragged": (lambda a, idx: [[[0.0]], [[0.0, 1.0]]], r"dtype object"),
}


def _put(actions: np.ndarray, index: tuple[int, int, int], value: float) -> np.ndarray:
    out = np.array(actions, dtype=np.float64)
    out[tuple(k % s for k, s in zip(index, out.shape))] = value
    return out


def _generators(env: BatchedFleetEnv) -> list[dict]:
    """The states of every random generator the env holds: its per-slot seed streams, its simulation's, its faults'."""
    found = []
    faults = env.fleet_state.faults
    for values in (*vars(env).values(), *vars(env.simulation).values(), () if faults is None else faults.rngs):
        items = values if isinstance(values, list | tuple) else [values]
        found.extend(g.bit_generator.state for g in items if isinstance(g, np.random.Generator))
    return found


def _assert_same(x, y) -> None:
    """``x`` and ``y`` are equal nested dicts, sequences, dataclasses and arrays (generators: by their states)."""
    if isinstance(x, dict):
        assert x.keys() == y.keys()
        for key in x:
            _assert_same(x[key], y[key])
    elif isinstance(x, list | tuple):
        assert len(x) == len(y)
        for u, v in zip(x, y):
            _assert_same(u, v)
    elif dataclasses.is_dataclass(x):
        for f in dataclasses.fields(x):
            _assert_same(getattr(x, f.name), getattr(y, f.name))
    elif isinstance(x, np.random.Generator):
        assert x.bit_generator.state == y.bit_generator.state
    else:
        np.testing.assert_array_equal(x, y)


def _same_env(a: BatchedFleetEnv, b: BatchedFleetEnv) -> None:
    """``a`` and ``b`` are in the same state: simulation state, bookkeeping, generators, observations."""
    _assert_same(a.fleet_state, b.fleet_state)
    for name in ("episode_steps", "episode_returns", "episode_seeds", "finished"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert _generators(a) == _generators(b) and _generators(a)
    np.testing.assert_array_equal(a.observations(), b.observations())
    np.testing.assert_array_equal(a.state(), b.state())


EVERY_FAULT = {
    "loss_vessel": "random",
    "loss_time": [0.0, 0.4],
    "actuator_vessel": "random",
    "actuator_time": [0.0, 0.4],
    "surge_limit_fraction": 0.3,
    "position_noise": 1.0,
    "velocity_noise": 0.2,
    "neighbour_delay_steps": 2,
    "neighbour_drop_probability": 0.3,
    "current_magnitude_std": 5.0,
    "current_direction_std": 0.3,
}
"""Every fault model on, striking within the 0.5 s episodes of the tests below."""

operations = st.lists(
    st.one_of(
        st.tuples(st.just("good"), st.sampled_from(ACTION_KINDS), st.integers(0, 2**32 - 1)),
        st.tuples(st.just("bad"), st.sampled_from(sorted(BAD_BATCH_ACTIONS)), st.tuples(*[st.integers(0, 63)] * 3)),
    ),
    min_size=1,
    max_size=14,
)


@FUZZ
@given(
    ops=operations,
    mode=st.sampled_from(["velocity", "residual", "thrust"]),
    frame=st.sampled_from(["ned", "heading"]),
    scenario=st.sampled_from(["paper2006", "random_current", "funnel", "funnel_faults"]),
    faults=st.booleans(),
    num_envs=st.integers(1, 3),
    seed=st.integers(0, 10**6),
)
def test_bad_actions_leave_the_batched_env_as_it_was(ops, mode, frame, scenario, faults, num_envs, seed):
    env = {"action_mode": mode, "action_frame": frame}
    config = make_config(scenario, max_time=0.5, config={"env": env, **({"faults": EVERY_FAULT} if faults else {})})
    seen, twin = (BatchedFleetEnv(config, num_envs=num_envs) for _ in range(2))
    seen.reset(seed=seed)
    twin.reset(seed=seed)
    for op, kind, arg in ops:
        if op == "good":
            actions = random_actions(np.random.default_rng(arg), seen, kind)
            _assert_same(seen.step(actions), twin.step(actions))
        else:
            make, match = BAD_BATCH_ACTIONS[kind]
            bad = make(np.zeros((num_envs, seen.n_vessels, 2), np.float32), arg)
            with pytest.raises(ValueError, match=match):
                seen.step(bad)
        _same_env(seen, twin)


BAD_AGENT_ACTIONS = {
    "shape": ([0.0, 0.0, 0.0], r"shape \(3,\)"),
    "scalar": (0.5, r"shape \(\)"),
    "nan": ([np.nan, 0.0], r"not finite"),
    "inf": ([0.0, np.inf], r"not finite"),
    "box": ([0.0, -1.0 - 1e-6], r"outside the action space"),
    "bool": ([True, False], r"dtype bool"),
    "text": (["a", "b"], r"dtype <U1"),
    "none": (None, r"dtype object"),
}


@FUZZ
@given(
    ops=st.lists(
        st.one_of(
            st.tuples(st.just("good"), st.integers(0, 2**32 - 1)),
            st.tuples(st.sampled_from(sorted(BAD_AGENT_ACTIONS)), st.integers(0, 63)),
            st.tuples(st.sampled_from(["unknown_agent", "missing_agent", "not_a_dict"]), st.integers(0, 63)),
        ),
        min_size=1,
        max_size=14,
    ),
    mode=st.sampled_from(["velocity", "residual", "thrust"]),
    faults=st.booleans(),
    seed=st.integers(0, 10**6),
)
def test_bad_actions_leave_the_pettingzoo_env_as_it_was(ops, mode, faults, seed):
    overrides = {
        "max_time": 0.5,
        "n_vessels": 4,
        "formation": {"size": 30.0},
        "config": {"faults": EVERY_FAULT} if faults else {},
    }
    seen, twin = (usv.parallel_env(action_mode=mode, **overrides) for _ in range(2))
    seen.reset(seed=seed)
    twin.reset(seed=seed)
    for op, arg in ops:
        if not seen.agents:  # the episode ended: both start the next one from their own seed streams
            _assert_same(seen.reset(), twin.reset())
        if op == "good":
            rng = np.random.default_rng(arg)
            actions = {a: rng.uniform(-1.0, 1.0, 2).astype(np.float32) for a in seen.agents}
            _assert_same(seen.step(actions), twin.step(actions))
        else:
            actions = {a: np.zeros(2, np.float32) for a in seen.agents}
            agent = seen.agents[arg % len(seen.agents)]
            if op == "unknown_agent":
                actions[f"usv_{len(seen.possible_agents) + arg}"] = np.zeros(2, np.float32)
                match = r"unknown or finished agent"
            elif op == "missing_agent":
                del actions[agent]
                match = rf"missing actions for agent\(s\) \['{agent}'\]"
            elif op == "not_a_dict":
                actions, match = list(actions.values()), r"must be a dict"
            else:
                actions[agent], match = BAD_AGENT_ACTIONS[op][0], rf"{agent}.*{BAD_AGENT_ACTIONS[op][1]}"
            with pytest.raises(ValueError, match=match):
                seen.step(actions)
        assert seen.agents == twin.agents
        _same_env(seen.batch, twin.batch)
