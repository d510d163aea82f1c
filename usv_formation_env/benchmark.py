"""Throughput of the environments, side by side with PettingZoo MPE and VMAS: ``usv-formation benchmark``.

Every measurement runs the same loop: draw random actions from a seeded generator,
step, reset whatever finished, for a fixed number of steps after a warm-up; it is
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
- ``mpe``: PettingZoo MPE ``simple_spread`` with N = 8 (mpe2), random discrete actions.
- ``vmas``: VMAS ``navigation`` with 8 agents on CPU for each B, random actions in
  [-1, 1]; measured with torch's default thread count and with one thread, and the
  faster is compared (which one wins depends on B and on the machine's other load).

MPE and VMAS need the ``bench`` extra (``pip install -e ".[bench]"``); each runs in a
subprocess of its own so that its thread pools and ours do not share a process. The
physics differ (MPE and VMAS integrate point masses; this env a 3-DOF vessel model with
10 RK4 steps, a maneuvering controller and obstacle distances per decision step), so
the ratios measure what a learner gets per second, not equal work.
"""

from __future__ import annotations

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

__all__ = ["BenchmarkPlan", "machine_info", "run_benchmark"]

N_AGENTS = 8
SCENARIO = "paper2006"


@dataclass(frozen=True)
class BenchmarkPlan:
    """What to measure and how long (steps per repeat per measurement)."""

    batch_sizes: tuple[int, ...] = (1, 64, 1024, 4096)
    vessel_counts: tuple[int, ...] = (4, 8, 16, 32, 64)
    repeats: int = 5
    seconds_per_repeat: float = 1.0  # the step count of a measurement is calibrated to this (at least 3 steps)
    competitors: bool = True
    overrides: tuple[str, ...] = ()  # KEY=VALUE config changes of every env measured here (the CLI's --set)

    @classmethod
    def quick(cls) -> BenchmarkPlan:
        """A few seconds: every measurement runs, with tiny budgets (for CI)."""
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


def _timed(step: Callable[[], None], plan: BenchmarkPlan, warmup: int, repeats: int | None = None) -> tuple[int, list[float]]:
    """(steps per repeat, seconds of each repeat): the warm-up steps, then steps calibrated to the plan's seconds."""
    for _ in range(warmup):
        step()
    steps, start = 0, time.perf_counter()
    while steps < 3 or time.perf_counter() - start < 0.5 * plan.seconds_per_repeat:
        step()
        steps += 1
    steps = max(3, 2 * steps)  # counted over half a repeat
    seconds = []
    repeats = plan.repeats if repeats is None else repeats
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            step()
        seconds.append(time.perf_counter() - start)
    return steps, seconds


def _result(name: str, seconds: list[float], steps: int, batch: int, agents: int, **extra: Any) -> dict[str, Any]:
    rates = [steps * batch / s for s in seconds]
    median = statistics.median(rates)
    return {
        "name": name,
        "batch": batch,
        "agents": agents,
        "steps_per_repeat": steps,
        "repeats": len(seconds),
        "env_steps_per_s": median,
        "env_steps_per_s_min": min(rates),
        "env_steps_per_s_max": max(rates),
        "vessel_steps_per_s": median * agents,
        "us_per_vessel_step": 1e6 / (median * agents),
        **extra,
    }


# --------------------------------------------------------------------------- this project
def _config(plan: BenchmarkPlan, **mission: Any) -> Any:
    """The benchmark scenario with the keyword overrides ``mission``, then the plan's ``KEY=VALUE`` overrides."""
    from .config import apply_overrides
    from .scenarios import make_config

    return apply_overrides(make_config(SCENARIO, **mission), plan.overrides)


def measure_pettingzoo(plan: BenchmarkPlan, policy: str = "random", n_vessels: int = N_AGENTS) -> dict[str, Any]:
    """The PettingZoo env, one episode at a time, random or NSB actions."""
    import usv_formation_env as usv
    from baselines import NSBPolicy

    overrides: dict[str, Any] = {}
    if n_vessels != N_AGENTS:
        base = usv.make_config(SCENARIO)
        size = max(base.formation.size, 1.2 * n_vessels * base.guidance.safe_distance / (2 * math.pi))
        spread = max(base.initial.spread, base.initial.spread * math.sqrt(n_vessels / N_AGENTS))
        overrides = {"n_vessels": n_vessels, "formation": {"size": size}, "config": {"initial": {"spread": spread}}}
    env = usv.parallel_env(config=_config(plan, **overrides), action_mode="velocity")
    rng = np.random.default_rng(0)
    agents = env.possible_agents
    nsb = NSBPolicy(env) if policy == "nsb" else None
    box = {"obs": env.reset(seed=0)[0]}

    def step() -> None:
        if not env.agents:
            box["obs"] = env.reset()[0]
        if nsb is None:
            draws = rng.uniform(-1.0, 1.0, size=(len(agents), 2)).astype(np.float32)
            actions = {a: draws[i] for i, a in enumerate(agents)}
        else:
            actions = nsb(box["obs"])
        box["obs"] = env.step(actions)[0]

    steps, seconds = _timed(step, plan, warmup=20)
    return _result(f"pettingzoo_{policy}" if policy == "nsb" else "pettingzoo", seconds, steps, 1, n_vessels)


def measure_batched(plan: BenchmarkPlan, batch: int, policy: str = "random") -> dict[str, Any]:
    """The batched env with B episodes (automatic reset), random or NSB actions."""
    import usv_formation_env as usv

    env = usv.batched_env(config=_config(plan), num_envs=batch, action_mode="velocity")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    shape = (batch, env.n_vessels, 2)

    def step() -> None:
        actions = env.nsb_action() if policy == "nsb" else rng.uniform(-1.0, 1.0, size=shape).astype(np.float32)
        env.step(actions)

    steps, seconds = _timed(step, plan, warmup=2)
    return _result("batched_nsb" if policy == "nsb" else "batched", seconds, steps, batch, env.n_vessels)


# --------------------------------------------------------------------------- competitors (run in subprocesses)
def _worker_mpe(plan: BenchmarkPlan) -> dict[str, Any]:
    from mpe2 import simple_spread_v3

    env = simple_spread_v3.parallel_env(N=N_AGENTS)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    agents = env.possible_agents

    def step() -> None:
        if not env.agents:
            env.reset()
        draws = rng.integers(0, 5, size=len(agents))
        env.step({a: int(draws[i]) for i, a in enumerate(agents)})

    steps, seconds = _timed(step, plan, warmup=20)
    return _result("mpe_simple_spread", seconds, steps, 1, N_AGENTS)


def _worker_vmas(plan: BenchmarkPlan, batch: int, threads: int | None) -> dict[str, Any]:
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

    steps, seconds = _timed(step, plan, warmup=2, repeats=max(1, min(plan.repeats, 3)))
    return _result("vmas_navigation", seconds, steps, batch, N_AGENTS, torch_threads=torch.get_num_threads())


def _run_worker(kind: str, plan: BenchmarkPlan, **kwargs: Any) -> dict[str, Any] | str:
    """Run a competitor measurement in a fresh interpreter; the result, or the reason it could not run."""
    payload = json.dumps({"kind": kind, "plan": plan.__dict__, "kwargs": kwargs})
    proc = subprocess.run(
        [sys.executable, "-m", "usv_formation_env.benchmark", payload], capture_output=True, text=True, timeout=1800
    )
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        return lines[-1] if lines else f"exit status {proc.returncode}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _available(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


# --------------------------------------------------------------------------- the run
def run_benchmark(plan: BenchmarkPlan, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Every measurement of the plan; returns the JSON-ready report (results, ratios, targets)."""
    report: dict[str, Any] = {"plan": plan.__dict__, "machine": machine_info(), "results": [], "unavailable": {}}
    results: list[dict[str, Any]] = report["results"]

    def add(result: dict[str, Any] | str, label: str) -> dict[str, Any] | None:
        if isinstance(result, str):
            report["unavailable"][label] = result
            log(f"  {label:<34} not measured: {result}")
            return None
        results.append(result)
        log(
            f"  {label:<34} {result['env_steps_per_s']:>12,.0f} env-steps/s {result['vessel_steps_per_s']:>14,.0f} vessel-steps/s"
            f" {result['us_per_vessel_step']:>8.2f} us/vessel-step"
        )
        return result

    log("this project (paper2006, 8 vessels, velocity actions):")
    pz = add(measure_pettingzoo(plan), "PettingZoo env, random")
    pz_nsb = add(measure_pettingzoo(plan, "nsb"), "PettingZoo env, NSB policy")
    batched = {b: add(measure_batched(plan, b), f"batched env B={b}, random") for b in plan.batch_sizes}
    batched_nsb = {b: add(measure_batched(plan, b, "nsb"), f"batched env B={b}, NSB policy") for b in plan.batch_sizes}
    log("cost per vessel-step of the PettingZoo env by fleet size:")
    vessels = {n: add(measure_pettingzoo(plan, n_vessels=n), f"PettingZoo env, {n} vessels") for n in plan.vessel_counts}

    mpe = None
    vmas: dict[int, dict[str, Any] | None] = {}
    if plan.competitors:
        log("competitors (8 agents, CPU, random actions):")
        if _available("mpe2"):
            mpe = add(_run_worker("mpe", plan), "MPE simple_spread N=8")
        else:
            add('mpe2 is not installed (pip install -e ".[bench]")', "MPE simple_spread N=8")
        for b in plan.batch_sizes:
            if not _available("vmas"):
                add('vmas is not installed (pip install -e ".[bench]")', f"VMAS navigation B={b}")
                continue
            runs = [add(_run_worker("vmas", plan, batch=b, threads=t), f"VMAS navigation B={b}, torch threads {t or 'default'}")
                    for t in (None, 1)]  # fmt: skip
            runs = [r for r in runs if r is not None]
            vmas[b] = max(runs, key=lambda r: r["env_steps_per_s"]) if runs else None

    report["machine"]["load_average_after"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    report["ratios"] = ratios = _ratios(pz, pz_nsb, batched, batched_nsb, vessels, mpe, vmas)
    report["targets"] = targets = _targets(ratios)
    log("ratios:")
    for key, value in ratios.items():
        log(f"  {key:<44} {value:>8.2f}")
    log("targets (issue 4):")
    for key, (value, bound, met) in targets.items():
        log(f"  {key:<44} {value:>8.2f} (bound {bound}) {'met' if met else 'NOT met'}")
    return report


def _rate(result: dict[str, Any] | None) -> float | None:
    return None if result is None else result["env_steps_per_s"]


def _ratios(pz, pz_nsb, batched, batched_nsb, vessels, mpe, vmas) -> dict[str, float]:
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


def _worker_main(argv: Sequence[str]) -> int:
    spec = json.loads(argv[0])
    plan = BenchmarkPlan(**{k: tuple(v) if isinstance(v, list) else v for k, v in spec["plan"].items()})
    result = _worker_mpe(plan) if spec["kind"] == "mpe" else _worker_vmas(plan, **spec["kwargs"])
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(_worker_main(sys.argv[1:]))
