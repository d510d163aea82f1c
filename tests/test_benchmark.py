"""The benchmark harness: one fresh process per sample, interleaved, against this tree or another checkout.

Most tests run the harness against small fake checkouts (a stand-in ``usv_formation_env``
and ``baselines`` written to a temporary directory) so that a worker process costs a
fraction of a second; one runs this tree's real envs end to end on a tiny plan.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from usv_formation_env import benchmark
from usv_formation_env.benchmark import BenchmarkError, BenchmarkPlan, collect, measurements, schedule
from usv_formation_env.cli import main
from usv_formation_env.config import ConfigError

TINY = BenchmarkPlan(batch_sizes=(3,), vessel_counts=(), repeats=3, seconds_per_repeat=0.001, competitors=False)

FAKE_PACKAGE = """
import os
import time
from pathlib import Path

import numpy as np

TREE = Path(__file__).resolve().parents[1].name
DELAY = DELAY_S


def _log(text):
    with open(os.environ["FAKE_BENCHMARK_LOG"], "a") as log:
        log.write(f"{TREE} {text}\\n")


def make_config(name, **overrides):
    raise AssertionError("the fleet-size sweep is not part of these tests")


class _Parallel:
    def __init__(self, n):
        self.possible_agents = [f"usv_{i}" for i in range(n)]
        self.agents = []

    def reset(self, seed=None):
        self.agents, self.t = list(self.possible_agents), 0
        return {a: np.zeros(3) for a in self.agents}, {}

    def step(self, actions):
        assert set(actions) == set(self.agents)
        time.sleep(DELAY)
        self.t += 1
        if self.t == 5:
            self.agents = []
        return {a: np.zeros(3) for a in self.agents}, {}, {}, {}, {}


def parallel_env(scenario, action_mode, n_vessels=8, **overrides):
    CRASH_PARALLEL
    _log(f"pettingzoo {n_vessels}")
    return _Parallel(n_vessels)


class _Batched:
    n_vessels = 8

    def __init__(self, num_envs):
        self.shape = (num_envs, 8, 2)

    def reset(self, seed=None):
        return np.zeros((*self.shape[:2], 3), np.float32)

    def nsb_action(self):
        return np.zeros(self.shape, np.float32)

    def step(self, actions):
        assert actions.shape == self.shape
        batch = self.shape[0]
        return np.zeros((*self.shape[:2], 3), np.float32), np.zeros(batch), np.zeros(batch, bool), np.zeros(batch, bool), {}


def batched_env(scenario, num_envs, action_mode):
    CRASH_BATCHED
    _log(f"batched {num_envs}")
    return _Batched(num_envs)
"""

FAKE_BASELINES = """
import numpy as np


class NSBPolicy:
    def __init__(self, env):
        self.env = env

    def __call__(self, observations):
        return {a: np.zeros(2, np.float32) for a in observations}
"""


def fake_tree(root: Path, name: str, crash: str = "", delay: float = 0.0) -> Path:
    """A checkout whose ``usv_formation_env`` logs every env it builds; ``crash``: the env that raises ("batched", "parallel").

    ``delay``: seconds a step of its PettingZoo env takes.
    """
    tree = root / name
    source = FAKE_PACKAGE.replace("DELAY_S", repr(delay))
    for env in ("batched", "parallel"):
        line = f'raise RuntimeError("the fake {env} env is broken")' if crash == env else "pass"
        source = source.replace(f"CRASH_{env.upper()}", line)
    for package, text in {"usv_formation_env": source, "baselines": FAKE_BASELINES}.items():
        (tree / package).mkdir(parents=True)
        (tree / package / "__init__.py").write_text(text)
    (tree / "mpe2").mkdir()
    (tree / "mpe2" / "__init__.py").write_text("")
    (tree / "mpe2" / "simple_spread_v3.py").write_text('raise ImportError("the fake mpe2 cannot load")\n')
    return tree


@pytest.fixture
def env_log(tmp_path, monkeypatch):
    path = tmp_path / "envs.log"
    path.write_text("")
    monkeypatch.setenv("FAKE_BENCHMARK_LOG", str(path))
    return path


def test_every_field_of_the_plan_travels_to_the_worker():
    changed = {
        "batch_sizes": (2, 5),
        "vessel_counts": (6,),
        "repeats": 7,
        "seconds_per_repeat": 0.25,
        "competitors": False,
        "baseline_tree": "/somewhere/else",
    }
    assert set(changed) >= {f.name for f in dataclasses.fields(BenchmarkPlan)} - {"overrides"}, "give every field a value"
    plan = dataclasses.replace(BenchmarkPlan(), **changed)
    assert all(getattr(plan, k) != getattr(BenchmarkPlan(), k) for k in changed)
    sent = json.loads(json.dumps(benchmark.plan_to_json(plan)))
    assert benchmark.plan_from_json(sent) == plan


def test_schedule_runs_every_measurement_once_per_repeat_and_competitors_fewer_times():
    plan = dataclasses.replace(TINY, competitors=True)
    ms = measurements(plan)
    order = schedule(ms)
    for repeat in range(plan.repeats):
        expected = [i for i, m in enumerate(ms) if m.unavailable is None and repeat < m.repeats]
        assert [i for r, i in order if r == repeat] == expected, f"repeat {repeat}"
    assert [r for r, _ in order] == sorted(r for r, _ in order), "one repeat of every measurement after another"
    vmas = [m for m in ms if m.kind == "vmas"]
    assert vmas and all(m.repeats == min(plan.repeats, benchmark.VMAS_MAX_REPEATS) for m in vmas)


def test_each_sample_is_a_fresh_process_in_schedule_order(tmp_path, env_log):
    plan = dataclasses.replace(TINY, repeats=2)
    tree = fake_tree(tmp_path, "tree_a")
    ms = [m for m in measurements(plan) if m.key in {("pettingzoo", "random"), ("batched", 3, "nsb")}]
    replies, failed = collect(plan, ms, tree, log=lambda line: None)
    assert not failed
    samples = [reply for per_repeat in replies for reply in per_repeat]
    assert len(samples) == len(ms) * plan.repeats
    assert len({r["pid"] for r in samples}) == len(samples), "every sample in a process of its own"
    assert all(r["plan"] == benchmark.plan_to_json(plan) for r in samples)
    assert all(Path(r["package"]).parent.parent == tree for r in samples)
    for per_repeat in replies:
        assert len({r["steps"] for r in per_repeat}) == 1, "the first sample's step count is every later sample's"
    what = {("pettingzoo", "random"): "pettingzoo 8", ("batched", 3, "nsb"): "batched 3"}
    assert env_log.read_text().splitlines() == [f"tree_a {what[ms[i].key]}" for _, i in schedule(ms)]


def test_a_crash_of_our_worker_names_the_measurement_and_a_competitors_is_reported(tmp_path, env_log):
    broken = fake_tree(tmp_path, "broken", crash="batched")
    ms = [m for m in measurements(TINY) if m.key == ("batched", 3, "random")]
    with pytest.raises(BenchmarkError, match=r"'batched env B=3, random'.*status 1.*the fake batched env is broken"):
        collect(TINY, ms, broken, log=lambda line: None)
    mpe = [m for m in measurements(dataclasses.replace(TINY, competitors=True)) if m.kind == "mpe"]
    mpe = [dataclasses.replace(m, unavailable=None) for m in mpe]
    replies, failed = collect(TINY, mpe, broken, log=lambda line: None)
    assert replies == [[]] and "the fake mpe2 cannot load" in failed["MPE simple_spread N=8"]


def test_a_baseline_tree_without_the_package_is_refused_before_any_run(tmp_path, capsys):
    with pytest.raises(ConfigError, match="baseline_tree"):
        benchmark.run_benchmark(dataclasses.replace(TINY, baseline_tree=str(tmp_path)), log=lambda line: None)
    assert main(["benchmark", "--quick", "--baseline-tree", str(tmp_path / "nowhere")]) == 2
    assert "baseline_tree" in capsys.readouterr().err


def test_the_command_reports_a_crash_in_the_baseline_tree_as_an_error(tmp_path, env_log, capsys, monkeypatch):
    # This tree's side is a working fake checkout on the tiny plan: test_benchmark_command_quick (tests/test_batched_core.py)
    # runs the real envs through the command, so that the real quick benchmark does not run twice.
    tree = fake_tree(tmp_path, "tree_a")
    monkeypatch.setattr(benchmark, "this_tree", lambda: tree)
    monkeypatch.setattr(BenchmarkPlan, "quick", classmethod(lambda cls: dataclasses.replace(TINY, repeats=1)))
    broken = fake_tree(tmp_path, "broken", crash="parallel")
    assert main(["benchmark", "--quick", "--no-competitors", "--baseline-tree", str(broken)]) == 1
    err = capsys.readouterr().err
    assert "'PettingZoo env, random'" in err and str(broken) in err and "the fake parallel env is broken" in err, err


def test_quick_run_against_a_baseline_end_to_end(tmp_path):
    plan = BenchmarkPlan(
        batch_sizes=(),
        vessel_counts=(),
        repeats=1,
        seconds_per_repeat=0.01,
        competitors=False,
        baseline_tree=str(benchmark.this_tree()),
    )
    lines: list[str] = []
    report = benchmark.run_benchmark(plan, log=lines.append)
    assert [(r["name"], r["label"]) for r in report["results"]] == [
        ("pettingzoo", "PettingZoo env, random"),
        ("pettingzoo_nsb", "PettingZoo env, NSB policy"),
    ]
    assert all(r["vessel_steps_per_s"] == r["env_steps_per_s"] * r["agents"] > 0 for r in report["results"])
    assert "pettingzoo: NSB step cost / random step cost - 1" in report["ratios"]
    baseline = report["baseline"]
    assert set(baseline["comparison"]) == {"PettingZoo env, random", "PettingZoo env, NSB policy"}
    assert all(c["ratio"] > 0 and isinstance(c["within_tolerance"], bool) for c in baseline["comparison"].values())
    for r in report["results"]:  # no chunk is slower than the sample it is part of
        assert r["env_steps_per_s_best_chunk"] >= r["env_steps_per_s_max"] * (1 - 1e-9)
    assert all(c["pairs"] == benchmark.PAIRED_ROUNDS_PER_REPEAT for c in baseline["comparison"].values())
    pids = [pid for r in report["results"] for pid in r["worker_pids"]]
    pids += [pid for c in baseline["comparison"].values() for pid in c["worker_pids"]]
    assert len(set(pids)) == 6, "a fresh process per sample, and one per tree and measurement for the pairs"
    text = "\n".join(lines)
    assert "PettingZoo env, random" in text and "targets:" in text and "issue" not in text
    assert "this tree / baseline tree" in text
    json.dumps(report, allow_nan=False)


@pytest.mark.parametrize("steps", [3, 4, 5, 7, 101])
def test_a_sample_splits_into_chunks_that_add_up_to_its_steps(steps):
    sizes = benchmark.chunk_sizes(steps)
    assert sum(sizes) == steps and len(sizes) == min(benchmark.SAMPLE_CHUNKS, steps)
    assert max(sizes) - min(sizes) <= 1


def test_the_paired_comparison_times_both_trees_in_turn_and_flags_the_slower_code(tmp_path, env_log):
    plan = dataclasses.replace(TINY, repeats=2, seconds_per_repeat=0.05)
    ms = [m for m in measurements(plan) if m.key == ("pettingzoo", "random")]
    fast, slow = fake_tree(tmp_path, "fast", delay=0.001), fake_tree(tmp_path, "slow", delay=0.002)
    report = benchmark.paired_comparison(plan, ms, [slow, fast], log=lambda line: None)
    row = report["comparison"]["PettingZoo env, random"]
    assert row["pairs"] == 2 * benchmark.PAIRED_ROUNDS_PER_REPEAT == len(row["ratios"])
    assert 0.3 < row["ratio"] < 0.8 and not row["within_tolerance"] and not report["within_tolerance"]
    assert row["this_tree_env_steps_per_s"] < row["baseline_env_steps_per_s"]
    same = benchmark.paired_comparison(plan, ms, [fast, fast], log=lambda line: None)["comparison"]["PettingZoo env, random"]
    assert 0.8 < same["ratio"] < 1.25
    started = sorted(env_log.read_text().splitlines())  # the two workers of a pair start together
    assert started == ["fast pettingzoo 8"] * 3 + ["slow pettingzoo 8"], "one process per tree and measurement, for all the pairs"
