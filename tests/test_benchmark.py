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
from pathlib import Path

import numpy as np

TREE = Path(__file__).resolve().parents[1].name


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


def fake_tree(root: Path, name: str, crash: str = "") -> Path:
    """A checkout whose ``usv_formation_env`` logs every env it builds; ``crash``: the env that raises ("batched", "parallel")."""
    tree = root / name
    source = FAKE_PACKAGE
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


def test_schedule_interleaves_measurements_and_alternates_the_tree_that_goes_first():
    plan = dataclasses.replace(TINY, competitors=True)
    ms = measurements(plan)
    ours = [i for i, m in enumerate(ms) if m.ours]
    order = schedule(ms, trees=2)
    for repeat in range(plan.repeats):
        trees = (0, 1) if repeat % 2 == 0 else (1, 0)
        this_repeat = [(i, t) for r, i, t in order if r == repeat]
        expected = []
        for i, m in enumerate(ms):
            if m.unavailable is None and repeat < m.repeats:
                expected += [(i, t) for t in (trees if i in ours else (0,))]
        assert this_repeat == expected, f"repeat {repeat}"
    assert [r for r, _, _ in order] == sorted(r for r, _, _ in order), "one repeat of every measurement after another"
    assert all(t == 0 for _, i, t in order if not ms[i].ours), "competitors run against this tree only"
    vmas = [m for m in ms if m.kind == "vmas"]
    assert vmas and all(m.repeats == min(plan.repeats, benchmark.VMAS_MAX_REPEATS) for m in vmas)
    assert schedule(ms) == [(r, i, 0) for r, i, t in order if t == 0], "one tree: the same order without the baseline"


def test_each_sample_is_a_fresh_process_of_its_tree_in_schedule_order(tmp_path, env_log):
    plan = dataclasses.replace(TINY, repeats=2)
    trees = [fake_tree(tmp_path, "tree_a"), fake_tree(tmp_path, "tree_b")]
    ms = [m for m in measurements(plan) if m.key in {("pettingzoo", "random"), ("batched", 3, "nsb")}]
    replies, failed = collect(plan, ms, trees, log=lambda line: None)
    assert not failed
    samples = [reply for per_tree in replies for per_repeat in per_tree for reply in per_repeat]
    assert len(samples) == len(ms) * len(trees) * plan.repeats
    assert len({r["pid"] for r in samples}) == len(samples), "every sample in a process of its own"
    assert all(r["plan"] == benchmark.plan_to_json(plan) for r in samples)
    for per_tree in replies:
        for tree, per_repeat in zip(trees, per_tree):
            assert all(Path(r["package"]).parent.parent == tree for r in per_repeat)
        steps = {r["steps"] for per_repeat in per_tree for r in per_repeat}
        assert len(steps) == 1, "the first sample's step count is every later sample's, on both trees"
    what = {("pettingzoo", "random"): "pettingzoo 8", ("batched", 3, "nsb"): "batched 3"}
    expected = [f"{trees[t].name} {what[ms[i].key]}" for _, i, t in schedule(ms, trees=2)]
    assert env_log.read_text().splitlines() == expected


def test_a_crash_of_our_worker_names_the_measurement_and_a_competitors_is_reported(tmp_path, env_log):
    broken = fake_tree(tmp_path, "broken", crash="batched")
    ms = [m for m in measurements(TINY) if m.key == ("batched", 3, "random")]
    with pytest.raises(BenchmarkError, match=r"'batched env B=3, random'.*status 1.*the fake batched env is broken"):
        collect(TINY, ms, [broken], log=lambda line: None)
    mpe = [m for m in measurements(dataclasses.replace(TINY, competitors=True)) if m.kind == "mpe"]
    mpe = [dataclasses.replace(m, unavailable=None) for m in mpe]
    replies, failed = collect(TINY, mpe, [broken], log=lambda line: None)
    assert replies == [[[]]] and "the fake mpe2 cannot load" in failed["MPE simple_spread N=8"]


def test_a_baseline_tree_without_the_package_is_refused_before_any_run(tmp_path, capsys):
    with pytest.raises(ConfigError, match="baseline_tree"):
        benchmark.run_benchmark(dataclasses.replace(TINY, baseline_tree=str(tmp_path)), log=lambda line: None)
    assert main(["benchmark", "--quick", "--baseline-tree", str(tmp_path / "nowhere")]) == 2
    assert "baseline_tree" in capsys.readouterr().err


def test_the_command_reports_a_crash_in_the_baseline_tree_as_an_error(tmp_path, env_log, capsys):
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
    for r in (*report["results"], *baseline["results"]):  # no chunk is slower than the sample it is part of
        assert r["env_steps_per_s_best_chunk"] >= r["env_steps_per_s_max"] * (1 - 1e-9)
    pids = [pid for r in (*report["results"], *baseline["results"]) for pid in r["worker_pids"]]
    assert len(set(pids)) == 4
    text = "\n".join(lines)
    assert "PettingZoo env, random" in text and "targets:" in text and "issue" not in text
    assert "this tree / baseline tree" in text
    json.dumps(report, allow_nan=False)


@pytest.mark.parametrize("steps", [3, 4, 5, 7, 101])
def test_a_sample_splits_into_chunks_that_add_up_to_its_steps(steps):
    sizes = benchmark.chunk_sizes(steps)
    assert sum(sizes) == steps and len(sizes) == min(benchmark.SAMPLE_CHUNKS, steps)
    assert max(sizes) - min(sizes) <= 1


def _reply(rate: float, chunk_rates: list[float], steps: int = 10) -> dict:
    sizes = benchmark.chunk_sizes(steps)
    return {
        "name": "fake", "batch": 1, "agents": 8, "steps": steps, "seconds": steps / rate, "pid": 1, "extra": {},
        "chunk_seconds": [size / r for size, r in zip(sizes, chunk_rates)],
    }  # fmt: skip


def test_the_verdict_against_the_baseline_takes_the_fastest_chunks_not_the_medians():
    m = benchmark.Measurement(label="fake", section="ours", kind="pettingzoo", key=("fake",), repeats=2)
    quiet = [100.0, 100.0, 100.0, 100.0, 100.0]
    disturbed = [60.0, 100.0, 70.0, 80.0, 90.0]  # a neighbour took part of the chunks
    # This tree's samples met a loaded machine (medians 30 % down), its fastest chunks match the baseline's.
    replies = [[[_reply(70.0, disturbed), _reply(70.0, disturbed)], [_reply(100.0, quiet), _reply(100.0, quiet)]]]
    report = benchmark._baseline_report([m], replies, Path("/base"), log=lambda line: None)
    fake = report["comparison"]["fake"]
    assert fake["ratio"] == pytest.approx(0.7) and fake["best_chunk_ratio"] == pytest.approx(1.0)
    assert fake["within_tolerance"] and report["within_tolerance"]
    # Slower code: every chunk 10 % down, the verdict says so.
    slow = [[[_reply(90.0, [90.0] * 5)] * 2, [_reply(100.0, quiet)] * 2]]
    report = benchmark._baseline_report([m], slow, Path("/base"), log=lambda line: None)
    assert report["comparison"]["fake"]["best_chunk_ratio"] == pytest.approx(0.9)
    assert not report["within_tolerance"] and report["slowest"] == "fake"
