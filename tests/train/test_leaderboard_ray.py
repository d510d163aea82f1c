"""``python -m train.leaderboard --ray``: a two-trial grid on a two-node Ray cluster on loopback, one trial failing once.

The cluster (``ray.cluster_utils.Cluster``, a head and a worker node of one CPU each) binds
every node to 127.0.0.1 (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``), runs its workers at the
default niceness (``RAY_worker_niceness=0``: at Ray's 15 they would wait for the other
xdist worker's tests) and is shut down at the end of the test whatever happened. The failure
is real: the first training process of one cell is killed (SIGKILL, by its pid) as soon as
it appears, so its trial fails and Tune runs it again.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # read by Ray when imported: every node on 127.0.0.1
pytest.importorskip("ray.tune", reason="the rllib extra is not installed")
pytest.importorskip("rliable")

from train import leaderboard

REPO = Path(__file__).resolve().parents[2]
KILLED_CELL = "open_water__ppo__seed0"


def _training_process(run_dir: Path) -> int | None:
    """The pid of a recipe process training into ``run_dir`` (its command line names it), or None."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"--run-dir" in argv and str(run_dir).encode() in argv:
            return int(entry.name)
    return None


@pytest.fixture
def loopback_cluster(monkeypatch):
    """A two-node Ray cluster on 127.0.0.1, one CPU per node; its address."""
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    monkeypatch.setenv("RAY_worker_niceness", "0")  # the trials share the CPU with the other xdist worker's tests
    monkeypatch.setenv("PYTHONPATH", str(REPO))
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        yield cluster.address
    finally:
        cluster.shutdown()


@pytest.mark.slow
def test_a_two_trial_grid_on_a_two_node_cluster_retries_a_failed_trial_and_merges_both_cells(loopback_cluster, tmp_path):
    out = tmp_path / "grid"
    command = [
        sys.executable, "-m", "train.leaderboard", "--quick", "--seeds", "0", "--out", str(out),
        "--ray", "--address", loopback_cluster, "--cpus-per-trial", "1", "--max-failures", "1",
    ]  # fmt: skip
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    killed = None
    try:
        deadline = time.monotonic() + 300
        while killed is None and process.poll() is None and time.monotonic() < deadline:
            pid = _training_process(out / "cells" / KILLED_CELL)
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed = pid
            time.sleep(0.25)  # a look reads every process's command line (~5 ms of CPU): every 50 ms it took ~10% of a core
        output, _ = process.communicate(timeout=400)
    finally:
        if process.poll() is None:
            process.kill()
    assert killed is not None, f"the training of {KILLED_CELL} never started:\n{output[-3000:]}"
    assert process.returncode == 0, output[-4000:]
    assert "2 trials of 1 CPU each on a cluster of 2 CPUs (2 nodes)" in output
    board = json.loads((out / "leaderboard.json").read_text())
    assert sorted(board["cells"]) == ["open_water__ppo__seed0", "open_water__residual_ppo__seed0"]
    assert board["grid"]["missing"] == []
    errors = list((out / "ray" / "leaderboard").glob("*/error.txt"))
    assert len(errors) == 1 and f"training {KILLED_CELL} failed (exit -9)" in errors[0].read_text()

    # finished cells are skipped: a second run starts no trial and reports the same cells
    again = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "trials of" not in again.stderr
    assert json.loads((out / "leaderboard.json").read_text())["cells"] == board["cells"]


def test_address_without_ray_is_refused(capsys):
    with pytest.raises(SystemExit):
        leaderboard.parse_args(["--quick", "--address", "127.0.0.1:6379"])
    assert "--address='127.0.0.1:6379' needs --ray" in capsys.readouterr().err


def test_the_local_path_imports_no_ray():
    code = "import sys; from train import leaderboard; leaderboard.parse_args(['--quick']); print('ray' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
