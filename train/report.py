"""Reference results of the shipped PPO models beside NSB: tables with 95 % intervals, paired differences, learning curves.

Runs :func:`usv_formation_env.evaluation.evaluate` (the code of ``usv-formation
evaluate``) for ``nsb`` and ``ppo:MODEL`` of every model on the same held-out seeds of
every scenario, then writes into ``--out``:

- ``evaluation.json`` / ``evaluation.csv``: the evaluate command's summary and per-episode rows;
- ``comparison.json``: per policy and scenario, the paired difference to NSB of every
  metric (policy minus NSB on the same seed, mean and Student-t 95 % interval) and the
  seeds on which the policy's return beats NSB's;
- ``results.md``: the tables of the README (one per scenario, then the training runs);
- ``learning_curves.png``: held-out return during training (each model's
  ``evaluations.csv``) against agent-steps and wall time, with NSB on the same seeds.

Usage (the README's command)::

    python -m train.report --models train/models/residual_random_current train/models/velocity_paper2006 \\
        --scenarios paper2006 random_current --episodes 100 --seed 100100 --out train/models/reference
"""

from __future__ import annotations

import argparse
import json
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

PAIRED = ("return", "formation_error_m", "barycenter_error_m", "final_barycenter_error_m", "collisions", "control_effort")


def paired(result: Any, scenario: str, policy: str) -> dict[str, Any]:
    """Paired differences (policy minus NSB, per seed) of the :data:`PAIRED` metrics, with 95 % intervals."""
    from usv_formation_env.evaluation import interval

    runs, nsb = result.episodes[scenario][policy], result.episodes[scenario]["nsb"]
    out: dict[str, Any] = {metric: interval([r[metric] - b[metric] for r, b in zip(runs, nsb)]) for metric in PAIRED}
    out["seeds_better_than_nsb"] = int(sum(r["return"] > b["return"] for r, b in zip(runs, nsb)))
    out["episodes_with_collision"] = int(sum(r["collisions"] > 0 for r in runs))
    out["nsb_episodes_with_collision"] = int(sum(b["collisions"] > 0 for b in nsb))
    out["total_collisions"] = float(sum(r["collisions"] for r in runs))
    out["nsb_total_collisions"] = float(sum(b["collisions"] for b in nsb))
    return out


def _cell(stat: dict[str, Any], digits: int = 2, signed: bool = False) -> str:
    lo, hi = stat["ci95"]
    mean = f"{stat['mean']:+.{digits}f}" if signed else f"{stat['mean']:.{digits}f}"
    return mean if lo is None else f"{mean} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown(result: Any, comparison: dict[str, Any], models: Sequence[Path]) -> str:
    seeds = result.seeds
    lines = [
        f"Held-out seeds {seeds[0]}-{seeds[-1]}: {len(seeds)} full missions per scenario and policy, deterministic "
        'policies; mean [95 % interval]; "vs NSB" is the mean per-seed difference to NSB on the same seed.',
        "",
    ]
    for scenario in result.scenarios:
        summary = result.summary(scenario)["policies"]
        lines += [
            f"**{scenario}**",
            "",
            "| policy | return | return vs NSB | seeds better than NSB | collisions (episodes with one) | final barycenter error (m) "
            "| formation error (m) | min clearance (m) | success rate | control effort |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for policy in result.policies:
            s = summary[policy]
            name = policy.removeprefix("ppo:").rstrip("/").split("/")[-1]
            if policy == "nsb":
                vs, better = "-", "-"
                coll = f"{sum(r['collisions'] for r in result.episodes[scenario][policy]):.0f} ({sum(r['collisions'] > 0 for r in result.episodes[scenario][policy])})"
            else:
                c = comparison[scenario][policy]
                vs, better = _cell(c["return"], 1, signed=True), f"{c['seeds_better_than_nsb']}/{len(seeds)}"
                coll = f"{c['total_collisions']:.0f} ({c['episodes_with_collision']})"
            lines.append(
                f"| {name} | {_cell(s['return'], 1)} | {vs} | {better} | {coll} | {_cell(s['final_barycenter_error_m'], 3)} "
                f"| {_cell(s['formation_error_m'])} | {_cell(s['min_clearance_m'])} | {_cell(s['success'])} | {_cell(s['control_effort'])} |"
            )
        lines.append("")
    lines += [
        "| model | action mode | training scenario | agent-steps | training wall time | training agent-steps/s (steps / wall time, as SB3's `time/fps`) | env alone, agent-steps/s |",
        "|---|---|---|---|---|---|---|",
    ]
    for path in models:
        args = json.loads((path / "args.json").read_text())
        tp = json.loads((path / "throughput.json").read_text())
        lines.append(
            f"| {path.name} | {args['action_mode']} | {args['scenario']} | {tp['num_timesteps']:,} | {tp['wall_time_s'] / 60:.1f} min | "
            f"{tp['training_agent_steps_per_s']:,.0f} | {tp['env']['agent_steps_per_s']:,.0f} |"
        )
    return "\n".join(lines) + "\n"


def plot_learning_curves(models: Sequence[Path], path: Path) -> None:
    """Validation return during training (each run's evaluations.csv): a row per model, a column per evaluation
    scenario, NSB on the same seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from train.ppo import read_evaluations

    rows_by_model = {model.name: read_evaluations(model / "evaluations.csv") for model in models}
    scenarios = list(dict.fromkeys(r["scenario"] for rows in rows_by_model.values() for r in rows))
    fig, axes = plt.subplots(len(models), len(scenarios), figsize=(5.2 * len(scenarios), 3.2 * len(models)), squeeze=False)
    for i, (name, rows) in enumerate(rows_by_model.items()):
        for j, scenario in enumerate(scenarios):
            ax = axes[i, j]
            own = [r for r in rows if r["scenario"] == scenario]
            if not own:
                ax.set_visible(False)
                continue
            steps = np.array([int(r["timesteps"]) for r in own]) / 1e6
            ax.plot(steps, [float(r["mean_return"]) for r in own], marker="o", ms=3, color=f"C{i}", label=name)
            ax.axhline(float(own[0]["nsb_mean_return"]), color="k", ls="--", lw=1, label="NSB, same seeds")
            wall = float(own[-1]["wall_time_s"]) / 60
            ax.set_title(f"{name} on {scenario}: {own[0]['episodes']} seeds, {wall:.1f} min", fontsize=9)
            ax.set_xlabel("agent-steps (millions)")
            ax.set_ylabel("mean return")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    title = "PPO with parameter sharing: deterministic return on the validation seeds during training"
    fig.suptitle("\n".join(textwrap.wrap(title, width=int(11 * fig.get_figwidth()))), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def overlay_learning_curves(models: Sequence[Path], path: Path, scenario: str, title: str) -> None:
    """Held-out return of several runs on one scenario in one plot, against guidance steps, with NSB's line.

    The x axis counts vessel guidance steps (SB3's timesteps times the run's
    ``action_repeat``), so runs with and without action repeat compare at equal simulation
    work; the y axis is symmetric-logarithmic, returns spanning -10,000 to NSB's tens.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from train.ppo import read_evaluations

    fig, ax = plt.subplots(figsize=(10.0, 4.8))
    nsb = None
    for i, model in enumerate(models):
        rows = [r for r in read_evaluations(model / "evaluations.csv") if r["scenario"] == scenario]
        repeat = json.loads((model / "args.json").read_text()).get("action_repeat", 1)
        steps = np.array([int(r["timesteps"]) for r in rows]) * repeat / 1e6
        ax.plot(steps, [float(r["mean_return"]) for r in rows], marker="o", ms=3, color=f"C{i % 10}", label=model.name)
        nsb = float(rows[0]["nsb_mean_return"])
    if nsb is not None:
        ax.axhline(nsb, color="k", ls="--", lw=1, label=f"NSB, same seeds ({nsb:.1f})")
    ax.set_yscale("symlog", linthresh=100.0)
    ax.set_xlabel("vessel guidance steps (millions)")
    ax.set_ylabel("mean return on held-out seeds")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    from usv_formation_env.cli import add_set_argument, progress_reporter
    from usv_formation_env.evaluation import evaluate

    parser = argparse.ArgumentParser(prog="python -m train.report", description=__doc__.split("\n\n")[0])
    parser.add_argument("--models", nargs="+", type=Path, required=True, help="model directories (run dirs or shipped copies)")
    parser.add_argument("--scenarios", nargs="+", default=["paper2006"], help="evaluation scenarios (default: paper2006)")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per policy and scenario (default: 100)")
    parser.add_argument(
        "--seed", type=int, default=100100, help="first seed; consecutive (default: 100100, held out in training)"
    )
    parser.add_argument("--max-time", type=float, default=None, help="mission length override, s (smoke tests only)")
    add_set_argument(
        parser, help="config change for every scenario and policy, repeatable (the CLI's --set; e.g. env.action_frame=heading)"
    )
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    policies = ["nsb", *(f"ppo:{m}" for m in args.models)]
    seeds = list(range(args.seed, args.seed + args.episodes))
    start = time.perf_counter()
    with progress_reporter("evaluating") as progress:
        result = evaluate(policies, args.scenarios, seeds, max_time=args.max_time, overrides=args.overrides, progress=progress)
    elapsed = time.perf_counter() - start
    result.write_json(args.out / "evaluation.json")
    result.write_csv(args.out / "evaluation.csv")
    comparison = {s: {p: paired(result, s, p) for p in policies if p != "nsb"} for s in args.scenarios}
    (args.out / "comparison.json").write_text(json.dumps({"seeds": seeds, "scenarios": comparison}, indent=2) + "\n")
    table = markdown(result, comparison, args.models)
    (args.out / "results.md").write_text(table)
    plot_learning_curves(args.models, args.out / "learning_curves.png")
    print(table)
    print(f"wrote evaluation.json/.csv, comparison.json, results.md and learning_curves.png into {args.out} ({elapsed:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
