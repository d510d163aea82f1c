"""Reference results of the shipped PPO models beside NSB: a table with 95 % intervals and learning curves.

Evaluates NSB and every given model on the same held-out seeds of each scenario
(deterministic policies, full missions), and writes

- ``results.json``: per-episode metrics of every policy, summaries and paired differences;
- ``results.md``: the Markdown table of the README;
- ``learning_curves.png``: held-out return during training against agent-steps and
  wall time, from each model directory's ``evaluations.csv``.

Every policy of a scenario runs in its own action mode (NSB in the mode of the model it
is compared with: its episodes are the same bit for bit in both modes). Intervals are
Student-t 95 % intervals of the mean over episodes; "vs NSB" is the mean of the
per-seed difference (policy minus NSB, paired on the seed) with its 95 % interval.

Usage::

    python -m train.report --models train/models/residual_paper2006 train/models/velocity_paper2006 \\
        --scenarios paper2006 random_current --seeds 100000-100099 --out train/models/results
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from train.ppo import parse_seeds, run_episodes

METRICS = (
    ("return", "return", "{:.2f}"),
    ("formation_error_m", "final formation error (m)", "{:.3f}"),
    ("barycenter_error_m", "final barycenter error (m)", "{:.3f}"),
    ("episode_min_clearance_m", "min clearance (m)", "{:.2f}"),
    ("clearance_violations", "clearance-violation steps", "{:.1f}"),
    ("collisions", "collisions", "{:.2f}"),
    ("success", "success rate", "{:.2f}"),
    ("mean_control_effort", "control effort", "{:.2f}"),
)


def interval(values: np.ndarray) -> tuple[float, float]:
    """Mean and half-width of the Student-t 95 % interval of the mean."""
    from scipy import stats

    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        return float(values.mean()), float("nan")
    half = stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1) / np.sqrt(len(values))
    return float(values.mean()), float(half)


def evaluate(models: Sequence[Path], scenarios: Sequence[str], seeds: list[int]) -> dict[str, Any]:
    from baselines.ppo import SavedPPO

    loaded = [(path.name, SavedPPO(path)) for path in models]
    out: dict[str, Any] = {"seeds": seeds, "scenarios": {}}
    for scenario in scenarios:
        policies: dict[str, list[dict[str, Any]]] = {}
        start = time.perf_counter()
        policies["nsb"] = run_episodes(None, scenario, "residual", seeds, {})
        timings = {"nsb": time.perf_counter() - start}
        for name, saved in loaded:
            start = time.perf_counter()
            policies[name] = run_episodes(saved.act, scenario, saved.action_mode, seeds, {})
            timings[name] = time.perf_counter() - start
            print(f"{scenario}: {name} evaluated on {len(seeds)} seeds in {timings[name]:.0f} s", file=sys.stderr, flush=True)
        nsb = policies["nsb"]
        summary = {}
        for name, episodes in policies.items():
            row = {}
            for key, _, _ in METRICS:
                values = np.array([float(e[key]) for e in episodes])
                row[key] = interval(values)
                base = np.array([float(e[key]) for e in nsb])
                row[f"{key}_vs_nsb"] = interval(values - base)
            row["episodes_with_collision"] = int(sum(e["collisions"] > 0 for e in episodes))
            row["total_collisions"] = int(sum(e["collisions"] for e in episodes))
            row["seeds_better_than_nsb"] = int(sum(e["return"] > b["return"] for e, b in zip(episodes, nsb)))
            summary[name] = row
        out["scenarios"][scenario] = {"episodes": policies, "summary": summary, "eval_wall_time_s": timings}
    return out


def markdown(results: dict[str, Any], models: Sequence[Path]) -> str:
    seeds = results["seeds"]
    lines = [
        f"Held-out seeds {seeds[0]}-{seeds[-1]} ({len(seeds)} episodes per scenario and policy, full 150 s missions, "
        "deterministic policies); mean +- half-width of the 95 % t-interval.",
        "",
    ]
    header = ["scenario", "policy", *(label for _, label, _ in METRICS), "return vs NSB (paired)", "seeds better than NSB"]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for scenario, block in results["scenarios"].items():
        for name, row in block["summary"].items():
            cells = [scenario, name]
            for key, _, fmt in METRICS:
                mean, half = row[key]
                cells.append(f"{fmt.format(mean)} +- {fmt.format(half)}" if np.isfinite(half) else fmt.format(mean))
            if name == "nsb":
                cells += ["-", "-"]
            else:
                mean, half = row["return_vs_nsb"]
                cells += [f"{mean:+.2f} +- {half:.2f}", f"{row['seeds_better_than_nsb']}/{len(seeds)}"]
            lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(
        "| model | action mode | training scenario | agent-steps | training wall time (s) | training agent-steps/s | env alone agent-steps/s |"
    )
    lines.append("|---|---|---|---|---|---|---|")
    for path in models:
        args = json.loads((path / "args.json").read_text())
        tp = json.loads((path / "throughput.json").read_text())
        lines.append(
            f"| {path.name} | {args['action_mode']} | {args['scenario']} | {tp['num_timesteps']:,} | {tp['wall_time_s']:.0f} | "
            f"{tp['training_agent_steps_per_s']:.0f} | {tp['env']['agent_steps_per_s']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def plot_learning_curves(models: Sequence[Path], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows_by_model = {}
    for model in models:
        with open(model / "evaluations.csv", newline="") as f:
            rows_by_model[model.name] = list(csv.DictReader(f))
    scenarios = sorted({r["scenario"] for rows in rows_by_model.values() for r in rows})
    fig, axes = plt.subplots(len(scenarios), 2, figsize=(11, 3.6 * len(scenarios)), squeeze=False)
    for k, scenario in enumerate(scenarios):
        for name, rows in rows_by_model.items():
            rows = [r for r in rows if r["scenario"] == scenario]
            if not rows:
                continue
            steps = np.array([int(r["timesteps"]) for r in rows])
            wall = np.array([float(r["wall_time_s"]) for r in rows]) / 60
            ret = np.array([float(r["mean_return"]) for r in rows])
            (line,) = axes[k, 0].plot(steps / 1e6, ret, marker="o", ms=3, label=name)
            axes[k, 1].plot(wall, ret, marker="o", ms=3, color=line.get_color(), label=name)
            nsb = float(rows[0]["nsb_mean_return"])
        for ax in axes[k]:
            ax.axhline(nsb, color="k", ls="--", lw=1, label="NSB (same seeds)")
            ax.set_ylabel(f"{scenario}: mean return")
            ax.grid(alpha=0.3)
        axes[k, 0].set_xlabel("agent-steps (millions)")
        axes[k, 1].set_xlabel("training wall time (min)")
        axes[k, 0].legend(fontsize=8)
    fig.suptitle("PPO with parameter sharing: deterministic return on held-out seeds during training")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m train.report", description=__doc__.split("\n\n")[0])
    parser.add_argument("--models", nargs="+", type=Path, required=True, help="model directories (run dirs or shipped copies)")
    parser.add_argument("--scenarios", nargs="+", default=["paper2006"], help="evaluation scenarios")
    parser.add_argument("--seeds", default="100000-100099", help="held-out seeds (default: 100000-100099)")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds)
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    results = evaluate(args.models, args.scenarios, seeds)
    results["wall_time_s"] = time.perf_counter() - start
    (args.out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    table = markdown(results, args.models)
    (args.out / "results.md").write_text(table)
    plot_learning_curves(args.models, args.out / "learning_curves.png")
    print(table)
    print(f"wrote results.json, results.md and learning_curves.png into {args.out} ({results['wall_time_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
