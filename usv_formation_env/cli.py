"""Command-line interface: ``usv-formation <command> [options]``.

Commands:

- ``reproduce --out DIR [--seed S] [--scenario NAME] [--no-animation] [--max-time T]``:
  runs the scenario (default: the paper's case study ``paper2006``) under NSB guidance
  and writes the paper's Figs. 3-7 as PNG, ``mission.gif`` and ``metrics.json`` into DIR.
- ``check [--scenario NAME] [--seeds N] [--first-seed S] [--json PATH]``:
  runs N seeds in one batch and applies the acceptance checks of
  :mod:`usv_formation_env.acceptance`; exit status 1 if any seed fails one.
- ``evaluate --policy NAME ... --scenario NAME ... --episodes K --seed S [--json PATH]
  [--csv PATH] [--plot PATH] [--video-episodes N --video-dir DIR] [--batched]``: scores policies on
  the same seeds through the PettingZoo env, or with ``--batched`` all the seeds as one
  batch of the env core (:mod:`usv_formation_env.evaluation`).
- ``benchmark [--quick] [--json PATH] [--no-competitors] [--baseline-tree PATH] [--set KEY=VALUE ...]``: env-steps/s of the
  PettingZoo and batched envs beside MPE and VMAS (:mod:`usv_formation_env.benchmark`).
- ``soak --steps N [--seed S] [--num-envs B ...] [--segment-steps T] [--faults on|random|off] [--out PATH]
  [--plot PATH] [--set KEY=VALUE ...]``: the batched env under random legal missions and actions, checked for
  NaN/inf, lost episodes, exceptions and memory growth (:mod:`usv_formation_env.soak`); exit status 1 if a
  check fails.

Every command that runs missions takes ``--set KEY=VALUE`` (repeatable), which changes
one config field of the scenario (:func:`~usv_formation_env.config.apply_overrides`),
e.g. ``--set guidance.activation=set_based --set n_vessels=12``; the overrides are
recorded in the command's JSON output (``"overrides"``). A procedural scenario runs
every seed in the world the env draws for that seed, overrides included.

Adding a command: write ``add_arguments(parser)`` and ``run(args) -> exit code`` (import
heavy dependencies inside ``run``) and add a :class:`Command` to :data:`COMMANDS`.
Errors a user can fix (a bad scenario name or config value) exit with status 2 and a
one-line message, a missing optional dependency with status 1 and the install command.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from .config import ConfigError, apply_overrides, config_to_dict, json_safe
from .procedural import episode_config
from .render import PlotDependencyError
from .scenarios import DEFAULT_SCENARIO, SCENARIOS, make_config

__all__ = ["COMMANDS", "Command", "apply_overrides", "build_parser", "main", "progress_reporter"]

PROG = "usv-formation"


@dataclass(frozen=True)
class Command:
    """A subcommand: its one-line help, how to declare its options, and what it runs.

    Attributes:
        help: one line shown by ``usv-formation --help``.
        add_arguments: declares the options on the subcommand's parser.
        run: runs the command on the parsed arguments and returns the exit status.
    """

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


@contextmanager
def progress_reporter(description: str, stream: TextIO | None = None, unit: str = "step") -> Iterator[Callable[[int, int], None]]:
    """A ``progress(step, total)`` callback: a tqdm bar if tqdm is installed, else a line every 10 %."""
    stream = sys.stderr if stream is None else stream
    try:
        from tqdm import tqdm
    except ImportError:
        tqdm = None
    if tqdm is not None:
        bars: list[Any] = []

        def update(step: int, total: int) -> None:
            if not bars:
                bars.append(tqdm(total=total, desc=description, unit=unit, file=stream, dynamic_ncols=True))
            bars[0].update(step - bars[0].n)

        try:
            yield update
        finally:
            for bar in bars:
                bar.close()
        return
    last_decile = [-1]

    def report(step: int, total: int) -> None:
        decile = (10 * step) // max(total, 1)
        if decile != last_decile[0]:
            last_decile[0] = decile
            print(f"{description}: {step}/{total} {unit}s ({100 * step / max(total, 1):.0f} %)", file=stream, flush=True)

    yield report


def _fmt(value: Any, unit: str = "", digits: int = 2) -> str:
    if value is None:
        return "n/a"
    return f"{value:.{digits}f}{(' ' + unit) if unit else ''}"


def _print_summary(metrics: dict[str, Any], stream: TextIO) -> None:
    offset = metrics.get("final_barycenter_offset_m") or [None, None]
    rows = [
        ("collisions", str(metrics["collisions"])),
        ("min vessel-vessel distance", _fmt(metrics["min_vessel_distance_m"], "m")),
        ("min vessel-obstacle distance", _fmt(metrics["min_obstacle_distance_m"], "m")),
        ("final formation error", _fmt(metrics["final_formation_error_m"], "m")),
        (
            "final barycenter error",
            f"{_fmt(metrics['final_barycenter_error_m'], 'm')} (offset n {_fmt(offset[0])}, e {_fmt(offset[1])} m)",
        ),
        (
            "final heading",
            f"{_fmt(metrics['final_heading_deg'], 'deg', 1)} (worst vessel "
            f"{_fmt(metrics.get('final_heading_error_deg'), 'deg', 1)} from facing into w)",
        ),
        ("final max |r|", _fmt(metrics["final_max_yaw_rate_rad_s"], "rad/s", 3)),
    ]
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"  {name:<{width}}  {value}", file=stream)


def _write_json(path: Path, payload: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(json_safe(payload), indent=2, allow_nan=False) + "\n")


SET_HELP = (
    "change a config field: a dotted path (guidance.activation, n_vessels, controller.k_p3) and a "
    "JSON value or a bare string; repeatable"
)


def add_set_argument(parser: argparse.ArgumentParser, help: str = SET_HELP) -> None:
    """``--set KEY=VALUE`` (repeatable) into ``overrides``, for :func:`~usv_formation_env.config.apply_overrides`."""
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help)


def _scenario_help(default: str) -> str:
    return f"registered scenario (default: {default}; known: {', '.join(SCENARIOS)})"


def _add_max_time_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--max-time",
        type=float,
        default=None,
        metavar="SECONDS",
        help="override the mission length, s (default: the scenario's; short missions are for smoke tests)",
    )


# --------------------------------------------------------------------------- reproduce
def _add_reproduce_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, type=Path, help="output directory (created if missing)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random initial configuration (default: 0)")
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO, help=_scenario_help(DEFAULT_SCENARIO))
    parser.add_argument("--no-animation", action="store_true", help="skip mission.gif")
    _add_max_time_argument(parser)
    add_set_argument(parser)


def run_reproduce(args: argparse.Namespace) -> int:
    """Simulate the scenario, write the figures, the animation and metrics.json, print a summary."""
    from .render import FIGURE_FILES, require_matplotlib, save_paper_figures
    from .rollout import run_mission, summarize

    start = time.perf_counter()
    mission = {} if args.max_time is None else {"max_time": args.max_time}
    config = apply_overrides(make_config(args.scenario, **mission), args.overrides)
    require_matplotlib()  # fail before simulating, not after
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    with progress_reporter(f"{args.scenario} seed {args.seed}") as progress:
        sim_start = time.perf_counter()
        episode = episode_config(config.world_sampler, config, args.seed)  # config itself for a fixed world
        record = run_mission(episode, seed=args.seed, progress=progress)
        sim_seconds = time.perf_counter() - sim_start
    print(f"rendering figures{'' if args.no_animation else ' and the animation'} into {out} ...", file=sys.stderr, flush=True)
    files = save_paper_figures(record, out, animation=not args.no_animation, label=args.scenario)

    metrics = {"scenario": args.scenario, "overrides": list(args.overrides), **summarize(record), "seed": args.seed}
    metrics["wall_time_s"] = time.perf_counter() - start
    metrics["timings_s"] = {"simulation": sim_seconds, **{key: f.seconds for key, f in files.items()}}
    metrics["config"] = config_to_dict(config)
    metrics_path = out / "metrics.json"
    _write_json(metrics_path, metrics)

    n_steps = len(record.time) - 1
    print(
        f"{args.scenario}, seed {args.seed}: {record.time[-1]:.0f} s of mission ({n_steps} guidance steps, "
        f"{config.n_vessels} vessels) simulated in {sim_seconds:.1f} s"
    )
    _print_summary(metrics, sys.stdout)
    render_seconds = sum(f.seconds for f in files.values())
    names = ", ".join([*(FIGURE_FILES[k] for k in files), metrics_path.name])
    print(f"wrote {names} into {out} (rendering {render_seconds:.1f} s, total {metrics['wall_time_s']:.1f} s)")
    return 0


# ------------------------------------------------------------------------------- check
def _add_check_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=DEFAULT_SCENARIO, help=_scenario_help(DEFAULT_SCENARIO))
    parser.add_argument("--seeds", type=int, default=20, help="number of seeds (default: 20)")
    parser.add_argument("--first-seed", type=int, default=0, help="first seed; seeds are consecutive (default: 0)")
    add_set_argument(parser)
    parser.add_argument("--json", type=Path, default=None, help="write per-seed results and the verdict as JSON")


def run_check(args: argparse.Namespace) -> int:
    """Run the scenario under NSB on many seeds (one batch) and apply the acceptance checks."""
    from .acceptance import AcceptanceBounds, check_mission
    from .rollout import run_mission

    if args.seeds < 1:
        raise ConfigError(f"--seeds={args.seeds} is invalid: must be >= 1")
    config = apply_overrides(make_config(args.scenario), args.overrides)
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    start = time.perf_counter()
    if config.world_sampler is None:
        with progress_reporter(f"{args.scenario}, {len(seeds)} seeds") as progress:
            record = run_mission(config, seed=seeds, progress=progress)
        results = check_mission(record)
    else:  # a procedural scenario: each seed has its own world, drawn as the env draws it
        results = []
        with progress_reporter(f"{args.scenario}, {len(seeds)} seeds") as progress:
            for k, seed in enumerate(seeds):
                record = run_mission(episode_config(config.world_sampler, config, seed), seed=seed)
                results.extend(check_mission(record))
                progress(k + 1, len(seeds))
    names = list(results[0]["checks"])
    header = f"{'seed':>5} {'coll':>4} {'min ves (m)':>11} {'min obs (m)':>11} {'form (m)':>8} {'bary (m)':>8} {'hdg err':>7} {'max |r|':>8}  failed"
    print(header)
    for r in results:
        failed = [k for k, ok in r["checks"].items() if not ok]
        print(
            f"{r['seed']:>5} {r['collisions']:>4} {_fmt(r['min_vessel_distance_m']):>11} {_fmt(r['min_obstacle_distance_m']):>11} "
            f"{_fmt(r['final_formation_error_m'], digits=3):>8} {_fmt(r['final_barycenter_error_m'], digits=3):>8} "
            f"{_fmt(r['final_heading_error_deg'], digits=1):>7} {_fmt(r['final_max_yaw_rate_rad_s'], digits=4):>8}  {', '.join(failed) or '-'}"
        )
    passed = all(r["passed"] for r in results)
    offsets = sorted({round(r["expected_offset_m"], 3) for r in results})
    expected = f"{offsets[0]:.3f} m" if len(offsets) == 1 else f"{offsets[0]:.3f}-{offsets[-1]:.3f} m (per seed)"
    print(
        f"{sum(r['passed'] for r in results)}/{len(results)} seeds pass all checks ({', '.join(names)}); "
        f"expected barycenter offset {expected} along w; {time.perf_counter() - start:.1f} s"
    )
    if args.json is not None:
        payload = {
            "scenario": args.scenario,
            "overrides": list(args.overrides),
            "seeds": seeds,
            "bounds": AcceptanceBounds().__dict__,
            "passed": passed,
            "episodes": results,
        }
        _write_json(args.json, payload)
    return 0 if passed else 1


# ---------------------------------------------------------------------------- evaluate
def _add_evaluate_arguments(parser: argparse.ArgumentParser) -> None:
    from .evaluation import policy_names

    parser.add_argument(
        "--policy",
        action="append",
        default=None,
        metavar="NAME",
        help=f"policy to score, repeatable (default: nsb, motor_schema and random; known: {', '.join(policy_names())})",
    )
    parser.add_argument(
        "--scenario",
        action="append",
        default=None,
        metavar="NAME",
        help=f"scenario, repeatable (default: {DEFAULT_SCENARIO}; known: {', '.join(SCENARIOS)})",
    )
    parser.add_argument("--episodes", type=int, default=20, help="episodes per policy and scenario (default: 20)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode; seeds are consecutive (default: 0)")
    parser.add_argument("--json", type=Path, default=None, help="write the summary (means and 95%% intervals) as JSON")
    parser.add_argument("--csv", type=Path, default=None, help="write every episode's metrics as CSV")
    parser.add_argument("--plot", type=Path, default=None, help="write a comparison plot (PNG; needs the plot extra)")
    parser.add_argument("--video-episodes", type=int, default=0, metavar="N", help="GIFs of the first N episodes of each policy")
    parser.add_argument("--video-dir", type=Path, default=None, help="directory of the GIFs (with --video-episodes)")
    parser.add_argument(
        "--batched",
        action="store_true",
        help="step all the seeds of a policy as one batch of the env core (the same metrics, faster; no videos)",
    )
    _add_max_time_argument(parser)
    add_set_argument(parser)


def run_evaluate(args: argparse.Namespace) -> int:
    """Score every policy on the same seeds of every scenario; print a table, write JSON/CSV/plot/videos."""
    from .evaluation import METRICS, PolicyUnavailableError, evaluate

    if args.episodes < 1:
        raise ConfigError(f"--episodes={args.episodes} is invalid: must be >= 1")
    if args.seed < 0:
        raise ConfigError(f"--seed={args.seed} is invalid: must be >= 0")
    if args.video_episodes and args.video_dir is None:
        raise ConfigError("--video-episodes needs --video-dir")
    if args.plot is not None or args.video_episodes:
        from .render import require_matplotlib

        require_matplotlib()  # fail before simulating, not after
    policies = args.policy or ["nsb", "motor_schema", "random"]
    scenarios = args.scenario or [DEFAULT_SCENARIO]
    seeds = list(range(args.seed, args.seed + args.episodes))
    start = time.perf_counter()
    try:
        with progress_reporter(f"evaluate {len(policies)} policies x {len(scenarios)} scenarios", unit="episode") as progress:
            result = evaluate(
                policies,
                scenarios,
                seeds,
                max_time=args.max_time,
                overrides=args.overrides,
                progress=progress,
                video_episodes=args.video_episodes,
                video_dir=args.video_dir,
                batched=args.batched,
            )
    except PolicyUnavailableError as exc:
        print(f"{PROG} evaluate: error: {exc}", file=sys.stderr)
        return 1
    for scenario in scenarios:
        print(
            f"\n{scenario}: {len(seeds)} episodes per policy, seeds {seeds[0]}-{seeds[-1]}; mean [95% interval] "
            "(Student t; Wilson for success)\n"
        )
        print(result.table(scenario))
        times = ", ".join(f"{p} {result.seconds[(scenario, p)]:.1f} s" for p in policies)
        print(f"\nwall time: {times}")
    if args.json is not None:
        _write_json(args.json, {**result.to_json(), "overrides": list(args.overrides)})
    if args.csv is not None:
        result.write_csv(args.csv)
    if args.plot is not None:
        result.plot(args.plot)
    written = [str(p) for p in (args.json, args.csv, args.plot) if p is not None] + [str(v) for v in result.videos]
    print(
        f"{len(METRICS)} metrics, {len(policies) * len(scenarios) * len(seeds)} episodes in "
        f"{time.perf_counter() - start:.1f} s" + (f"; wrote {', '.join(written)}" if written else "")
    )
    return 0


# --------------------------------------------------------------------------- benchmark
def _add_benchmark_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true", help="tiny budgets, a few seconds (checks that it runs; for CI)")
    parser.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the results, ratios and machine as JSON")
    parser.add_argument("--no-competitors", action="store_true", help="skip MPE and VMAS")
    parser.add_argument("--repeats", type=int, default=None, help="timed repeats per measurement (default: 5; quick: 1)")
    parser.add_argument("--seconds", type=float, default=None, help="seconds per repeat (default: 1; quick: 0.05)")
    parser.add_argument(
        "--baseline-tree",
        type=Path,
        default=None,
        metavar="PATH",
        help="also compare this project's envs with usv_formation_env imported from the checkout at PATH: a worker"
        " process per tree, chunks of steps timed in turn; reports this tree's speed / the baseline's per measurement",
    )
    add_set_argument(parser)


def run_benchmark(args: argparse.Namespace) -> int:
    """Measure the envs' throughput (and MPE's and VMAS's when the bench extra is installed)."""
    import dataclasses

    from .benchmark import SCENARIO, BenchmarkPlan, write_json
    from .benchmark import run_benchmark as _run

    apply_overrides(make_config(SCENARIO), args.overrides)  # fail on a bad override before measuring
    plan = BenchmarkPlan.quick() if args.quick else BenchmarkPlan()
    plan = dataclasses.replace(plan, overrides=tuple(args.overrides))
    if args.repeats is not None:
        if args.repeats < 1:
            raise ConfigError(f"--repeats={args.repeats} is invalid: must be >= 1")
        plan = dataclasses.replace(plan, repeats=args.repeats)
    if args.seconds is not None:
        if not args.seconds > 0:
            raise ConfigError(f"--seconds={args.seconds} is invalid: must be > 0")
        plan = dataclasses.replace(plan, seconds_per_repeat=args.seconds)
    if args.no_competitors:
        plan = dataclasses.replace(plan, competitors=False)
    if args.baseline_tree is not None:
        plan = dataclasses.replace(plan, baseline_tree=str(args.baseline_tree))
    machine = f"{platform_summary()}"
    print(machine, flush=True)
    report = _run(plan, log=lambda line: print(line, flush=True))
    report["command"] = (
        "usv-formation benchmark" + (" --quick" if args.quick else "") + "".join(f" --set {o}" for o in args.overrides)
    )
    if args.json is not None:
        write_json(json_safe(report), args.json)
        print(f"wrote {args.json}")
    return 0


# -------------------------------------------------------------------------------- soak
def _add_soak_arguments(parser: argparse.ArgumentParser) -> None:
    from .soak import FAULT_MODES, SoakPlan

    defaults = SoakPlan(steps=1)
    parser.add_argument("--steps", type=int, required=True, help="env-steps in all (a batched step of B episodes counts B)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every draw: missions, batch sizes, episodes, actions")
    parser.add_argument(
        "--num-envs", type=int, nargs="+", default=list(defaults.num_envs), metavar="B", help="batch sizes, one per mission"
    )
    parser.add_argument(
        "--segment-steps", type=int, default=defaults.segment_steps, metavar="T", help="batched steps per mission"
    )
    parser.add_argument(
        "--faults",
        choices=FAULT_MODES,
        default=defaults.faults,
        help="fault models: in every mission (on), each in half of them (random), never (off)",
    )
    parser.add_argument(
        "--warmup-fraction",
        type=float,
        default=defaults.warmup_fraction,
        help="share of the env-steps before the memory is watched (at least the tour of the code paths)",
    )
    parser.add_argument(
        "--memory-tolerance",
        type=float,
        default=defaults.memory_tolerance,
        help="allowed growth of the resident memory after the warm-up, a fraction",
    )
    parser.add_argument(
        "--scenario",
        action="append",
        default=None,
        metavar="NAME",
        help="start missions from these scenarios only (repeatable; default: all)",
    )
    parser.add_argument(
        "--max-seconds", type=float, default=None, help="a wall-time budget: stop there (the steps check then fails)"
    )
    parser.add_argument("--out", type=Path, default=None, metavar="PATH", help="write the report as JSON")
    parser.add_argument(
        "--plot", type=Path, default=None, metavar="PATH", help="write the memory plot (PNG; with --out: beside it)"
    )
    add_set_argument(parser, help=SET_HELP + "; fixes the field in every mission (it is then not drawn)")
    parser.formatter_class = argparse.ArgumentDefaultsHelpFormatter  # every option's help shows its default


def run_soak(args: argparse.Namespace) -> int:
    """Run the soak; print the verdict of each check, write the JSON report and the memory plot."""
    from .soak import SoakPlan, plot_memory
    from .soak import run_soak as _run

    plan = SoakPlan(
        steps=args.steps,
        seed=args.seed,
        num_envs=tuple(args.num_envs),
        segment_steps=args.segment_steps,
        faults=args.faults,
        pinned=tuple(args.overrides),
        scenarios=tuple(args.scenario or ()),
        max_seconds=args.max_seconds,
        warmup_fraction=args.warmup_fraction,
        memory_tolerance=args.memory_tolerance,
    )
    apply_overrides(make_config(DEFAULT_SCENARIO), plan.pinned)  # fail on a bad --set before running
    plot = args.plot if args.plot is not None or args.out is None else args.out.with_suffix(".png")
    if plot is not None:
        from .render import require_matplotlib

        require_matplotlib()  # fail before soaking, not after
    print(platform_summary(), flush=True)
    with progress_reporter(f"soak, seed {plan.seed}", unit="env-step") as progress:
        report = _run(plan, progress=progress)
    report["command"] = " ".join(
        [
            f"{PROG} soak --steps {plan.steps} --seed {plan.seed} --num-envs {' '.join(map(str, plan.num_envs))}",
            f"--segment-steps {plan.segment_steps} --faults {plan.faults}",
            *(f"--scenario {name}" for name in plan.scenarios),
            *([] if plan.max_seconds is None else [f"--max-seconds {plan.max_seconds:g}"]),
            *(f"--set {item}" for item in plan.pinned),
        ]
    )
    totals, speed, episodes, memory = report["totals"], report["throughput"], report["episodes"], report["memory"]
    print(
        f"{totals['env_steps']:,} env-steps ({totals['vessel_steps']:,} vessel-steps) in {totals['segments']} missions, "
        f"{speed['wall_time_s']:.1f} s: {speed['env_steps_per_s']:,.0f} env-steps/s "
        f"({speed['stepping_env_steps_per_s']:,.0f} while stepping); {totals['rejected_draws']} draws refused and redrawn"
    )
    print(
        f"episodes: {episodes['started']:,} started, {episodes['truncated']:,} truncated at the time limit, "
        f"{episodes['terminated']:,} terminated, {episodes['restarted_on_request']:,} restarted on request, "
        f"{episodes['running_at_end']:,} running at the end"
    )
    if memory["passed"] is None:
        print(f"memory: not judged ({memory['why']})")
    else:
        print(
            f"memory: {memory['baseline_mb']:.1f} MiB after the warm-up ({memory['warmup_env_steps']:,} env-steps), "
            f"peak {memory['peak_after_warmup_mb']:.1f} MiB ({100 * memory['growth']:+.2f} %, tolerance "
            f"{100 * memory['tolerance']:.0f} %), final {memory['final_mb']:.1f} MiB"
        )
    for check, passed in report["checks"].items():
        failed = {k: n for k, n in report["failures"].items() if k.split(":")[0] == check}
        print(f"  {check:<10} {'pass' if passed else 'FAIL'}{'  ' + json.dumps(failed) if failed else ''}")
    if args.out is not None:
        from .benchmark import machine_info

        report["machine"] = {**machine_info(), "numba_num_threads": os.environ.get("NUMBA_NUM_THREADS")}
        _write_json(args.out, report)
        print(f"wrote {args.out}")
    if plot is not None:
        print(f"wrote {plot_memory(report, plot)}")
    return 0 if report["passed"] else 1


def platform_summary() -> str:
    from .benchmark import machine_info

    m = machine_info()
    load = ", ".join(f"{x:.1f}" for x in m["load_average"] or [])
    return f"{m['date']}  {m['cpu']} ({m['cores']} cores)  {m['platform']}  python {m['python']}  load average {load}"


COMMANDS: dict[str, Command] = {
    "reproduce": Command(
        help="run the paper's case study under NSB and write Figs. 3-7, an animation and metrics.json",
        add_arguments=_add_reproduce_arguments,
        run=run_reproduce,
    ),
    "check": Command(
        help="run a scenario under NSB on many seeds and apply the case study's acceptance checks",
        add_arguments=_add_check_arguments,
        run=run_check,
    ),
    "evaluate": Command(
        help="score policies (NSB, Motor Schema, random, ...) on the same seeds: table, JSON, CSV, plot, videos",
        add_arguments=_add_evaluate_arguments,
        run=run_evaluate,
    ),
    "benchmark": Command(
        help="measure env-steps/s of the PettingZoo and batched envs beside PettingZoo MPE and VMAS",
        add_arguments=_add_benchmark_arguments,
        run=run_benchmark,
    ),
    "soak": Command(
        help="run the batched env under random legal missions and actions; check NaN/inf, lost episodes, memory",
        add_arguments=_add_soak_arguments,
        run=run_soak,
    ),
}
"""Subcommands by name; add an entry to add a command."""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with one subparser per entry of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(
        prog=PROG, description="Formation control of underactuated surface vessels with NSB guidance."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, command in COMMANDS.items():
        command.add_arguments(sub.add_parser(name, help=command.help, description=command.help))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``usv-formation`` console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return COMMANDS[args.command].run(args)
    except ConfigError as exc:
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except PlotDependencyError as exc:
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"{PROG} {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{PROG} {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
