"""The case study's acceptance on paper2006 under NSB: a few seeds by default, 20 when slow tests run.

Whole missions run on both backends: the compiled one, and numpy alone (the core install),
also with numba made unimportable, where ``backend="auto"`` must fall back to numpy.
"""

import hashlib
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from usv_formation_env import make_config
from usv_formation_env.acceptance import check_mission, expected_station_offset
from usv_formation_env.analysis import oscillatory_damping_ratio, station_keeping_eigenvalues
from usv_formation_env.config import ControllerConfig, paper_controller
from usv_formation_env.rollout import run_mission


def _assert_all_pass(seeds, backend_config):
    record = run_mission(make_config("paper2006", config=backend_config), seed=seeds)
    results = check_mission(record)
    failures = {r["seed"]: [k for k, ok in r["checks"].items() if not ok] for r in results if not r["passed"]}
    assert not failures, f"acceptance failed on seeds {failures}"
    assert expected_station_offset(record) == pytest.approx(np.hypot(10.0, 30.0) / 40.0)
    return results


@pytest.mark.parametrize("backend", ["numba", pytest.param("numpy", marks=pytest.mark.extended)], indirect=True)
def test_paper2006_acceptance_on_unseen_seeds(backend_config):
    # On numpy the three seeds cost ~30 s of CPU (one alone ~20 s: the step's Python overhead dominates): an
    # extended check, as the numpy backend's steps are checked against the golden record on every scenario.
    for r in _assert_all_pass([501, 502, 503], backend_config):
        assert r["min_vessel_distance_m"] > 2.0
        assert r["final_barycenter_error_m"] == pytest.approx(0.79, rel=0.25)


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["numba"], indirect=True)
def test_paper2006_acceptance_twenty_seeds(backend_config):
    # Compiled only: on numpy the twenty seeds would cost ~80 s of CPU, and the three unseen seeds
    # above already run that path whole.
    _assert_all_pass(list(range(20)), backend_config)


def _digests(backend):
    """Digests of a 10 s NSB mission and of a 3 s env episode (constant actions) on ``backend``."""
    import usv_formation_env as usv

    record = run_mission(make_config("paper2006", max_time=10.0, config={"simulation": {"backend": backend}}), seed=[7])
    mission = hashlib.sha256(
        b"".join(np.ascontiguousarray(getattr(record, name)).tobytes() for name in ("eta", "nu", "collisions"))
    )
    env = usv.parallel_env(max_time=3.0, config={"simulation": {"backend": backend}})
    obs, _ = env.reset(seed=7)
    episode = hashlib.sha256()
    while env.agents:
        obs, rewards, *_ = env.step({a: np.full(2, 0.1, np.float32) for a in env.agents})
        episode.update(b"".join(o.tobytes() for o in obs.values()) + np.array(list(rewards.values())).tobytes())
    return f"{mission.hexdigest()} {episode.hexdigest()}"


def test_without_numba_auto_falls_back_to_numpy():
    """The core install: with numba unimportable, "auto" runs whole missions and episodes, as the numpy backend does."""
    child = textwrap.dedent(
        f"""
        import sys
        sys.modules["numba"] = None  # `import numba` now raises ImportError
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from test_acceptance import _digests
        from usv_formation_env import make_config
        from usv_formation_env.rollout import run_mission
        try:
            run_mission(make_config("paper2006", max_time=0.2, config={{"simulation": {{"backend": "numba"}}}}))
        except ImportError as error:
            assert "numba" in str(error), error
        else:
            raise AssertionError('backend="numba" without numba must raise ImportError')
        print(_digests("auto"))
        """
    )
    result = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip().splitlines()[-1] == _digests("numpy")


def test_paper_literal_gains_cannot_hold_station():
    # Linearised station keeping: the paper's yaw gains are unstable (the vessels spin),
    # the defaults are stable with a well-damped slowest oscillation.
    literal = station_keeping_eigenvalues(paper_controller())
    default = station_keeping_eigenvalues(ControllerConfig())
    assert np.max(literal.real) > 0.05
    assert np.max(default.real) < 0.0
    assert oscillatory_damping_ratio(default) > 0.3


def test_heading_only_steering_is_at_best_lightly_damped():
    # Without the course lead, no yaw gains over two decades damp station keeping well;
    # the paper's are unstable.
    for k_p3 in (5.0, 10.0, 25.0, 80.0, 320.0):
        for k_d3 in (0.1, 0.5, 2.0, 8.0, 40.0):
            eig = station_keeping_eigenvalues(ControllerConfig(k_p3=k_p3, k_d3=k_d3, course_lead_gain=0.0))
            assert oscillatory_damping_ratio(eig) < 0.1, (k_p3, k_d3)
