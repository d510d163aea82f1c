"""Golden trajectories of the batched env: record them, or check the tree against them.

A refactoring of the step must leave every trajectory bit for bit as it was. This script
runs, for every registered scenario, every action mode and both backends, two episodes
(seeds 3 and 11) from reset to a few steps past the automatic reset, with actions drawn
from a fixed generator (NSB's action plus noise where NSB applies, uniform in thrust
mode), and digests everything the env returns: observations, rewards, terminated and
truncated flags, every info array, and the final metrics of the finished episodes.

    python scripts/golden_trajectories.py --write    # record tests/golden/trajectories.json
    python scripts/golden_trajectories.py            # compare the tree with the record
    python scripts/golden_trajectories.py --add-missing  # record what the record lacks

A scenario registered after the record was written is compared with nothing until
``--add-missing`` records it (the cases already recorded stay as they were). Each case
keeps a running digest after its first FIRST_CHECKPOINT steps (the quick check of
``tests/test_golden.py`` runs that far) and every CHECKPOINT_EVERY steps (which locate a
divergence); ``--add-missing`` also adds the first one to cases recorded before it
existed. ``--write`` refuses to replace a record of this machine whose episodes differ
from the tree's: a new record is for a new machine or new cases, not for a change of the
step (``--force`` replaces it anyway).

The digests are exact, so they hold only on the machine and library versions that wrote
them (floating-point results of numpy's SIMD functions and of LLVM differ between CPUs);
the record stores that fingerprint, and ``tests/test_golden.py`` compares only where it
matches.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

import usv_formation_env as usv

RECORD = Path(__file__).resolve().parents[1] / "tests" / "golden" / "trajectories.json"
SEEDS = (3, 11)
EXTRA_STEPS = 5  # steps after the automatic reset, to cover the restart
CHECKPOINT_EVERY = 100  # a running digest every this many steps, to locate a divergence
FIRST_CHECKPOINT = 20  # and one after this many steps ("first"): the quick check runs this far


def machine_fingerprint() -> dict[str, str]:
    """What exact floating-point results depend on: CPU model, numpy and numba versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import numba

        numba_version = numba.__version__
    except ImportError:
        numba_version = "none"
    return {"cpu": cpu, "python": platform.python_version(), "numpy": np.__version__, "numba": numba_version}


def _flatten(prefix: str, value: Any) -> Iterator[tuple[str, np.ndarray]]:
    if isinstance(value, Mapping):
        for key in sorted(value):
            yield from _flatten(f"{prefix}/{key}", value[key])
    else:
        yield prefix, np.ascontiguousarray(np.asarray(value))


def _digest_into(digest: Any, name: str, value: Any) -> None:
    for key, array in _flatten(name, value):
        digest.update(key.encode())
        digest.update(str(array.dtype).encode())
        digest.update(repr(array.shape).encode())
        digest.update(array.tobytes())


def run_case(scenario: str, mode: str, backend: str, max_steps: int | None = None) -> dict[str, Any]:
    """Digests of one (scenario, action mode, backend) run of len(SEEDS) episodes.

    ``max_steps`` stops early (a quick check of the first checkpoints only).
    """
    env = usv.batched_env(scenario=scenario, num_envs=len(SEEDS), action_mode=mode, config={"simulation": {"backend": backend}})
    rng = np.random.default_rng(12345)
    digest = hashlib.sha256()
    obs = env.reset(seed=list(SEEDS))
    _digest_into(digest, "reset/obs", obs)
    _digest_into(digest, "reset/infos", env.reset_infos)
    checkpoints: list[str] = []
    first = ""
    final_metrics: dict[str, Any] = {}
    steps = env.config.simulation.guidance_steps + EXTRA_STEPS
    if max_steps is not None:
        steps = min(steps, max_steps)
    for k in range(steps):
        noise = rng.uniform(-1.0, 1.0, size=(env.num_envs, env.n_vessels, 2)).astype(np.float32)
        if mode == "velocity":
            action = np.clip(env.nsb_action() + np.float32(0.05) * noise, -1.0, 1.0)
        elif mode == "residual":
            action = np.float32(0.3) * noise
        else:
            action = noise
        obs, reward, terminated, truncated, infos = env.step(action)
        _digest_into(digest, "obs", obs)
        _digest_into(digest, "reward", reward)
        _digest_into(digest, "terminated", terminated)
        _digest_into(digest, "truncated", truncated)
        _digest_into(digest, "infos", infos)
        if "done" in infos and not final_metrics:
            final_metrics = {
                key: np.asarray(value).tolist() for key, value in infos["metrics"].items()
            }  # the finished episodes' last metrics
        if k + 1 == FIRST_CHECKPOINT:
            first = digest.hexdigest()[:16]
        if (k + 1) % CHECKPOINT_EVERY == 0:
            checkpoints.append(digest.hexdigest()[:16])
    return {"digest": digest.hexdigest(), "first": first, "checkpoints": checkpoints, "final_metrics": final_metrics}


def run_mission_case(scenario: str, backend: str) -> dict[str, Any]:
    """Digest of :func:`usv_formation_env.rollout.run_mission` (the scripted NSB mission)."""
    from usv_formation_env.rollout import run_mission, summarize

    config = usv.make_config(scenario, config={"simulation": {"backend": backend}})
    record = run_mission(config, seed=list(SEEDS))
    digest = hashlib.sha256()
    summary: dict[str, Any] = {}
    for name in sorted(vars(record)):
        value = getattr(record, name)
        if isinstance(value, np.ndarray | Mapping):
            _digest_into(digest, name, value)
    for episode in range(len(SEEDS)):
        summary[str(episode)] = json.loads(json.dumps(summarize(record, episode), default=lambda v: np.asarray(v).tolist()))
    return {"digest": digest.hexdigest(), "summary": summary}


def cases() -> Iterator[tuple[str, str, str]]:
    for scenario in sorted(usv.SCENARIOS):
        for mode in ("velocity", "residual", "thrust"):
            for backend in ("numpy", "numba"):
                yield scenario, mode, backend


def record_all(
    progress: bool = True, max_steps: int | None = None, only: str = "", keys: set[str] | None = None, missions: bool = True
) -> dict[str, Any]:
    """Run the cases whose key contains ``only`` (and is in ``keys``, if given), then ``run_mission`` (if ``missions``)."""
    results: dict[str, Any] = {"machine": machine_fingerprint(), "env": {}, "run_mission": {}}
    for scenario, mode, backend in cases():
        key = f"{scenario}/{mode}/{backend}"
        if only not in key or (keys is not None and key not in keys):
            continue
        results["env"][key] = run_case(scenario, mode, backend, max_steps)
        if progress:
            print(f"{key}: {results['env'][key]['digest'][:16]}", flush=True)
    if max_steps is not None or not missions:
        return results
    for backend in ("numpy", "numba"):
        if only not in f"paper2006/{backend}":
            continue
        key = f"paper2006/{backend}"
        results["run_mission"][key] = run_mission_case("paper2006", backend)
        if progress:
            print(f"run_mission {key}: {results['run_mission'][key]['digest'][:16]}", flush=True)
    return results


def differing(stored: dict[str, Any], results: dict[str, Any]) -> list[str]:
    """The cases that both hold whose whole episodes differ: the env cases' digests (of everything the env returned,
    the final metrics included) and the ``run_mission`` records."""
    env = [k for k, case in results["env"].items() if k in stored["env"] and stored["env"][k]["digest"] != case["digest"]]
    missions = [k for k, v in results["run_mission"].items() if k in stored["run_mission"] and stored["run_mission"][k] != v]
    return env + [f"run_mission {k}" for k in missions]


def _changed_cases(record: Path, results: dict[str, Any]) -> list[str]:
    """:func:`differing` against the record ``--write`` would replace, if it is this machine's (else nothing)."""
    if not record.is_file():
        return []
    stored = json.loads(record.read_text())
    return differing(stored, results) if stored["machine"] == results["machine"] else []


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="record the trajectories (default: compare with the record)")
    parser.add_argument("--record", type=Path, default=RECORD, help="the record file (default: %(default)s)")
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help=f"quick check: compare only the checkpoints of the first STEPS steps (a multiple of {CHECKPOINT_EVERY})",
    )
    parser.add_argument(
        "--only",
        default="",
        help="run (or with --add-missing, add) only the cases whose key (scenario/mode/backend) contains this text",
    )
    parser.add_argument(
        "--add-missing",
        action="store_true",
        help="record, in full, only the cases the record lacks (scenarios registered since) and add them to it; "
        f"add the digest after {FIRST_CHECKPOINT} steps to the cases recorded without it",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="with --write: replace the record even where its episodes differ from this tree's",
    )
    args = parser.parse_args(argv)
    if args.add_missing:
        stored = json.loads(args.record.read_text())
        if stored["machine"] != machine_fingerprint():
            parser.error(f"the record was written on {stored['machine']}: add cases on that machine, or --write anew")
        missing = {f"{s}/{m}/{b}" for s, m, b in cases() if args.only in f"{s}/{m}/{b}"} - set(stored["env"])
        added = record_all(keys=missing, missions=False)["env"] if missing else {}
        stored["env"].update(added)
        firsts = [k for k, case in stored["env"].items() if "first" not in case and args.only in k]
        for key in firsts:
            stored["env"][key]["first"] = run_case(*key.split("/"), max_steps=FIRST_CHECKPOINT)["first"]
        args.record.write_text(json.dumps(stored, indent=1) + "\n")
        print(f"added {len(added)} cases and the first checkpoint of {len(firsts)} cases to {args.record}")
        return 0
    stored = None if args.write else json.loads(args.record.read_text())
    results = record_all(max_steps=args.steps, only=args.only, keys=None if stored is None else set(stored["env"]))
    if args.write:
        if args.steps is not None or args.only:
            parser.error("--write records every case in full: drop --steps and --only")
        changed = _changed_cases(args.record, results)
        if changed and not args.force:
            print(
                f"not written: {len(changed)} recorded cases differ from this tree ({', '.join(changed)}); --force replaces them"
            )
            return 1
        args.record.parent.mkdir(parents=True, exist_ok=True)
        args.record.write_text(json.dumps(results, indent=1) + "\n")
        print(f"wrote {args.record}" + (f" (replacing {len(changed)} cases that differed)" if changed else ""))
        return 0
    unrecorded = sorted(
        f"{s}/{m}/{b}" for s, m, b in cases() if f"{s}/{m}/{b}" not in stored["env"] and args.only in f"{s}/{m}/{b}"
    )
    if unrecorded:
        print(f"not in the record (compared with nothing; add them with --add-missing): {', '.join(unrecorded)}")
    if stored["machine"] != results["machine"]:
        print(f"warning: recorded on {stored['machine']}, this is {results['machine']}")
    if args.steps is not None:
        bad = [
            k for k, v in results["env"].items() if v["checkpoints"] != stored["env"][k]["checkpoints"][: len(v["checkpoints"])]
        ]
    else:
        bad = differing(stored, results)
    for key in bad:
        print(f"MISMATCH {key}")
    print("all equal" if not bad else f"{len(bad)} mismatches")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
