"""The reference models shipped in ``train/models/`` load, act deterministically and reproduce their published results."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import usv_formation_env as usv
from baselines.ppo import PPOPolicy, SavedPPO
from usv_formation_env.evaluation import evaluate

MODELS = Path(__file__).resolve().parents[2] / "train" / "models"
SHIPPED = sorted(p for p in MODELS.glob("*") if (p / "final_model.zip").is_file())
RESULTS = MODELS / "reference" / "evaluation.csv"


def test_models_are_shipped():
    modes = {json.loads((p / "args.json").read_text())["action_mode"] for p in SHIPPED}
    assert modes == {"residual", "velocity"}, f"expected a residual and a velocity reference model in {MODELS}"
    for path in SHIPPED:
        for name in ("final_vecnormalize.pkl", "evaluations.csv", "throughput.json"):
            assert (path / name).is_file(), f"{path.name} lacks {name}"
        assert (path / "final_model.zip").stat().st_size < 1_000_000, "shipped models must stay small"


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_model_acts_deterministically_in_its_mode(path):
    saved = SavedPPO(path)
    env = usv.parallel_env("paper2006", action_mode=saved.action_mode, max_time=2.0)
    policy = PPOPolicy(env, saved)
    obs, _ = env.reset(seed=100100)
    first = policy(obs)
    assert all(a.dtype == np.float32 and np.all(np.abs(a) <= 1.0) for a in first.values())
    again = PPOPolicy(env, path)(obs)
    assert all(np.array_equal(first[a], again[a]) for a in first)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_shipped_model_reproduces_its_published_return(path):
    """The first published episode of each model and scenario, replayed through ``usv-formation evaluate``'s code."""
    with open(RESULTS, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["policy"].rstrip("/").endswith(path.name)]
    assert rows, f"{RESULTS} has no episodes of {path.name}"
    spec = rows[0]["policy"]
    for scenario in dict.fromkeys(r["scenario"] for r in rows):
        row = next(r for r in rows if r["scenario"] == scenario)
        result = evaluate([f"ppo:{path}"], [scenario], [int(row["seed"])])
        assert result.episodes[scenario][f"ppo:{path}"][0]["return"] == pytest.approx(float(row["return"]), abs=1e-9), (
            f"{spec} on {scenario} seed {row['seed']} no longer scores as published: the env, the model or the loader changed; "
            "re-run the README's evaluation command"
        )
