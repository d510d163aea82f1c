"""Command-line interface: ``usv-formation <command> [options]``.

Commands:

- ``reproduce --out DIR [--seed S] [--scenario NAME] [--no-animation] [--max-time T]``:
  runs the scenario (default: the paper's case study ``paper2006``) under NSB guidance
  and writes the paper's Figs. 3-7 as PNG, ``mission.gif`` and ``metrics.json`` into DIR.

Adding a command: write ``add_arguments(parser)`` and ``run(args) -> exit code`` (import
heavy dependencies inside ``run``) and add a :class:`Command` to :data:`COMMANDS`.
Errors a user can fix (a bad scenario name or config value) exit with status 2 and a
one-line message, a missing optional dependency with status 1 and the install command.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from .config import ConfigError, config_to_dict
from .render import PlotDependencyError
from .scenarios import SCENARIOS, make_config

__all__ = ["COMMANDS", "Command", "build_parser", "main", "progress_reporter"]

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
def progress_reporter(description: str, stream: TextIO | None = None) -> Iterator[Callable[[int, int], None]]:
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
                bars.append(tqdm(total=total, desc=description, unit="step", file=stream, dynamic_ncols=True))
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
            print(f"{description}: {step}/{total} steps ({100 * step / max(total, 1):.0f} %)", file=stream, flush=True)

    yield report


def _json_safe(value: Any) -> Any:
    """Non-finite floats become None (JSON has no inf/NaN); tuples become lists."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    return value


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


# --------------------------------------------------------------------------- reproduce
def _add_reproduce_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", required=True, type=Path, help="output directory (created if missing)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random initial configuration (default: 0)")
    parser.add_argument(
        "--scenario",
        default="paper2006",
        help=f"registered scenario (default: paper2006; known: {', '.join(SCENARIOS)})",
    )
    parser.add_argument("--no-animation", action="store_true", help="skip mission.gif")
    parser.add_argument(
        "--max-time",
        type=float,
        default=None,
        metavar="SECONDS",
        help="override the mission length, s (default: the scenario's; short missions are for smoke tests)",
    )


def run_reproduce(args: argparse.Namespace) -> int:
    """Simulate the scenario, write the figures, the animation and metrics.json, print a summary."""
    from .render import FIGURE_FILES, require_matplotlib, save_paper_figures
    from .rollout import run_mission, summarize

    start = time.perf_counter()
    overrides = {} if args.max_time is None else {"max_time": args.max_time}
    config = make_config(args.scenario, **overrides)
    require_matplotlib()  # fail before simulating, not after
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    with progress_reporter(f"{args.scenario} seed {args.seed}") as progress:
        sim_start = time.perf_counter()
        record = run_mission(config, seed=args.seed, progress=progress)
        sim_seconds = time.perf_counter() - sim_start
    print(f"rendering figures{'' if args.no_animation else ' and the animation'} into {out} ...", file=sys.stderr, flush=True)
    files = save_paper_figures(record, out, animation=not args.no_animation, label=args.scenario)

    metrics = {"scenario": args.scenario, **summarize(record), "seed": args.seed}
    metrics["wall_time_s"] = time.perf_counter() - start
    metrics["timings_s"] = {"simulation": sim_seconds, **{key: f.seconds for key, f in files.items()}}
    metrics["config"] = config_to_dict(config)
    metrics_path = out / "metrics.json"
    metrics_path.write_text(json.dumps(_json_safe(metrics), indent=2, allow_nan=False) + "\n")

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


COMMANDS: dict[str, Command] = {
    "reproduce": Command(
        help="run the paper's case study under NSB and write Figs. 3-7, an animation and metrics.json",
        add_arguments=_add_reproduce_arguments,
        run=run_reproduce,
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
