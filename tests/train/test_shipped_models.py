"""The reference models shipped in ``train/models/`` load, act deterministically and reproduce their published results."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import usv_formation_env as usv
from baselines.ppo import PPOPolicy, SavedPPO
from usv_formation_env.config import apply_overrides
from usv_formation_env.evaluation import evaluate

MODELS = Path(__file__).resolve().parents[2] / "train" / "models"
SHIPPED = sorted(p for p in MODELS.glob("*") if (p / "final_model.zip").is_file())
RESULTS = sorted(MODELS.glob("*reference*/evaluation.csv"))
"""The published held-out evaluations: ``reference/`` (the first two models) and ``scratch_reference_<scenario>/``."""


def _settings(path: Path) -> list[str]:
    """The ``KEY=VALUE`` config overrides the model was trained with (``--set``; none for earlier runs)."""
    return list(json.loads((path / "args.json").read_text()).get("set", []))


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
    env = usv.make_config(json.loads((path / "args.json").read_text())["scenario"], max_time=2.0)
    env = usv.parallel_env(config=apply_overrides(env, _settings(path)), action_mode=saved.action_mode)
    policy = PPOPolicy(env, saved)
    obs, _ = env.reset(seed=100100)
    first = policy(obs)
    assert all(a.dtype == np.float32 and np.all(np.abs(a) <= 1.0) for a in first.values())
    again = PPOPolicy(env, path)(obs)
    assert all(np.array_equal(first[a], again[a]) for a in first)


def _published(path: Path) -> dict[str, dict[int, float]]:
    """The returns of ``path``'s model in the published evaluation: ``{scenario: {seed: return}}``."""
    rows = []
    for results in RESULTS:
        if results.is_file():
            with open(results, newline="") as f:
                rows += [r for r in csv.DictReader(f) if r["policy"].rstrip("/").endswith(path.name)]
    assert rows, f"{RESULTS} has no episodes of {path.name}"
    published: dict[str, dict[int, float]] = {}
    for row in rows:
        published.setdefault(row["scenario"], {})[int(row["seed"])] = float(row["return"])
    return published


SUBSET = 2
"""Held-out seeds evaluated per model and scenario (the first of the published 100): ~2.5 s of CPU each."""

TOLERANCE = 0.02
"""How far the mean return over the subset may move, as a fraction of the seed-to-seed standard
deviation of the published returns (of the 100 held-out seeds, same model and scenario).

A change of CPU, BLAS or compiler perturbs the arithmetic in its last bits, as the numpy backend
does against the compiled one (other summation orders, other libm): replayed on numpy over the
first two held-out seeds, the returns moved by less than 1e-11 (residual model on paper2006 and
random_current, velocity model, whose fleets collide, on paper2006 and random_obstacles): the
closed loops do not amplify round-off within a mission, and 2 % of the spread leaves room for
float32 inference that rounds otherwise on another CPU. A regression moves the mean by a sizable
part of the spread: the residual model's lead over NSB on paper2006 is 0.8 of it (10.9 against a
standard deviation of 13.6), so a policy that lost what it learnt fails by far. 2 % of the spread is
0.27 to 0.75 in return for the residual model (returns -50 to -580) and 60 to 90 for the velocity
model (returns -3,000 to -16,000)."""


def _replay(path: Path, scenario: str) -> list[dict]:
    """The episode metrics of ``path``'s model on the first SUBSET held-out seeds of ``scenario``, scored as one batch.

    Batched scoring (``evaluate(batched=True)``) steps the seeds together (a third less CPU than one after the other here: 2.6 s against 3.9 s);
    it scores the episodes of one-at-a-time evaluation to 1e-6 (tests/test_evaluation_batched.py), far inside
    :data:`TOLERANCE`."""
    seeds = sorted(_published(path)[scenario])[:SUBSET]
    return evaluate([f"ppo:{path}"], [scenario], seeds, overrides=_settings(path), batched=True).episodes[scenario][f"ppo:{path}"]


@pytest.fixture(scope="module", name="evaluations")
def _evaluations():
    """``{(model path, scenario): [episode metrics of the first SUBSET held-out seeds]}``, evaluated once."""
    cache: dict[tuple[Path, str], list[dict]] = {}

    def get(path: Path, scenario: str) -> list[dict]:
        if (path, scenario) not in cache:
            cache[(path, scenario)] = _replay(path, scenario)
        return cache[(path, scenario)]

    return get


def _first_of_each_mode() -> set[Path]:
    """The first shipped model of each action mode: loading and replaying do not depend on the model beyond its mode."""
    first: dict[str, Path] = {}
    for path in SHIPPED:
        first.setdefault(json.loads((path / "args.json").read_text())["action_mode"], path)
    return set(first.values())


@pytest.mark.parametrize(
    "path",
    [pytest.param(p, marks=() if p in _first_of_each_mode() else pytest.mark.extended) for p in SHIPPED],
    ids=lambda p: p.name,
)
def test_shipped_model_evaluates_identically_twice(path, evaluations):
    """Same machine, same seeds: a freshly loaded model's episodes equal the earlier ones in every metric, exactly."""
    scenario = json.loads((path / "args.json").read_text())["scenario"]
    assert _replay(path, scenario) == evaluations(path, scenario)


def _scenarios_of(path: Path) -> list[str]:
    return list(_published(path))


@pytest.mark.parametrize(
    ("path", "scenario"), [pytest.param(p, s, id=f"{p.name}-{s}") for p in SHIPPED for s in _scenarios_of(p)]
)
def test_shipped_model_reproduces_its_published_mean_return(path, scenario, evaluations):
    """The mean return over the first SUBSET held-out seeds, replayed through ``usv-formation evaluate``'s code."""
    published = _published(path)[scenario]
    seeds = sorted(published)[:SUBSET]
    expected = float(np.mean([published[s] for s in seeds]))
    spread = float(np.std(list(published.values()), ddof=1))
    got = float(np.mean([episode["return"] for episode in evaluations(path, scenario)]))
    assert got == pytest.approx(expected, abs=TOLERANCE * spread), (
        f"{path.name} on {scenario}, seeds {seeds}: mean return {got:.3f} against the published {expected:.3f} "
        f"(allowed: {TOLERANCE} x the seed-to-seed spread {spread:.1f}); the env, the model or the loader changed: "
        "re-run the README's evaluation command"
    )
