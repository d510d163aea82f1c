"""The leaderboard's statistics (train/stats.py, over rliable) against hand computations."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rliable")

from train.stats import interval_estimates, performance_profiles


def test_the_iqm_is_the_mean_of_the_middle_half_of_all_runs_and_scenarios():
    scores = np.array([[0.0, 10.0], [1.0, 2.0], [3.0, -5.0], [4.0, 100.0]])  # 8 entries: drop -5, 0 and 10, 100
    estimate = interval_estimates({"a": scores}, reps=200, seed=0)["a"]
    assert estimate["iqm"] == pytest.approx((1.0 + 2.0 + 3.0 + 4.0) / 4)
    assert estimate["mean"] == pytest.approx(scores.mean())
    for stat in ("iqm", "mean"):
        lo, hi = estimate["ci95"][stat]
        assert lo <= estimate[stat] <= hi


def test_the_bootstrap_resamples_runs_within_each_scenario():
    # every run scores 0 on the first scenario and 1 on the second: any stratified replicate has mean 0.5,
    # a bootstrap that pooled the entries would not
    scores = np.array([[0.0, 1.0]] * 3)
    assert interval_estimates({"a": scores}, reps=500, seed=1)["a"]["ci95"]["mean"] == [0.5, 0.5]
    # one run per scenario (a scripted policy): the interval is a point
    assert interval_estimates({"b": [[0.2, 0.7]]}, reps=100, seed=1)["b"]["ci95"]["iqm"] == pytest.approx([0.45, 0.45])


def test_the_interval_of_two_runs_is_their_range():
    # 2 runs, 1 scenario: a replicate's mean is 0, 0.5 or 1 with probabilities 1/4, 1/2, 1/4, so the 2.5 % and
    # 97.5 % percentiles of many replicates are 0 and 1
    estimate = interval_estimates({"a": [[0.0], [1.0]]}, reps=4000, seed=2)["a"]
    assert estimate["mean"] == 0.5 and estimate["ci95"]["mean"] == pytest.approx([0.0, 1.0])


def test_the_same_seed_gives_the_same_intervals_and_the_global_generator_is_left_alone():
    scores = {"a": np.arange(12.0).reshape(4, 3) ** 1.5, "b": [[1.0, 2.0, 3.0]]}
    np.random.seed(123)  # noqa: NPY002 (the stream rliable's bootstrap draws from: it must be left as it was)
    expected_next = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    first = interval_estimates(scores, reps=300, seed=7)
    assert np.random.random() == expected_next, "the caller's global numpy stream is restored"  # noqa: NPY002
    assert interval_estimates(scores, reps=300, seed=7) == first
    assert interval_estimates(scores, reps=300, seed=8)["a"] != first["a"]


def test_the_performance_profile_is_the_fraction_of_runs_above_each_threshold():
    taus = np.array([-1.0, 0.5, 1.5, 3.0])
    profile = performance_profiles({"a": [[0.0, 1.0], [2.0, 1.0]]}, taus, reps=200, seed=0)["a"]
    np.testing.assert_allclose(profile["profile"], [1.0, 0.75, 0.25, 0.0])
    assert profile["ci95"].shape == (2, 4)
    assert np.all(profile["ci95"][0] <= profile["profile"]) and np.all(profile["profile"] <= profile["ci95"][1])


@pytest.mark.parametrize("bad", [[], [[np.nan, 1.0]], [1.0, 2.0]])
def test_scores_that_are_not_a_finite_matrix_are_refused(bad):
    with pytest.raises(ValueError, match="must be a finite matrix"):
        interval_estimates({"bad": bad}, reps=10, seed=0)


def test_the_profile_is_rliables_score_distribution_and_a_single_run_is_not_resampled():
    from rliable import library

    scores = np.random.default_rng(3).normal(size=(3, 4))
    taus = np.linspace(-2.0, 2.0, 9)
    profiles = performance_profiles({"many": scores, "one": scores[:1]}, taus, reps=100, seed=0)
    np.testing.assert_array_equal(profiles["many"]["profile"], library.score_distributions(scores, taus))
    np.testing.assert_array_equal(profiles["one"]["ci95"], [library.score_distributions(scores[:1], taus)] * 2)
