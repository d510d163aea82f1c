"""Throughput of the simulation core: simulated vessel-seconds per wall-clock second.

Times ``FleetSimulation.guidance`` + ``FleetSimulation.step`` (NSB guidance, the
maneuvering controller and RK4 physics) on the ``paper2006`` config for batches of B
episodes. Each batch size is reset from seeds 0..B-1 (not timed), advanced a few
warm-up steps, then timed over ``--repeats`` runs of ``--steps`` guidance steps each;
the table reports the median and the min/max over the repeats. A run of 20 guidance
steps (2 s) holds exactly one periodic slot re-assignment (every 2 s), so every repeat
does the same work.

    python scripts/benchmark_core.py                      # B = 1, 64, 1024
    python scripts/benchmark_core.py --json results/benchmark_core.json
    python scripts/benchmark_core.py --quick              # a few steps, for CI

This is a measurement, not a test: nothing here fails on a slow machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from usv_formation_env import FleetSimulation, make_config
from usv_formation_env.benchmark import machine_info as benchmark_machine_info


def machine_info() -> dict[str, Any]:
    """Where the figures came from: the benchmark command's machine record, numpy's version on top."""
    info = benchmark_machine_info()
    info["numpy"] = info["versions"]["numpy"]
    return info


def benchmark(scenario: str, batch_size: int, steps: int, repeats: int, warmup: int, backend: str) -> dict[str, Any]:
    """Time ``repeats`` runs of ``steps`` guidance steps of a batch of ``batch_size`` episodes."""
    config = make_config(scenario, config={"simulation": {"backend": backend}})
    sim = FleetSimulation(config, batch_size=batch_size)
    state = sim.reset(list(range(batch_size)))
    for _ in range(warmup):
        state, _ = sim.step(state, sim.guidance(state).velocity)
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(steps):
            state, _ = sim.step(state, sim.guidance(state).velocity)
        seconds.append(time.perf_counter() - start)
    vessel_seconds = batch_size * config.n_vessels * steps * config.simulation.guidance_dt
    rates = [vessel_seconds / s for s in seconds]
    return {
        "backend": sim.backend.name,
        "batch_size": batch_size,
        "n_vessels": config.n_vessels,
        "guidance_steps": steps,
        "repeats": repeats,
        "simulated_s_per_repeat": steps * config.simulation.guidance_dt,
        "wall_s_median": statistics.median(seconds),
        "vessel_s_per_wall_s_median": statistics.median(rates),
        "vessel_s_per_wall_s_min": min(rates),
        "vessel_s_per_wall_s_max": max(rates),
        "ms_per_guidance_step_median": 1e3 * statistics.median(seconds) / steps,
    }


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 64, 1024], metavar="B", help="default: 1 64 1024")
    parser.add_argument("--steps", type=int, default=None, help="guidance steps per repeat (default: 200 for B=1, 20 for B>=64)")
    parser.add_argument("--repeats", type=int, default=5, help="timed repeats per batch size (default: 5)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed guidance steps first (default: 3)")
    parser.add_argument("--scenario", default="paper2006")
    parser.add_argument(
        "--backends", nargs="+", default=["numpy", "numba"], choices=["numpy", "numba"], help="default: numpy numba"
    )
    parser.add_argument("--json", type=Path, default=None, metavar="PATH", help="also write the results as JSON")
    parser.add_argument("--quick", action="store_true", help="2 steps x 1 repeat per batch size (a smoke run for CI)")
    args = parser.parse_args(argv)
    if any(b < 1 for b in args.batch_sizes):
        parser.error(f"--batch-sizes must be >= 1, got {args.batch_sizes}")
    for name in ("steps", "repeats"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name} must be >= 1, got {value}")
    if args.warmup < 0:
        parser.error(f"--warmup must be >= 0, got {args.warmup}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    machine = machine_info()
    print(f"{machine['date']}  {machine['cpu']}  ({machine['cores']} cores)")
    print(f"{machine['platform']}  python {machine['python']}  numpy {machine['numpy']}")
    print(f"scenario {args.scenario}: NSB guidance + maneuvering control + RK4, per guidance step; backends {args.backends}\n")
    header = f"{'backend':>8} {'B':>6} {'steps':>6} {'ms/step':>9} {'vessel-s / wall-s (median)':>27} {'min':>10} {'max':>10}"
    print(header)
    print("-" * len(header))
    results = []
    for backend, batch_size in ((k, b) for k in args.backends for b in args.batch_sizes):
        if args.quick:
            steps, repeats, warmup = 2, 1, 1
        else:
            steps = args.steps if args.steps is not None else (200 if batch_size == 1 else 20)
            repeats, warmup = args.repeats, args.warmup
        r = benchmark(args.scenario, batch_size, steps, repeats, warmup, backend)
        results.append(r)
        print(
            f"{backend:>8} {batch_size:>6} {steps:>6} {r['ms_per_guidance_step_median']:>9.2f} {r['vessel_s_per_wall_s_median']:>27,.0f}"
            f" {r['vessel_s_per_wall_s_min']:>10,.0f} {r['vessel_s_per_wall_s_max']:>10,.0f}",
            flush=True,
        )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        payload = {"scenario": args.scenario, "quick": args.quick, "machine": machine, "results": results}
        args.json.write_text(json.dumps(payload, indent=2) + "\n")
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
