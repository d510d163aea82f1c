"""The soak (``usv-formation soak``): a short run passes, and each of its checks catches what it is for."""

import json
from dataclasses import replace

import numpy as np
import pytest

from usv_formation_env import batched
from usv_formation_env.cli import main
from usv_formation_env.config import ConfigError, apply_overrides
from usv_formation_env.scenarios import make_config
from usv_formation_env.soak import (
    ACTION_KINDS,
    CONFIG_SPACE,
    INFINITE_MEANS_NONE,
    Choice,
    SoakPlan,
    _memory_verdict,
    draw_mission,
    nonfinite_arrays,
    random_actions,
    run_soak,
    tour_length,
)

SHORT = SoakPlan(steps=160, num_envs=(1, 3), segment_steps=20, seed=5)


def test_the_command_runs_a_short_soak_and_writes_its_report(tmp_path, capsys):
    out = tmp_path / "soak.json"
    status = main(["soak", "--steps", "300", "--num-envs", "2", "3", "--segment-steps", "25", "--seed", "1", "--out", str(out)])
    printed = capsys.readouterr().out
    assert status == 0, printed
    report = json.loads(out.read_text())
    assert report["passed"] and all(report["checks"].values()) and report["failures"] == {}
    assert report["command"].startswith("usv-formation soak --steps 300 --seed 1 --num-envs 2 3 --segment-steps 25")
    assert report["totals"]["env_steps"] >= 300 and report["totals"]["vessel_steps"] > report["totals"]["env_steps"]
    assert report["throughput"]["env_steps_per_s"] > 0 and report["memory"]["samples"]
    assert (tmp_path / "soak.png").stat().st_size > 1000
    assert "finite     pass" in printed and "memory" in printed


@pytest.fixture(scope="module")
def short_report():
    return run_soak(SHORT)


def test_each_segment_records_a_mission_that_other_commands_reproduce(short_report):
    assert short_report["passed"], short_report["failures"]
    for segment in short_report["segments"]:
        config = apply_overrides(make_config(segment["scenario"]), segment["overrides"])
        assert config.n_vessels == segment["n_vessels"]
        assert segment["env_steps"] == segment["batched_steps"] * segment["num_envs"]


def test_a_soak_is_reproducible_from_its_seed(short_report):
    again = run_soak(SHORT)
    keys = ("scenario", "overrides", "num_envs", "seed", "episodes", "batched_steps")
    assert [{k: s[k] for k in keys} for s in short_report["segments"]] == [{k: s[k] for k in keys} for s in again["segments"]]
    assert short_report["episodes"] == again["episodes"] and short_report["totals"] == again["totals"]
    other = [draw_mission(np.random.default_rng(6), k).overrides for k in range(3)]
    assert other != [draw_mission(np.random.default_rng(5), k).overrides for k in range(3)]


def test_episodes_end_at_the_time_limit_and_restart():
    plan = replace(SHORT, steps=400, segment_steps=100, pinned=("simulation.duration=0.5", "env.collision_handling=penalize"))
    report = run_soak(plan)
    episodes = report["episodes"]
    assert report["checks"]["episodes"] and episodes["terminated"] == 0
    assert episodes["truncated"] > 0


def _corrupt_step(monkeypatch, corrupt):
    step = batched.BatchedFleetEnv.step

    def corrupted(self, actions):
        return corrupt(self, *step(self, actions))

    monkeypatch.setattr(batched.BatchedFleetEnv, "step", corrupted)


def test_a_nan_observation_fails_the_finite_check(monkeypatch, tmp_path):
    def nan_obs(env, obs, rewards, terminated, truncated, infos):
        obs = obs.copy()
        obs[0, 0, 0] = np.nan
        return obs, rewards, terminated, truncated, infos

    _corrupt_step(monkeypatch, nan_obs)
    assert main(["soak", "--steps", "40", "--num-envs", "2", "--segment-steps", "10", "--out", str(tmp_path / "r.json")]) == 1
    report = json.loads((tmp_path / "r.json").read_text())
    assert not report["passed"] and not report["checks"]["finite"] and report["checks"]["episodes"]
    assert report["failures"]["finite:step.obs"] == report["totals"]["batched_steps"]


def test_an_inf_in_the_infos_fails_the_finite_check(monkeypatch):
    def inf_cost(env, obs, rewards, terminated, truncated, infos):
        return obs, rewards, terminated, truncated, {**infos, "cost": np.full(env.num_envs, np.inf)}

    _corrupt_step(monkeypatch, inf_cost)
    report = run_soak(replace(SHORT, steps=20))
    assert set(report["failures"]) == {"finite:infos.cost"}


def test_an_episode_truncated_early_or_running_late_fails_the_episode_check(monkeypatch):
    def early(env, obs, rewards, terminated, truncated, infos):
        return obs, rewards, terminated, np.ones_like(truncated), infos

    _corrupt_step(monkeypatch, early)
    report = run_soak(replace(SHORT, steps=20))
    assert not report["checks"]["episodes"] and "episodes:truncated_early" in report["failures"]
    monkeypatch.undo()

    def never_done(env, obs, rewards, terminated, truncated, infos):
        return obs, rewards, np.zeros_like(terminated), np.zeros_like(truncated), infos

    _corrupt_step(monkeypatch, never_done)
    report = run_soak(replace(SHORT, steps=100, pinned=("simulation.duration=0.5",)))
    assert "episodes:done_mask" in report["failures"] and "episodes:time" in report["failures"]


def test_a_step_that_raises_is_a_finding_and_the_run_goes_on(monkeypatch):
    calls = []

    def raise_once(env, *result):
        calls.append(1)
        if len(calls) == 3:
            raise FloatingPointError("overflow in the physics")
        return result

    _corrupt_step(monkeypatch, raise_once)
    report = run_soak(replace(SHORT, steps=100))
    assert report["failures"] == {"exceptions": 1} and not report["passed"]
    assert "FloatingPointError: overflow in the physics" in report["examples"]["exceptions"][0]["error"]
    assert report["totals"]["env_steps"] >= 100


def test_the_memory_verdict():
    mib = 2**20
    flat = [(0, 100 * mib), (10, 200 * mib), (20, 203 * mib), (30, 204 * mib), (40, 202 * mib)]
    verdict = _memory_verdict(flat, warmup_steps=10, tolerance=0.05)
    assert verdict["passed"] and verdict["baseline_mb"] == 200 and verdict["growth"] == pytest.approx(0.02)
    growing = [*flat, (50, 211 * mib)]
    assert _memory_verdict(growing, warmup_steps=10, tolerance=0.05)["passed"] is False
    assert _memory_verdict(flat, warmup_steps=40, tolerance=0.05)["passed"] is None  # one reading after the warm-up


def test_the_tour_covers_every_value_of_the_code_path_choices():
    tour = tour_length()
    rng = np.random.default_rng(0)
    missions = [draw_mission(rng, segment) for segment in range(tour)]
    for dim in CONFIG_SPACE:
        if isinstance(dim, Choice) and dim.tour:
            keys = dim.key if isinstance(dim.key, tuple) else (dim.key,)
            seen = set()
            for mission in missions:
                values = dict(item.split("=", 1) for item in mission.overrides)
                seen.add(tuple(values[k] for k in keys))
            assert len(seen) == len(dim.values), dim.key


def test_pinned_fields_are_not_drawn():
    rng = np.random.default_rng(1)
    for segment in range(10):
        mission = draw_mission(rng, segment, pinned=("n_vessels=6", "env.action_mode=thrust"))
        assert mission.config.n_vessels == 6 and mission.config.env.action_mode == "thrust"
        assert not any(o.startswith("n_vessels=") for o in mission.overrides[:-2])


@pytest.mark.parametrize("kind", ACTION_KINDS)
def test_random_actions_are_legal(kind):
    env = batched.batched_env(num_envs=3, max_time=1.0)
    env.reset(seed=0)
    actions = random_actions(np.random.default_rng(0), env, kind)
    assert np.array_equal(env.check_actions(actions), np.asarray(actions, dtype=np.float32))
    with pytest.raises(ValueError, match="kind='gaussian'"):
        random_actions(np.random.default_rng(0), env, "gaussian")


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"steps": 0}, r"SoakPlan.steps=0 is invalid"),
        ({"seed": -1}, r"SoakPlan.seed=-1 is invalid"),
        ({"num_envs": ()}, r"SoakPlan.num_envs=\(\) is invalid"),
        ({"num_envs": (4, 0)}, r"SoakPlan.num_envs\[1\]=0 is invalid"),
        ({"faults": "sometimes"}, r"SoakPlan.faults='sometimes' is invalid"),
        ({"memory_tolerance": -0.1}, r"SoakPlan.memory_tolerance=-0.1 is invalid"),
        ({"warmup_fraction": float("nan")}, r"SoakPlan.warmup_fraction=nan is invalid"),
        ({"pinned": "n_vessels=4"}, r"SoakPlan.pinned='n_vessels=4' is invalid"),
    ],
)
def test_bad_plans_name_the_field(changes, match):
    with pytest.raises(ConfigError, match=match):
        SoakPlan(**{"steps": 10, **changes})


def test_bad_command_lines_exit_2(capsys):
    assert main(["soak", "--steps", "0"]) == 2
    assert main(["soak", "--steps", "10", "--set", "n_vesels=4"]) == 2
    assert "n_vesels" in capsys.readouterr().err


def test_nonfinite_arrays_names_each_array_and_allows_documented_infinities():
    tree = {"obs": np.zeros(3), "metrics": {"t": np.array([0.0, np.nan])}, "count": np.array([1, 2]), "flag": True}
    assert nonfinite_arrays(tree, "infos") == ["infos.metrics.t"]
    faults = {"faults": {"loss_time": np.array([np.inf, 3.0]), "tau_limit": np.array([np.inf, np.nan])}}
    assert nonfinite_arrays(faults, "fleet_state") == ["fleet_state.faults.loss_time", "fleet_state.faults.tau_limit"]
    assert nonfinite_arrays(faults, "fleet_state", INFINITE_MEANS_NONE) == ["fleet_state.faults.tau_limit"]
    minus = {"faults": {"loss_time": np.array([-np.inf])}}
    assert nonfinite_arrays(minus, "fleet_state", INFINITE_MEANS_NONE) == ["fleet_state.faults.loss_time"]


def test_a_time_budget_stops_the_run_and_fails_the_steps_check():
    report = run_soak(replace(SHORT, max_seconds=1e-9))
    assert report["checks"]["steps"] is False and not report["passed"]
    assert report["totals"]["env_steps"] < SHORT.steps
