"""The ``usv-formation`` command line and the core benchmark script, run as a user would (subprocesses)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
METRIC_KEYS = (
    "collisions",
    "min_vessel_distance_m",
    "min_obstacle_distance_m",
    "final_formation_error_m",
    "final_barycenter_error_m",
    "final_heading_deg",
    "final_max_yaw_rate_rad_s",
)


def run_cli(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "usv_formation_env.cli", *args], capture_output=True, text=True, timeout=timeout, cwd=REPO
    )


def test_reproduce_short_mission_writes_every_output(tmp_path):
    pytest.importorskip("matplotlib")
    image = pytest.importorskip("PIL.Image")
    out = tmp_path / "repro"
    result = run_cli("reproduce", "--out", str(out), "--seed", "3", "--max-time", "3")
    assert result.returncode == 0, f"reproduce failed:\n{result.stdout}\n{result.stderr}"
    assert "collisions" in result.stdout, "the human summary of the metrics should be printed"
    for name in ("fig3_snapshots", "fig4_paths", "fig5_obstacle_error", "fig6_barycenter_error", "fig7_formation_error"):
        with image.open(out / f"{name}.png") as png:
            assert png.format == "PNG", name
            assert min(png.size) > 200, f"{name}.png is suspiciously small: {png.size}"
            png.verify()
    with image.open(out / "mission.gif") as gif:
        assert gif.format == "GIF"
        assert gif.n_frames > 10, "the animation should have one frame per recorded step of this short mission"
    metrics = json.loads((out / "metrics.json").read_text())
    missing = [k for k in (*METRIC_KEYS, "scenario", "seed", "wall_time_s", "config") if k not in metrics]
    assert not missing, f"metrics.json lacks {missing}"
    assert metrics["scenario"] == "paper2006" and metrics["seed"] == 3
    assert metrics["config"]["simulation"]["duration"] == 3.0, "--max-time should set the mission length"
    assert isinstance(metrics["collisions"], int)


def test_unknown_scenario_exits_2_listing_known_scenarios(tmp_path):
    result = run_cli("reproduce", "--out", str(tmp_path), "--scenario", "no-such-scenario")
    assert result.returncode == 2, result.stdout + result.stderr
    assert "no-such-scenario" in result.stderr and "paper2006" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr, "a bad scenario name should give a message, not a traceback"
    assert not any(tmp_path.iterdir()), "nothing should be written before the config is valid"


def test_bad_mission_length_exits_2_naming_the_field(tmp_path):
    result = run_cli("reproduce", "--out", str(tmp_path), "--max-time", "-5")
    assert result.returncode == 2
    assert "duration" in result.stderr and "Traceback" not in result.stderr, result.stderr


def test_missing_matplotlib_names_the_plot_extra(tmp_path):
    code = (
        "import sys; sys.modules['matplotlib'] = None;"  # makes `import matplotlib` raise ImportError
        "from usv_formation_env.cli import main;"
        f"sys.exit(main(['reproduce', '--out', {str(tmp_path)!r}, '--max-time', '1']))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert result.returncode == 1
    assert 'pip install "usv-formation[plot]"' in result.stderr, result.stderr


def test_no_command_prints_help_and_exits_2():
    result = subprocess.run([sys.executable, "-m", "usv_formation_env"], capture_output=True, text=True, timeout=60, cwd=REPO)
    assert result.returncode == 2
    assert "reproduce" in result.stderr


def test_cli_and_render_import_without_matplotlib():
    code = "import sys, usv_formation_env.cli, usv_formation_env.render;sys.exit(1 if 'matplotlib' in sys.modules else 0)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, "importing the CLI or the render package must not import matplotlib"


def test_benchmark_script_quick_mode(tmp_path):
    out = tmp_path / "bench.json"
    result = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "benchmark_core.py"), "--quick", "--batch-sizes", "1", "64", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    data = json.loads(out.read_text())
    assert {"cpu", "cores", "numpy", "platform", "date"} <= set(data["machine"])
    assert [(r["backend"], r["batch_size"]) for r in data["results"]] == [
        ("numpy", 1),
        ("numpy", 64),
        ("numba", 1),
        ("numba", 64),
    ]
    assert all(r["vessel_s_per_wall_s_median"] > 0 for r in data["results"])


def test_config_overrides_reach_the_mission_and_bad_ones_name_the_field():
    from usv_formation_env import make_config
    from usv_formation_env.cli import apply_overrides
    from usv_formation_env.config import ConfigError

    base = make_config("paper2006")
    config = apply_overrides(base, ["guidance.activation=set_based", "n_vessels=12", "controller.k_p3=30.5"])
    assert (config.guidance.activation, config.n_vessels, config.controller.k_p3) == ("set_based", 12, 30.5)
    assert config.guidance.priority_rule == base.guidance.priority_rule  # the rest untouched
    assert apply_overrides(base, []) is base
    for bad, field in [("guidance.bogus=1", "bogus"), ("nokey", "KEY=VALUE"), ("guidance.activation=nonsense", "activation")]:
        with pytest.raises(ConfigError, match=field):
            apply_overrides(base, [bad])


def test_check_with_overrides_records_them(tmp_path):
    out = tmp_path / "check.json"
    result = run_cli("check", "--seeds", "1", "--set", "guidance.activation=set_based", "--json", str(out))
    assert result.returncode == 0, result.stdout + result.stderr
    payload = json.loads(out.read_text())
    assert payload["overrides"] == ["guidance.activation=set_based"] and payload["passed"] is True
    bad = run_cli("check", "--seeds", "1", "--set", "guidance.activation=nonsense")
    assert bad.returncode == 2 and "activation" in bad.stderr


@pytest.mark.parametrize(
    "command",
    [
        ("reproduce", "--out", "unused", "--max-time", "1"),
        ("check", "--seeds", "1"),
        ("evaluate", "--policy", "nsb", "--episodes", "1", "--max-time", "1"),
        ("benchmark", "--quick", "--no-competitors"),
    ],
)
def test_every_mission_command_rejects_a_bad_set_naming_the_key(command, tmp_path):
    result = run_cli(*command, "--set", "guidance.bogus=1")
    assert result.returncode == 2, result.stdout + result.stderr
    assert "bogus" in result.stderr and "config.guidance" in result.stderr
    assert not (REPO / "unused").exists()


def test_evaluate_with_overrides_records_them_and_runs_the_changed_mission(tmp_path):
    out = tmp_path / "eval.json"
    args = ("--policy", "nsb", "--episodes", "1", "--max-time", "1", "--json", str(out))
    result = run_cli("evaluate", *args, "--set", "n_vessels=4", "--set", "guidance.activation=set_based", timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    payload = json.loads(out.read_text())
    assert payload["overrides"] == ["n_vessels=4", "guidance.activation=set_based"]
    assert payload["scenario"] == "paper2006" and payload["seeds"] == [0]


def test_reproduce_with_overrides_records_them_and_without_animation_skips_the_gif(tmp_path):
    pytest.importorskip("matplotlib")
    result = run_cli("reproduce", "--out", str(tmp_path), "--max-time", "1", "--no-animation", "--set", "n_vessels=4")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "fig3_snapshots.png").exists() and not (tmp_path / "mission.gif").exists()
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["overrides"] == ["n_vessels=4"] and metrics["config"]["n_vessels"] == 4
    assert metrics["config"]["world_sampler"] is None
