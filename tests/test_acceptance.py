"""The case study's acceptance on paper2006 under NSB: a few seeds by default, 20 when slow tests run."""

import numpy as np
import pytest

from usv_formation_env import make_config
from usv_formation_env.acceptance import check_mission, expected_station_offset
from usv_formation_env.analysis import oscillatory_damping_ratio, station_keeping_eigenvalues
from usv_formation_env.config import ControllerConfig, paper_controller
from usv_formation_env.rollout import run_mission


def _assert_all_pass(seeds):
    record = run_mission(make_config("paper2006"), seed=seeds)
    results = check_mission(record)
    failures = {r["seed"]: [k for k, ok in r["checks"].items() if not ok] for r in results if not r["passed"]}
    assert not failures, f"acceptance failed on seeds {failures}"
    assert expected_station_offset(record) == pytest.approx(np.hypot(10.0, 30.0) / 40.0)
    return results


def test_paper2006_acceptance_on_unseen_seeds():
    results = _assert_all_pass([501, 502, 503])
    for r in results:
        assert r["min_vessel_distance_m"] > 2.0
        assert r["final_barycenter_error_m"] == pytest.approx(0.79, rel=0.25)


@pytest.mark.slow
def test_paper2006_acceptance_twenty_seeds():
    _assert_all_pass(list(range(20)))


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
