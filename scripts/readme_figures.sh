#!/usr/bin/env bash
# Re-run every command whose output README.md and docs/*.md print, writing into results/
# (and train/models/reference/ for the PPO tables); the figures the pages show are copied
# into docs/img/. About 25 minutes on 2 cores; the benchmark runs last so that nothing
# else shares the machine with it. Needs the "test", "plot" and "bench" extras
# (pip install -c constraints.txt -e ".[test,plot,bench]").
#
#   bash scripts/readme_figures.sh            # everything
#   bash scripts/readme_figures.sh checks     # one group: figures, checks, variants, study, motor, core, evaluate, train, benchmark
set -euo pipefail
cd "$(dirname "$0")/.."
out=results
mkdir -p "$out"
GROUP=${1:-}
want() { [[ -z "$GROUP" || "$GROUP" == "$1" ]]; }

if want figures; then  # docs/paper-reproduction.md and README.md: Figs. 3-7 of seed 0
    usv-formation reproduce --out "$out/paper2006" --seed 0
    for fig in fig3_snapshots fig4_paths fig5_obstacle_error fig6_barycenter_error fig7_formation_error; do
        cp "$out/paper2006/$fig.png" docs/img/
    done
fi

if want checks; then
    usv-formation check --seeds 20 --json "$out/check_paper2006.json"
    usv-formation check --seeds 100 --first-seed 1000 --json "$out/check_1000.json"
    usv-formation check --seeds 300 --first-seed 2000 --json "$out/check_2000.json"
    for scenario in random_obstacles narrow_channel random_current; do
        usv-formation check --scenario "$scenario" --seeds 20 --json "$out/check_${scenario}_0.json" || true
        usv-formation check --scenario "$scenario" --seeds 100 --first-seed 1000 --json "$out/check_${scenario}_1000.json" || true
    done
fi
if want variants; then  # the guidance variants the case-study section quotes (failing seeds are the finding)
    usv-formation check --seeds 100 --first-seed 1000 --set guidance.activation=set_based \
        --json "$out/check_1000_set_based.json" || true
    usv-formation check --seeds 40 --first-seed 1000 --set n_vessels=12 --json "$out/check_1000_n12.json" || true
    usv-formation check --seeds 40 --first-seed 1000 --set n_vessels=12 --set guidance.priority_rule=literal \
        --json "$out/check_1000_n12_literal.json" || true
    usv-formation check --seeds 40 --first-seed 1000 --set n_vessels=12 --set guidance.vessel_priority_factor=1.0 \
        --json "$out/check_1000_n12_closest_first.json" || true
fi
if want study; then
    python scripts/controller_study.py --seeds 20 --json "$out/controller_study.json"
fi
if want motor; then  # docs/evaluation.md: the obstacle-weight sweep of the Motor Schema baseline
    python - <<'PY' | tee "$out/motor_schema_sweep.md"
import usv_formation_env as usv
from baselines import MotorSchemaPolicy

env = usv.parallel_env(scenario="paper2006")
print("| w_o | mean return | collisions per episode, seeds 0-4 |")
print("|---|---|---|")
for w_o in (1.0, 2.0, 3.0, 5.0):
    policy = MotorSchemaPolicy(env, weights={"obstacle": w_o})
    returns, collisions = [], []
    for seed in range(5):
        obs, infos = env.reset(seed=seed)
        while env.agents:
            obs, rewards, terminations, truncations, infos = env.step(policy(obs))
        returns.append(infos["usv_0"]["metrics"]["return"])
        collisions.append(infos["usv_0"]["metrics"]["collisions"])
    print(f"| {w_o:g} | {sum(returns) / len(returns):.1f} | {collisions} |")
PY
fi
if want core; then
    python scripts/benchmark_core.py --json "$out/benchmark_core.json"
fi
if want evaluate; then
    usv-formation evaluate --policy nsb --policy motor_schema --policy random --scenario paper2006 \
        --episodes 20 --seed 1000 --json "$out/eval_paper2006.json" --csv "$out/eval_paper2006.csv" \
        --plot "$out/eval_paper2006.png"
    cp "$out/eval_paper2006.png" docs/img/
    usv-formation evaluate --policy nsb --policy motor_schema --policy random --scenario random_obstacles \
        --scenario narrow_channel --scenario random_current --episodes 20 --seed 1000 \
        --json "$out/eval_procedural.json" --csv "$out/eval_procedural.csv" --plot "$out/eval_procedural.png"
fi
if want train; then
    python -m train.report --models train/models/residual_random_current train/models/velocity_paper2006 \
        --scenarios paper2006 random_current random_obstacles narrow_channel --episodes 100 --seed 100100 \
        --out train/models/reference
fi
if want benchmark; then
    usv-formation benchmark --json "$out/benchmark.json"
fi
