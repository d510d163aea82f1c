"""Throughput of the environments, side by side with PettingZoo MPE and VMAS: ``usv-formation benchmark``.

Every measurement runs the same loop: draw random actions from a seeded generator,
step, reset whatever finished, for a fixed number of steps after a warm-up (for this
project's envs, the project's one episode runner, :func:`usv_formation_env.episodes.drive`); it is
repeated and the median is reported (min and max too). Rates are env-steps/s (one
env-step advances one episode by one decision step; a batch of B episodes makes B
env-steps per call) and vessel-steps/s (env-steps times the number of agents).

- ``pettingzoo``: the ``usv_formation_v0`` parallel env (``paper2006``, 8 vessels,
  velocity actions), random actions; ``pettingzoo_nsb``: the same with
  :class:`baselines.NSBPolicy` choosing the actions (NSB guidance in the loop).
- ``batched``: :func:`usv_formation_env.batched_env` for each B, random actions, and
  ``batched_nsb``: NSB actions (``env.nsb_action()``).
- ``vessels``: cost per vessel-step of the PettingZoo env with 4 ... 64 vessels (the
  formation circle and the start square grow so that the slots stay a safe distance
  apart and the start positions fit).
- ``mpe``: PettingZoo MPE ``simple_spread`` with N = 8 (mpe2; the newest ``simple_spread_vN``
  it has, named in the result's ``env_id``), random discrete actions.
- ``vmas``: VMAS ``navigation`` with 8 agents on CPU for each B, random actions in
  [-1, 1]; measured with torch's default thread count and with one thread, and the
  faster is compared (which one wins depends on B and on the machine's other load).

Every sample runs in a fresh process of its own: for each repeat, each measurement
starts a new interpreter that builds its env, warms it up, runs half a repeat's worth
of untimed steps and times one repeat, so no library's thread pools, compiled code or
caches weigh on another's figures, and a slow drift of the machine's load spreads over
every measurement instead of falling on the last ones. The first sample of a
measurement sets its step count (calibrated to the plan's seconds per repeat); every
later sample times that same count.

With :attr:`BenchmarkPlan.baseline_tree` (``usv-formation benchmark --baseline-tree
PATH``), each measurement of this project is then compared with ``usv_formation_env``
imported from another checkout, in pairs of workers: one fresh process per tree (the
baseline's starts with ``PYTHONPATH=PATH`` and runs this file's harness), both kept
alive, each timing short chunks of steps in turn at the parent's request, so that the
two trees see the same state of the machine within a fraction of a second
(:func:`paired_comparison`). On a shared host, samples of a second taken a few seconds
apart move by 10-20 % with the neighbours' load, more than a change of the code does;
the ratio of two adjacent chunks does not. The workers of this project use only the
public API (``parallel_env``, ``batched_env``, ``make_config``, ``nsb_action``,
:class:`baselines.NSBPolicy`), so any checkout that has it can be the baseline; they
import the package by absolute name inside their bodies, never at the top of this file.

MPE and VMAS need the ``bench`` extra (``pip install -e ".[bench]"``). The physics
differ (MPE and VMAS integrate point masses; this env a 3-DOF vessel model with 10 RK4
steps, a maneuvering controller and obstacle distances per decision step), so the
ratios measure what a learner gets per second, not equal work.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["BenchmarkError", "BenchmarkPlan", "Measurement", "machine_info", "measurements", "run_benchmark", "schedule"]

N_AGENTS = 8
SCENARIO = "paper2006"
VMAS_MAX_REPEATS = 3
"""VMAS at B = 4096 takes long per step; its measurements take at most this many samples."""
BASELINE_TOLERANCE = 0.05
"""A measurement is flagged when the median over chunk pairs of this tree's speed / the baseline's is below 1 - this."""
PAIRED_ROUNDS_PER_REPEAT = 5
"""Against a baseline tree, each measurement times ``repeats`` x this many chunk pairs (one chunk per tree)."""
SAMPLE_CHUNKS = 5
"""A sample's timed calls run in this many chunks, each timed (see :func:`take_sample`)."""
WORKER_TIMEOUT_S = 1800.0
"""Longest a worker process may take (import, first compilation of the kernels, warm-up, one sample)."""


class BenchmarkError(ChildProcessError):
    """A worker process of this project's measurements failed; the message names the measurement.

    An ``OSError`` (through ``ChildProcessError``), so the command line reports it as an error
    message with exit status 1 rather than a traceback.
    """


@dataclass(frozen=True, kw_only=True)
class BenchmarkPlan:
    """What to measure and how long (steps per repeat per measurement).

    Every field travels to the worker processes (as JSON: tuples become lists and back).
    """

    batch_sizes: tuple[int, ...] = (1, 64, 1024, 4096)
    vessel_counts: tuple[int, ...] = (4, 8, 16, 32, 64)
    repeats: int = 5
    seconds_per_repeat: float = 1.0  # the step count of a measurement is calibrated to this (at least 3 steps)
    competitors: bool = True
    baseline_tree: str | None = None  # root of another checkout: this project's measurements run against it too
    overrides: tuple[str, ...] = ()  # KEY=VALUE config changes of every env measured here (the CLI's --set)

    @classmethod
    def quick(cls) -> BenchmarkPlan:
        """Tens of seconds: every measurement runs, with tiny budgets (for CI)."""
        return cls(batch_sizes=(1, 64), vessel_counts=(4, 8), repeats=1, seconds_per_repeat=0.05)


def cpu_model() -> str:
    """The CPU model name from /proc/cpuinfo (Linux), else what platform reports."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(module: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(module)
    except Exception:
        return None


def machine_info() -> dict[str, Any]:
    """Where the figures came from (the load average shows other work on the machine)."""
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "platform": platform.platform(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "versions": {m: _version(m) for m in ("numpy", "numba", "pettingzoo", "gymnasium", "mpe2", "vmas", "torch")},
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


# --------------------------------------------------------------------------- worker side (runs in the fresh process)
@dataclass(frozen=True, kw_only=True)
class Workload:
    """An env ready to be stepped: ``step()`` advances it by one call of ``batch`` env-steps."""

    step: Callable[[], None]
    warmup: int  # untimed calls before the calibration
    name: str  # the result's ``name``
    batch: int  # episodes advanced per call
    agents: int  # agents (vessels) per episode
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)  # more fields of the result


def _episode_runner() -> Any:
    """The project's episode runner (``episodes.py``) of the tree this harness belongs to.

    Loaded by file path, not through the package, so that the timed loop is the same
    when the package is imported from a baseline tree (``episodes.py`` imports numpy
    only); only the envs and policies stepped come from the tree measured.
    """
    import importlib.util

    name = "_usv_formation_benchmark_episodes"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name("episodes.py"))
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        sys.modules[name] = module
    return sys.modules[name]


def _env_arguments(overrides: Sequence[str], **mission: Any) -> dict[str, Any]:
    """How to build the benchmark env: its scenario name, or a config with the overrides.

    ``mission`` holds keyword overrides of ``make_config`` and ``overrides`` the
    ``KEY=VALUE`` ones, applied last. Without any, only the scenario name is passed,
    which every checkout accepts, so that a baseline tree can be measured too.
    """
    import usv_formation_env as usv

    if not overrides and not mission:
        return {"scenario": SCENARIO}
    config = usv.make_config(SCENARIO, **mission)
    if overrides:
        from usv_formation_env.config import apply_overrides

        config = apply_overrides(config, overrides)
    return {"config": config}


def _pettingzoo_workload(policy: str = "random", n_vessels: int = N_AGENTS, overrides: Sequence[str] = ()) -> Workload:
    """The PettingZoo env, one episode at a time, random or NSB actions."""
    import usv_formation_env as usv
    from baselines import NSBPolicy

    mission: dict[str, Any] = {}
    if n_vessels != N_AGENTS:
        base = usv.make_config(SCENARIO)
        size = max(base.formation.size, 1.2 * n_vessels * base.guidance.safe_distance / (2 * math.pi))
        spread = max(base.initial.spread, base.initial.spread * math.sqrt(n_vessels / N_AGENTS))
        mission = {"n_vessels": n_vessels, "formation": {"size": size}, "config": {"initial": {"spread": spread}}}
    env = usv.parallel_env(**_env_arguments(overrides, **mission), action_mode="velocity")
    rng = np.random.default_rng(0)
    agents = env.possible_agents

    def random_actions(observations: Any) -> dict[str, np.ndarray]:
        draws = rng.uniform(-1.0, 1.0, size=(len(agents), 2)).astype(np.float32)
        return {a: draws[i] for i, a in enumerate(agents)}

    actor = NSBPolicy(env) if policy == "nsb" else random_actions
    drive = _episode_runner().drive
    box = {"obs": env.reset(seed=0)[0]}

    def step() -> None:
        box["obs"] = drive(env, actor, 1, box["obs"])[0]

    name = "pettingzoo_nsb" if policy == "nsb" else "pettingzoo"
    return Workload(step=step, warmup=20, name=name, batch=1, agents=n_vessels)


def _batched_workload(batch: int, policy: str = "random", overrides: Sequence[str] = ()) -> Workload:
    """The batched env with B episodes (automatic reset), random or NSB actions."""
    import usv_formation_env as usv

    env = usv.batched_env(**_env_arguments(overrides), num_envs=batch, action_mode="velocity")
    rng = np.random.default_rng(0)
    shape = (batch, env.n_vessels, 2)

    def actor(observations: Any) -> np.ndarray:
        return env.nsb_action() if policy == "nsb" else rng.uniform(-1.0, 1.0, size=shape).astype(np.float32)

    drive = _episode_runner().drive
    box = {"obs": env.reset(seed=0)}

    def step() -> None:
        box["obs"] = drive(env, actor, 1, box["obs"])[0]

    name = "batched_nsb" if policy == "nsb" else "batched"
    return Workload(step=step, warmup=2, name=name, batch=batch, agents=env.n_vessels)


def _mpe_workload() -> Workload:
    """PettingZoo MPE ``simple_spread`` with N = 8, random discrete actions (the newest ``simple_spread_vN`` installed)."""
    import importlib
    import pkgutil

    import mpe2

    versions = [m.name for m in pkgutil.iter_modules(mpe2.__path__) if m.name.startswith("simple_spread_v")]
    env_id = max(versions, key=lambda name: int(name.rsplit("_v", 1)[1]))
    env = importlib.import_module(f"mpe2.{env_id}").parallel_env(N=N_AGENTS)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    agents = env.possible_agents

    def step() -> None:
        if not env.agents:
            env.reset()
        draws = rng.integers(0, 5, size=len(agents))
        env.step({a: int(draws[i]) for i, a in enumerate(agents)})

    return Workload(step=step, warmup=20, name="mpe_simple_spread", batch=1, agents=N_AGENTS, extra={"env_id": env_id})


def _vmas_workload(batch: int, threads: int | None) -> Workload:
    """VMAS ``navigation`` with 8 agents on CPU, random actions in [-1, 1]; ``threads`` None keeps torch's default."""
    import torch
    import vmas

    if threads is not None:
        torch.set_num_threads(threads)
    env = vmas.make_env("navigation", num_envs=batch, device="cpu", n_agents=N_AGENTS, continuous_actions=True, seed=0)
    env.reset()
    generator = torch.Generator().manual_seed(0)

    def step() -> None:
        with torch.no_grad():
            actions = [torch.rand(batch, 2, generator=generator) * 2.0 - 1.0 for _ in range(N_AGENTS)]
            env.step(actions)  # navigation has no episode end of its own (max_steps=None)

    extra = {"torch_threads": torch.get_num_threads()}
    return Workload(step=step, warmup=2, name="vmas_navigation", batch=batch, agents=N_AGENTS, extra=extra)


OUR_KINDS = ("pettingzoo", "batched")
"""The workloads of this project: they take the plan's ``KEY=VALUE`` overrides."""
WORKLOADS: dict[str, Callable[..., Workload]] = {
    "pettingzoo": _pettingzoo_workload,
    "batched": _batched_workload,
    "mpe": _mpe_workload,
    "vmas": _vmas_workload,
}
"""The measurement kinds a worker process can run, by name (their keyword arguments travel as JSON)."""


def take_sample(workload: Workload, plan: BenchmarkPlan, steps: int | None = None) -> tuple[int, float, list[float]]:
    """(steps, seconds, seconds of each chunk) of one timed repeat of ``workload``.

    The warm-up calls, then untimed calls for half the plan's seconds per repeat (at least
    3: they count the calls a repeat takes, and warm the caches the same way for every
    sample), then ``steps`` timed calls, or twice the count of that half repeat when
    ``steps`` is None. The timed calls run in :data:`SAMPLE_CHUNKS` chunks of near-equal
    counts, each timed too: the fastest chunk is the sample's least disturbed estimate.
    """
    for _ in range(workload.warmup):
        workload.step()
    count, start = 0, time.perf_counter()
    while count < 3 or time.perf_counter() - start < 0.5 * plan.seconds_per_repeat:
        workload.step()
        count += 1
    steps = max(3, 2 * count) if steps is None else steps
    chunks = []
    for size in chunk_sizes(steps):
        chunk_start = time.perf_counter()
        for _ in range(size):
            workload.step()
        chunks.append(time.perf_counter() - chunk_start)
    return steps, sum(chunks), chunks


def chunk_sizes(steps: int) -> list[int]:
    """How the ``steps`` timed calls of a sample split into (at most) :data:`SAMPLE_CHUNKS` chunks."""
    chunks = min(SAMPLE_CHUNKS, steps)
    return [steps // chunks + (1 if k < steps % chunks else 0) for k in range(chunks)]


def plan_to_json(plan: BenchmarkPlan) -> dict[str, Any]:
    """Every field of the plan, JSON-ready (tuples as lists)."""
    return json.loads(json.dumps(dataclasses.asdict(plan)))


def plan_from_json(fields: dict[str, Any]) -> BenchmarkPlan:
    """The plan that :func:`plan_to_json` wrote (lists back to tuples)."""
    return BenchmarkPlan(**{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()})


def _worker_main(argv: Sequence[str]) -> int:
    """Take one sample of the measurement in ``argv[0]`` (JSON) and print the reply as the last line of stdout."""
    request = json.loads(argv[0])
    plan = plan_from_json(request["plan"])
    args = dict(request["args"])
    if request["kind"] in OUR_KINDS and plan.overrides:
        args["overrides"] = plan.overrides
    workload = WORKLOADS[request["kind"]](**args)
    steps, seconds, chunks = take_sample(workload, plan, request["steps"])
    if request.get("serve"):
        return _serve(workload, steps, seconds)
    package = sys.modules.get("usv_formation_env")
    reply = {
        "pid": os.getpid(),
        "plan": plan_to_json(plan),
        "package": getattr(package, "__file__", None),
        "name": workload.name,
        "batch": workload.batch,
        "agents": workload.agents,
        "steps": steps,
        "seconds": seconds,
        "chunk_seconds": chunks,
        "extra": workload.extra,
    }
    print(json.dumps(reply), flush=True)
    return 0


def _serve(workload: Workload, steps: int, seconds: float) -> int:
    """A paired worker: announce itself, then time ``{"steps": N}`` chunks read from stdin until it closes."""
    package = sys.modules.get("usv_formation_env")
    ready = {"pid": os.getpid(), "package": getattr(package, "__file__", None), "name": workload.name}
    print(
        json.dumps({**ready, "batch": workload.batch, "agents": workload.agents, "steps": steps, "seconds": seconds}), flush=True
    )
    for line in sys.stdin:
        count = int(json.loads(line)["steps"])
        start = time.perf_counter()
        for _ in range(count):
            workload.step()
        print(json.dumps({"seconds": time.perf_counter() - start}), flush=True)
    return 0


# --------------------------------------------------------------------------- parent side: what to run, in which order
@dataclass(frozen=True, kw_only=True)
class Measurement:
    """One line of the table: what its worker processes run, how often, and where it goes in the report."""

    label: str  # the printed name, also the key of the comparison with the baseline tree
    section: str  # the printed heading it sits under
    kind: str  # a key of WORKLOADS
    args: tuple[tuple[str, Any], ...] = ()  # keyword arguments of the workload
    key: tuple[Any, ...]  # where the ratios find it
    ours: bool = True  # this project's env: sampled against the baseline tree too, and a crash is an error
    repeats: int
    unavailable: str | None = None  # why it cannot run here (then it is reported, never run)


OURS = "this project (paper2006, 8 vessels, velocity actions):"
FLEET_SIZE = "cost per vessel-step of the PettingZoo env by fleet size:"
COMPETITORS = "competitors (8 agents, CPU, random actions):"


def _available(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def measurements(plan: BenchmarkPlan) -> list[Measurement]:
    """Every measurement of the plan, in the order of the table."""
    ours = dict(section=OURS, ours=True, repeats=plan.repeats)
    out = [
        Measurement(label="PettingZoo env, random", kind="pettingzoo", key=("pettingzoo", "random"), **ours),
        Measurement(
            label="PettingZoo env, NSB policy", kind="pettingzoo", args=(("policy", "nsb"),), key=("pettingzoo", "nsb"), **ours
        ),
    ]
    for policy, text in (("random", "random"), ("nsb", "NSB policy")):
        out += [
            Measurement(
                label=f"batched env B={b}, {text}",
                kind="batched",
                args=(("batch", b), ("policy", policy)),
                key=("batched", b, policy),
                **ours,
            )
            for b in plan.batch_sizes
        ]
    out += [
        Measurement(
            label=f"PettingZoo env, {n} vessels",
            section=FLEET_SIZE,
            kind="pettingzoo",
            args=(("n_vessels", n),),
            key=("vessels", n),
            repeats=plan.repeats,
        )
        for n in plan.vessel_counts
    ]
    if not plan.competitors:
        return out
    rival = dict(section=COMPETITORS, ours=False)
    missing = {m: None if _available(m) else f'{m} is not installed (pip install -e ".[bench]")' for m in ("mpe2", "vmas")}
    out.append(
        Measurement(
            label="MPE simple_spread N=8", kind="mpe", key=("mpe",), repeats=plan.repeats, unavailable=missing["mpe2"], **rival
        )
    )
    for b in plan.batch_sizes:
        for threads in (None, 1):
            out.append(
                Measurement(
                    label=f"VMAS navigation B={b}, torch threads {threads or 'default'}",
                    kind="vmas",
                    args=(("batch", b), ("threads", threads)),
                    key=("vmas", b, threads),
                    repeats=max(1, min(plan.repeats, VMAS_MAX_REPEATS)),
                    unavailable=missing["vmas"],
                    **rival,
                )
            )
    return out


def schedule(plan_measurements: Sequence[Measurement]) -> list[tuple[int, int]]:
    """The run order as (repeat, measurement index): repeat by repeat, every measurement once."""
    order = []
    for repeat in range(max((m.repeats for m in plan_measurements), default=0)):
        order += [(repeat, i) for i, m in enumerate(plan_measurements) if m.unavailable is None and repeat < m.repeats]
    return order


# --------------------------------------------------------------------------- parent side: the worker processes
_BOOT = (
    "import runpy, sys; sys.path[:] = [p for p in sys.path if p not in ('', '.')]; sys.argv = sys.argv[1:];"
    " runpy.run_path(sys.argv[0], run_name='__main__')"
)
"""A worker's ``python -c`` program: this file run by path (not as ``usv_formation_env.benchmark``, so that
the package comes from ``PYTHONPATH``), without the working directory on ``sys.path``."""


def this_tree() -> Path:
    """The directory that holds the ``usv_formation_env`` package this harness belongs to."""
    return Path(__file__).resolve().parents[1]


def _worker_command(request: dict[str, Any], tree: Path) -> tuple[list[str], dict[str, str]]:
    """The command line and environment of a worker process that imports the package from ``tree``."""
    path = [str(tree), *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path)}
    return [sys.executable, "-c", _BOOT, __file__, json.dumps(request)], env


def _imported_from(package: str | None, tree: Path) -> bool:
    return package is not None and Path(package).resolve().is_relative_to(tree.resolve())


def run_worker(m: Measurement, plan: BenchmarkPlan, tree: Path, steps: int | None) -> dict[str, Any] | str:
    """One sample of ``m`` in a fresh interpreter importing from ``tree``: the reply, or why the worker failed."""
    request = {"plan": plan_to_json(plan), "kind": m.kind, "args": dict(m.args), "steps": steps}
    command, env = _worker_command(request, tree)
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=WORKER_TIMEOUT_S, env=env)
    except subprocess.TimeoutExpired:
        return f"the worker process took longer than {WORKER_TIMEOUT_S:.0f} s"
    lines = proc.stdout.strip().splitlines()
    if proc.returncode != 0 or not lines:
        tail = " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:])
        return f"the worker process exited with status {proc.returncode}: {tail or 'no output'}"
    reply = json.loads(lines[-1])
    if reply["plan"] != request["plan"]:
        return f"the worker process read another plan: {reply['plan']} instead of {request['plan']}"
    if m.ours and not _imported_from(reply["package"], tree):
        return f"the worker process imported usv_formation_env from {reply['package']}, not from {tree}"
    return reply


def collect(
    plan: BenchmarkPlan, plan_measurements: Sequence[Measurement], tree: Path, log: Callable[[str], None] = print
) -> tuple[list[list[dict[str, Any]]], dict[str, str]]:
    """Run the :func:`schedule` with the package of ``tree``: (replies[measurement] in repeat order, why each competitor that failed did).

    A failed worker of this project's measurements raises :class:`BenchmarkError` naming the
    measurement; a failed competitor is reported and not sampled again.
    """
    replies: list[list[dict[str, Any]]] = [[] for _ in plan_measurements]
    failed: dict[str, str] = {}
    order = schedule(plan_measurements)
    start = time.perf_counter()
    for position, (repeat, index) in enumerate(order):
        m = plan_measurements[index]
        if m.label not in failed:
            first = replies[index]
            reply = run_worker(m, plan, tree, first[0]["steps"] if first else None)
            if isinstance(reply, str) and m.ours:
                raise BenchmarkError(f"measurement {m.label!r} (repeat {repeat + 1}, tree {tree}) failed: {reply}")
            if isinstance(reply, str):
                failed[m.label] = reply
            else:
                replies[index].append(reply)
        if position + 1 < len(order) and order[position + 1][0] != repeat:
            log(f"  repeat {repeat + 1} sampled ({position + 1} worker processes, {time.perf_counter() - start:.0f} s)")
    return replies, failed


class _PairedWorker:
    """A worker process of one tree that times chunks of steps on request (see :func:`_serve`)."""

    def __init__(self, m: Measurement, plan: BenchmarkPlan, tree: Path) -> None:
        import tempfile

        self.label, self.tree = m.label, tree
        request = {"plan": plan_to_json(plan), "kind": m.kind, "args": dict(m.args), "steps": None, "serve": True}
        command, env = _worker_command(request, tree)
        self._stderr = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen(
            command, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr, text=True
        )

    def reply(self) -> dict[str, Any]:
        """The worker's next line of output; BenchmarkError if it died or stayed silent for WORKER_TIMEOUT_S."""
        import selectors

        with selectors.DefaultSelector() as selector:
            selector.register(self.proc.stdout, selectors.EVENT_READ)
            line = self.proc.stdout.readline() if selector.select(WORKER_TIMEOUT_S) else None
        if not line:
            self.proc.kill()
            self.proc.wait()
            self._stderr.seek(0)
            tail = " | ".join(self._stderr.read().strip().splitlines()[-3:]) or "no output"
            why = "took too long" if line is None else f"exited with status {self.proc.returncode}"
            raise BenchmarkError(f"measurement {self.label!r} (paired worker, tree {self.tree}) {why}: {tail}")
        return json.loads(line)

    def chunk(self, steps: int) -> float:
        """Seconds the worker took for ``steps`` steps."""
        self.proc.stdin.write(json.dumps({"steps": steps}) + "\n")
        self.proc.stdin.flush()
        return float(self.reply()["seconds"])

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._stderr.close()


def paired_comparison(
    plan: BenchmarkPlan, plan_measurements: Sequence[Measurement], trees: Sequence[Path], log: Callable[[str], None] = print
) -> dict[str, Any]:
    """This tree's speed over the baseline tree's, per measurement of this project (1 = as fast).

    Per measurement, one worker process per tree (``trees[0]`` this checkout, ``trees[1]``
    the baseline) builds the workload and warms it up as a sample does, then the two time
    chunks of the same step count in turn, ``plan.repeats * PAIRED_ROUNDS_PER_REPEAT``
    rounds, the tree that goes first alternating; a chunk lasts about ``seconds_per_repeat /
    SAMPLE_CHUNKS`` (its step count set from this tree's warm-up). Each round gives one
    ratio (baseline's seconds / this tree's); the verdict takes their median.
    """
    comparison: dict[str, Any] = {}
    log(
        f"this tree / baseline tree {trees[1]} (env-steps/s, medians over chunks; speed ratio: median over"
        f" chunk pairs, flagged below {1.0 - BASELINE_TOLERANCE:.2f}):"
    )
    log(f"  {'':<34} {'this tree':>12} {'baseline':>12} {'ratio':>7}  (quartiles of the pairs)")
    for m in plan_measurements:
        if not m.ours or m.unavailable is not None:
            continue
        workers = [_PairedWorker(m, plan, tree) for tree in trees]
        try:
            ready = [w.reply() for w in workers]
            for w, r in zip(workers, ready):
                if not _imported_from(r["package"], w.tree):
                    raise BenchmarkError(f"measurement {m.label!r}: the paired worker imported {r['package']}, not {w.tree}")
            steps = max(1, round(ready[0]["steps"] / ready[0]["seconds"] * plan.seconds_per_repeat / SAMPLE_CHUNKS))
            seconds: list[list[float]] = [[], []]
            for round_ in range(plan.repeats * PAIRED_ROUNDS_PER_REPEAT):
                for t in (0, 1) if round_ % 2 == 0 else (1, 0):
                    seconds[t].append(workers[t].chunk(steps))
        finally:
            for w in workers:
                w.close()
        ratios = [base / this for this, base in zip(*seconds)]
        q1, median, q3 = statistics.quantiles(ratios, n=4) if len(ratios) > 1 else (ratios * 3)
        rates = [steps * ready[0]["batch"] / statistics.median(times) for times in seconds]
        within = median >= 1.0 - BASELINE_TOLERANCE
        comparison[m.label] = {
            "this_tree_env_steps_per_s": rates[0],
            "baseline_env_steps_per_s": rates[1],
            "steps_per_chunk": steps,
            "pairs": len(ratios),
            "ratio": median,
            "ratio_quartiles": [q1, q3],
            "ratios": ratios,
            "worker_pids": [r["pid"] for r in ready],
            "within_tolerance": within,
        }
        log(
            f"  {m.label:<34} {rates[0]:>12,.0f} {rates[1]:>12,.0f} {median:>7.3f}  ({q1:.3f} .. {q3:.3f})"
            f"{'' if within else '  SLOWER'}"
        )
    slowest = min(comparison, key=lambda label: comparison[label]["ratio"], default=None)
    verdict = all(c["within_tolerance"] for c in comparison.values())
    if slowest is not None:
        log(
            f"  slowest: {slowest} at {comparison[slowest]['ratio']:.3f}; no measurement slower by more than"
            f" {BASELINE_TOLERANCE:.0%}: {'met' if verdict else 'NOT met'}"
        )
    return {
        "tree": str(trees[1]),
        "tolerance": BASELINE_TOLERANCE,
        "comparison": comparison,
        "slowest": slowest,
        "within_tolerance": verdict,
    }


# --------------------------------------------------------------------------- parent side: the report
def _result(m: Measurement, replies: list[dict[str, Any]]) -> dict[str, Any]:
    first = replies[0]
    rates = [r["steps"] * r["batch"] / r["seconds"] for r in replies]
    median = statistics.median(rates)
    best = max(size * r["batch"] / sec for r in replies for size, sec in zip(chunk_sizes(r["steps"]), r["chunk_seconds"]))
    return {
        "name": first["name"],
        "batch": first["batch"],
        "agents": first["agents"],
        "steps_per_repeat": first["steps"],
        "repeats": len(replies),
        "env_steps_per_s": median,
        "env_steps_per_s_min": min(rates),
        "env_steps_per_s_max": max(rates),
        "env_steps_per_s_best_chunk": best,
        "vessel_steps_per_s": median * first["agents"],
        "us_per_vessel_step": 1e6 / (median * first["agents"]),
        **first["extra"],
        "label": m.label,
        "env_steps_per_s_samples": rates,
        "worker_pids": [r["pid"] for r in replies],
    }


def _line(label: str, result: dict[str, Any]) -> str:
    return (
        f"  {label:<34} {result['env_steps_per_s']:>12,.0f} env-steps/s {result['vessel_steps_per_s']:>14,.0f} vessel-steps/s"
        f" {result['us_per_vessel_step']:>8.2f} us/vessel-step"
    )


def run_benchmark(plan: BenchmarkPlan, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Every measurement of the plan; returns the JSON-ready report (results, ratios, targets, baseline)."""
    trees = [this_tree()]
    if plan.baseline_tree is not None:
        baseline = Path(plan.baseline_tree).expanduser().resolve()
        if not (baseline / "usv_formation_env" / "__init__.py").is_file():
            from usv_formation_env.config import ConfigError

            raise ConfigError(
                f"baseline_tree={plan.baseline_tree!r} holds no usv_formation_env package: give the root of another"
                " checkout (for example one made by `git worktree add /tmp/base COMMIT`)"
            )
        trees.append(baseline)
    report: dict[str, Any] = {"plan": plan_to_json(plan), "machine": machine_info(), "results": [], "unavailable": {}}
    plan_measurements = measurements(plan)
    log(f"sampling: one fresh process per measurement and repeat, interleaved ({trees[0]})")
    replies, failed = collect(plan, plan_measurements, trees[0], log)

    by_key: dict[tuple[Any, ...], dict[str, Any] | None] = {}
    section = None
    for m, samples in zip(plan_measurements, replies):
        if m.section != section:
            section = m.section
            log(section)
        reason = m.unavailable or failed.get(m.label)
        if reason is not None:
            report["unavailable"][m.label] = reason
            log(f"  {m.label:<34} not measured: {reason}")
            by_key[m.key] = None
            continue
        by_key[m.key] = result = _result(m, samples)
        report["results"].append(result)
        log(_line(m.label, result))

    report["ratios"] = ratios = _ratios(plan, by_key)
    report["targets"] = targets = _targets(ratios)
    log("ratios:")
    for key, value in ratios.items():
        log(f"  {key:<44} {value:>8.2f}")
    log("targets:")
    for key, (value, bound, met) in targets.items():
        log(f"  {key:<44} {value:>8.2f} (bound {bound}) {'met' if met else 'NOT met'}")
    if len(trees) > 1:
        report["baseline"] = paired_comparison(plan, plan_measurements, trees, log)
    report["machine"]["load_average_after"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    return report


def _rate(result: dict[str, Any] | None) -> float | None:
    return None if result is None else result["env_steps_per_s"]


def _ratios(plan: BenchmarkPlan, by_key: dict[tuple[Any, ...], dict[str, Any] | None]) -> dict[str, float]:
    pz, pz_nsb, mpe = by_key.get(("pettingzoo", "random")), by_key.get(("pettingzoo", "nsb")), by_key.get(("mpe",))
    batched = {b: by_key.get(("batched", b, "random")) for b in plan.batch_sizes}
    batched_nsb = {b: by_key.get(("batched", b, "nsb")) for b in plan.batch_sizes}
    vmas = {}
    for b in plan.batch_sizes:
        runs = [r for r in (by_key.get(("vmas", b, t)) for t in (None, 1)) if r is not None]
        vmas[b] = max(runs, key=_rate) if runs else None
    vessels = {n: by_key.get(("vessels", n)) for n in plan.vessel_counts}
    out: dict[str, float] = {}
    if pz and mpe:
        out["pettingzoo / mpe_simple_spread"] = _rate(pz) / _rate(mpe)
    for b, result in batched.items():
        if result and vmas.get(b):
            out[f"batched B={b} / vmas_navigation B={b}"] = _rate(result) / _rate(vmas[b])
    if pz and pz_nsb:
        out["pettingzoo: NSB step cost / random step cost - 1"] = _rate(pz) / _rate(pz_nsb) - 1.0
    for b, result in batched.items():
        if result and batched_nsb.get(b):
            out[f"batched B={b}: NSB step cost / random - 1"] = _rate(result) / _rate(batched_nsb[b]) - 1.0
    if vessels.get(8) and vessels.get(64):
        out["us per vessel-step, 64 vessels / 8 vessels"] = vessels[64]["us_per_vessel_step"] / vessels[8]["us_per_vessel_step"]
    return out


def _targets(ratios: dict[str, float]) -> dict[str, tuple[float, float, bool]]:
    bounds = {
        "pettingzoo / mpe_simple_spread": (10.0, True),
        "batched B=4096 / vmas_navigation B=4096": (5.0, True),
        "batched B=64 / vmas_navigation B=64": (5.0, True),
        "pettingzoo: NSB step cost / random step cost - 1": (0.5, False),
        "us per vessel-step, 64 vessels / 8 vessels": (3.0, False),
    }
    out = {}
    for key, (bound, at_least) in bounds.items():
        if key in ratios:
            value = ratios[key]
            out[key] = (value, bound, value >= bound if at_least else value <= bound)
    return out


def write_json(report: dict[str, Any], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")


if __name__ == "__main__":
    sys.exit(_worker_main(sys.argv[1:]))
