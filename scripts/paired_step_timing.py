"""Step cost of this tree against another checkout, both loaded in one process and timed in alternation.

``usv-formation benchmark --baseline-tree PATH`` samples each tree in fresh processes of about a second
each; on a shared host one such sample moves by 10-20 % with the neighbours' load, more than the
differences a refactoring of the step makes. Here both packages live in one interpreter (this tree's as
``usv_this``, the other as ``usv_base``), each steps its own batched env on ``paper2006``, and short
chunks of steps of the two alternate, so that both see the same load; the report gives the median and
the fastest chunk of each and their ratios (> 1: this tree is faster).

    git worktree add /tmp/base 8170426
    python scripts/paired_step_timing.py /tmp/base --batch 1 --policy random
    python scripts/paired_step_timing.py /tmp/base --batch 1 --policy nsb
    python scripts/paired_step_timing.py /tmp/base --env pettingzoo --policy random

Chunks are timed in CPU time of the calling thread for batches below the compiled backend's
parallel threshold (16 episodes, serial loops), in wall time from there on (the loops run on every
core). The two packages' numba caches go to a directory of their own (``--cache-dir``): numba's
cache records the module name a loop was compiled under, which differs here from a normal import.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import sys
import time
from pathlib import Path

THIS_TREE = Path(__file__).resolve().parents[1]


def load_package(name: str, tree: Path):
    """The ``usv_formation_env`` package of ``tree``, imported under ``name``."""
    root = tree / "usv_formation_env"
    spec = importlib.util.spec_from_file_location(name, root / "__init__.py", submodule_search_locations=[str(root)])
    if spec is None or spec.loader is None:
        raise SystemExit(f"no usv_formation_env package in {tree}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def chunk_timer(package, env_kind: str, batch: int, policy: str, steps: int, clock):
    """A function that steps a fresh env ``steps`` times and returns the cost per step, us.

    ``env_kind``: ``batched`` (``batch`` episodes, ``paper2006``) or ``pettingzoo`` (one
    ``paper2006`` episode, reset when over; ``nsb`` acts through the env's batch core's
    ``nsb_action``, since the ``baselines`` package cannot be loaded twice).
    """
    import numpy as np

    rng = np.random.default_rng(0)
    count = [0]
    if env_kind == "batched":
        env = package.batched_env(num_envs=batch, scenario="paper2006")
        env.reset(seed=0)
        actions = rng.uniform(-1.0, 1.0, size=(64, batch, env.n_vessels, 2)).astype(np.float32)

        def one_step() -> None:
            env.step(env.nsb_action() if policy == "nsb" else actions[count[0] % 64])

    else:
        env = package.parallel_env(scenario="paper2006", action_mode="velocity")
        env.reset(seed=0)
        agents = env.possible_agents
        draws = rng.uniform(-1.0, 1.0, size=(64, len(agents), 2)).astype(np.float32)

        def one_step() -> None:
            if not env.agents:
                env.reset()
            if policy == "nsb":
                command = env.batch.nsb_action()[0]
                env.step({a: command[i] for i, a in enumerate(agents)})
            else:
                env.step({a: draws[count[0] % 64, i] for i, a in enumerate(agents)})

    def chunk() -> float:
        start = clock()
        for _ in range(steps):
            one_step()
            count[0] += 1
        return (clock() - start) / steps / 1e3

    chunk()  # compiles or loads the loops, warms the caches
    return chunk


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("baseline", type=Path, help="the other checkout (a tree with usv_formation_env/)")
    parser.add_argument("--env", choices=("batched", "pettingzoo"), default="batched", help="the env stepped")
    parser.add_argument("--batch", type=int, default=1, help="episodes per batch of the batched env (default: %(default)s)")
    parser.add_argument("--policy", choices=("random", "nsb"), default="random")
    parser.add_argument("--chunks", type=int, default=80, help="chunks timed per tree (default: %(default)s)")
    parser.add_argument("--steps", type=int, default=50, help="steps per chunk (default: %(default)s)")
    parser.add_argument("--cache-dir", default="/tmp/usv_paired_numba_cache", help="numba cache of both packages")
    args = parser.parse_args(argv)
    os.environ["NUMBA_CACHE_DIR"] = args.cache_dir  # before numba is imported by either package
    this, base = load_package("usv_this", THIS_TREE), load_package("usv_base", args.baseline.resolve())
    serial = args.env == "pettingzoo" or args.batch < 16
    clock = time.thread_time_ns if serial else time.perf_counter_ns
    timers = {
        "this": chunk_timer(this, args.env, args.batch, args.policy, args.steps, clock),
        "base": chunk_timer(base, args.env, args.batch, args.policy, args.steps, clock),
    }
    costs: dict[str, list[float]] = {"this": [], "base": []}
    for k in range(args.chunks):
        for name in ("this", "base") if k % 2 == 0 else ("base", "this"):
            costs[name].append(timers[name]())
    med = {name: statistics.median(c) for name, c in costs.items()}
    best = {name: min(c) for name, c in costs.items()}
    print(
        f"{args.env} B={1 if args.env == 'pettingzoo' else args.batch} {args.policy}, {args.chunks} chunks of {args.steps} steps per tree, "
        f"{'thread CPU' if serial else 'wall'} time per step: this tree median {med['this']:.1f} us "
        f"(fastest {best['this']:.1f}), {args.baseline} median {med['base']:.1f} us (fastest {best['base']:.1f}); "
        f"speed this / baseline: {med['base'] / med['this']:.3f} by median, {best['base'] / best['this']:.3f} by fastest"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
