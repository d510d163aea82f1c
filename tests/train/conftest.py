"""Helpers of the training tests: a tiny training run of ``train/ppo.py`` in a subprocess."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

REPO = Path(__file__).resolve().parents[2]

TINY = [
    "--num-envs", "1",
    "--n-steps", "32",
    "--batch-size", "128",
    "--n-epochs", "1",
    "--max-time", "3",
    "--eval-max-time", "3",
    "--eval-episodes", "1",
    "--eval-seeds", "900000-900001",
    "--throughput-seconds", "0.2",
    "--no-progress-bar",
]  # fmt: skip
"""A budget of seconds: one episode, 30 steps long, 8 slots, a 256-sample rollout."""


def train(run_dir: Path, *extra: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run ``python -m train.ppo`` with the tiny budget; fail the test with its output if it fails."""
    cmd = [sys.executable, "-m", "train.ppo", *TINY, "--run-dir", str(run_dir), *extra]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="session")
def tiny_residual_run(tmp_path_factory) -> Path:
    """A run directory of a finished tiny residual run (trained once per test session)."""
    run_dir = tmp_path_factory.mktemp("runs") / "residual"
    train(run_dir, "--action-mode", "residual", "--total-timesteps", "512")
    return run_dir


@pytest.fixture(scope="session")
def run_training():
    """:func:`train` as a fixture: ``run_training(run_dir, *extra_flags)``."""
    return train
