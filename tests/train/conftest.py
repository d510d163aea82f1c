"""Helpers of the training tests: a tiny training run of ``train/ppo.py`` (or another recipe), in this process or a fresh one."""

from __future__ import annotations

import contextlib
import importlib
import io
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

REPO = Path(__file__).resolve().parents[2]

TINY_EPISODES = [
    "--max-time", "3",
    "--eval-max-time", "3",
    "--eval-episodes", "1",
    "--eval-seeds", "900000-900001",
    "--throughput-seconds", "0.2",
    "--no-progress-bar",
]  # fmt: skip
"""The episodes of every tiny run: 30 steps long, one evaluation episode."""

TINY = ["--num-envs", "1", "--n-steps", "32", "--batch-size", "128", "--n-epochs", "1", *TINY_EPISODES]
"""A budget of seconds: one episode, 30 steps long, 8 slots, a 256-sample rollout."""

SAC_TINY = [
    "--num-envs", "1", "--batch-size", "64", "--buffer-size", "2000", "--learning-starts", "64", "--gradient-steps", "2",
    *TINY_EPISODES,
]  # fmt: skip
"""The SAC recipe's budget of seconds: the same episodes, a buffer of 2,000 transitions, updates after 64."""

BUDGETS = {"train.sac": SAC_TINY}
"""The tiny budget of each recipe module whose arguments differ from :data:`TINY`'s."""


def train(
    run_dir: Path,
    *extra: str,
    timeout: float = 120.0,
    module: str = "train.ppo",
    flags: Sequence[str] = (),
    fresh_process: bool = False,
) -> subprocess.CompletedProcess:
    """Run ``python -m MODULE *flags BUDGET --run-dir RUN_DIR *extra`` with the module's tiny budget (default ``train.ppo``).

    ``flags`` (a learner's) come before the budget, ``extra`` after it. The test fails with the output if the run fails.
    By default the recipe's ``main`` runs in the test's process, its output captured: a fresh process would spend
    4-9 s importing torch, its compiler stack (which the first optimizer imports) and stable-baselines3 before a
    run of a second. ``fresh_process=True`` runs the command itself (with ``timeout``), as
    ``tests/train/test_learners.py`` does for every recipe: the ``python -m`` entry, and reproducibility across
    processes.
    """
    argv = [*flags, *BUDGETS.get(module, TINY), "--run-dir", str(run_dir), *extra]
    cmd = [sys.executable, "-m", module, *argv]
    if fresh_process:
        proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout)
    else:
        proc = _in_this_process(cmd, module, argv)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def _in_this_process(cmd: list[str], module: str, argv: list[str]) -> subprocess.CompletedProcess:
    """``importlib.import_module(module).main(argv)``, its stdout and stderr captured, as a finished process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = importlib.import_module(module).main(argv)
        except SystemExit as exc:  # argparse and the recipes' refusals; a message exits 1, as the interpreter does
            code = exc.code
            if code is not None and not isinstance(code, int):
                print(code, file=sys.stderr)
                code = 1
    return subprocess.CompletedProcess(cmd, code or 0, out.getvalue(), err.getvalue())


@pytest.fixture(scope="session")
def tiny_residual_run(tmp_path_factory) -> Path:
    """A run directory of a finished tiny residual run (trained once per test session)."""
    run_dir = tmp_path_factory.mktemp("runs") / "residual"
    train(run_dir, "--action-mode", "residual", "--total-timesteps", "512")
    return run_dir


@pytest.fixture
def run_training():
    """:func:`train` as a fixture: ``run_training(run_dir, *extra_flags)``."""
    return train
