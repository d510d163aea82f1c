"""Maneuvering-controller and step-size study on the paper2006 case study.

Runs the case study under NSB for several controller variants and integration steps
over the same seeds, and linearises station keeping for each controller variant
(:mod:`usv_formation_env.analysis`). Prints Markdown tables (the README's) and writes
JSON. Usage:

    python scripts/controller_study.py --seeds 20 --json results/controller_study.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from datetime import datetime, timezone

import numpy as np

from usv_formation_env import make_config
from usv_formation_env.analysis import oscillatory_damping_ratio, station_keeping_eigenvalues
from usv_formation_env.config import FleetConfig, paper_controller
from usv_formation_env.rollout import run_mission, summarize

FINAL_KEYS = (
    "final_formation_error_m",
    "final_barycenter_error_m",
    "final_heading_deg",
    "final_max_yaw_rate_rad_s",
)


def controller_variants(base: FleetConfig) -> dict[str, FleetConfig]:
    paper = paper_controller()
    default = base.controller
    return {
        "paper gains (k_p3=10, k_d3=0.5, k_v=0)": dataclasses.replace(base, controller=paper),
        "paper gains + course lead (k_v=3)": dataclasses.replace(
            base, controller=dataclasses.replace(paper, course_lead_gain=default.course_lead_gain)
        ),
        "yaw gains only (k_p3=25, k_d3=8, k_v=0)": dataclasses.replace(
            base, controller=dataclasses.replace(default, course_lead_gain=0.0)
        ),
        "default (k_p3=25, k_d3=8, k_v=3)": base,
    }


def run_variant(config: FleetConfig, seeds: list[int]) -> list[dict]:
    with np.errstate(all="ignore"):
        record = run_mission(config, seed=seeds)
    return [summarize(record, b) for b in range(len(seeds))]


def controller_table(base: FleetConfig, seeds: list[int]) -> list[dict]:
    rows = []
    for name, cfg in controller_variants(base).items():
        start = time.perf_counter()
        summaries = run_variant(cfg, seeds)
        eig = station_keeping_eigenvalues(cfg.controller, cfg.vessel, cfg.current, cfg.guidance.lambda_b)

        def get(key: str, summaries: list[dict] = summaries) -> np.ndarray:
            return np.array([s[key] for s in summaries], dtype=float)

        rows.append(
            {
                "variant": name,
                "controller": dataclasses.asdict(cfg.controller),
                "episodes_with_collisions": int(np.sum(get("collisions") > 0)),
                "collisions": int(np.sum(get("collisions"))),
                "min_vessel_distance_m": float(np.min(get("min_vessel_distance_m"))),
                "min_obstacle_distance_m": float(np.min(get("min_obstacle_distance_m"))),
                "max_final_formation_error_m": float(np.max(get("final_formation_error_m"))),
                "mean_final_barycenter_error_m": float(np.mean(get("final_barycenter_error_m"))),
                "max_final_heading_error_deg": float(np.max(get("final_heading_error_deg"))),
                "max_final_yaw_rate_rad_s": float(np.max(get("final_max_yaw_rate_rad_s"))),
                "station_keeping_max_real_eigenvalue": float(np.max(eig.real)),
                "station_keeping_damping_ratio": oscillatory_damping_ratio(eig),
            }
        )
        print(f"  {name}: {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return rows


def step_table(base: FleetConfig, seeds: list[int]) -> list[dict]:
    steps = [(0.01, 0.01), (0.005, 0.01), (0.005, 0.005), (0.02, 0.02), (0.05, 0.05), (0.1, 0.1)]
    reference = None
    rows = []
    for dt, control_dt in steps:
        sim = dataclasses.replace(base.simulation, dt=dt, control_dt=control_dt)
        summaries = run_variant(dataclasses.replace(base, simulation=sim), seeds)
        values = np.array([[s[k] for k in FINAL_KEYS] for s in summaries], dtype=float)
        if reference is None:
            reference = values
        diff = np.abs(values - reference)
        rel = diff / np.maximum(np.abs(reference), 1e-12)
        within = (rel < 0.01) | (diff < 0.01)
        rows.append(
            {
                "dt_s": dt,
                "control_dt_s": control_dt,
                "collisions": int(sum(s["collisions"] for s in summaries)),
                "max_abs_change": {k: float(diff[:, j].max()) for j, k in enumerate(FINAL_KEYS)},
                "all_final_metrics_within_1pct_or_0.01": bool(np.all(within)),
                "min_vessel_distance_m": float(min(s["min_vessel_distance_m"] for s in summaries)),
            }
        )
        print(f"  dt={dt} control_dt={control_dt} done", file=sys.stderr)
    return rows


def markdown(controller_rows: list[dict], step_rows: list[dict], n_seeds: int) -> str:
    lines = [
        f"Controller variants on `paper2006`, NSB, seeds 0-{n_seeds - 1}:",
        "",
        "| variant | episodes with collisions | min vessel dist. (m) | min obstacle dist. (m) | max final formation err. (m) "
        "| mean final barycenter err. (m) | max final heading err. (deg) | max final abs(r) (rad/s) | station-keeping damping ratio |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in controller_rows:
        lines.append(
            f"| {r['variant']} | {r['episodes_with_collisions']}/{n_seeds} | {r['min_vessel_distance_m']:.2f} | "
            f"{r['min_obstacle_distance_m']:.2f} | {r['max_final_formation_error_m']:.3f} | {r['mean_final_barycenter_error_m']:.3f} | "
            f"{r['max_final_heading_error_deg']:.1f} | {r['max_final_yaw_rate_rad_s']:.3f} | {r['station_keeping_damping_ratio']:.3f} |"
        )
    lines += [
        "",
        "Integration step study (default controller; change of each final metric against dt = control_dt = 0.01 s):",
        "",
        "| dt (s) | control dt (s) | collisions | max change formation err. (m) | barycenter err. (m) | heading (deg) "
        "| max abs(r) (rad/s) | all within 1 % or 0.01 |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in step_rows:
        c = r["max_abs_change"]
        lines.append(
            f"| {r['dt_s']} | {r['control_dt_s']} | {r['collisions']} | {c['final_formation_error_m']:.4f} | "
            f"{c['final_barycenter_error_m']:.4f} | {c['final_heading_deg']:.4f} | {c['final_max_yaw_rate_rad_s']:.4f} | "
            f"{'yes' if r['all_final_metrics_within_1pct_or_0.01'] else 'no'} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20, help="number of seeds, 0..N-1 (default 20)")
    parser.add_argument("--scenario", default="paper2006")
    parser.add_argument("--json", help="write the results as JSON to this path")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        parser.error("--seeds must be >= 1")
    base = make_config(args.scenario)
    seeds = list(range(args.seeds))
    print("controller variants:", file=sys.stderr)
    controller_rows = controller_table(base, seeds)
    print("integration steps:", file=sys.stderr)
    step_rows = step_table(base, seeds)
    print(markdown(controller_rows, step_rows, len(seeds)))
    if args.json:
        payload = {
            "scenario": args.scenario,
            "seeds": seeds,
            "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "machine": {"platform": platform.platform(), "python": platform.python_version()},
            "controllers": controller_rows,
            "steps": step_rows,
        }
        with open(args.json, "w") as fh:
            json.dump(payload, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
