"""Statistics of a leaderboard: normalised scores, interquartile means with stratified bootstrap intervals, performance profiles.

The scores of one policy are a matrix (runs, tasks), as rliable (Agarwal et al., "Deep
reinforcement learning at the edge of the statistical precipice", NeurIPS 2021) arranges
them: a row per training seed, a column per scenario, each entry the normalised score of
that cell (:func:`normalized_score`). The aggregates pool every entry of the matrix:

- ``iqm``: the interquartile mean, the mean of the middle 50 % of the entries
  (rliable's ``aggregate_iqm``, ``scipy.stats.trim_mean(scores, 0.25)``);
- ``mean``: the mean of the entries.

Their 95 % intervals are percentile intervals of rliable's stratified bootstrap: each
replicate redraws, with replacement and within each scenario, as many runs as the scenario
has, so the interval measures what another set of training seeds would give on the same
scenarios. A policy with one run per scenario (a scripted one, which is not trained) gets a
point interval: every replicate of its matrix is the matrix itself, so it is not resampled.
rliable draws its resampling indices from numpy's global generator; each
call here seeds it with ``seed`` and restores its state afterwards, so the same scores give
the same intervals and the caller's global stream is left as it was.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

__all__ = ["interval_estimates", "normalized_score", "performance_profiles"]


def normalized_score(returns: np.ndarray | Sequence[float] | float, random_return: float, nsb_return: float) -> np.ndarray:
    """``(returns - random_return) / (nsb_return - random_return)``: 0 at the random policy's mean return, 1 at NSB's.

    Args:
        returns: returns (any shape) on the seeds where the two references were measured.
        random_return, nsb_return: the random policy's and NSB's mean returns on those seeds.

    Raises:
        ValueError: if the references are not finite or equal (no scale to normalise by).
    """
    span = float(nsb_return) - float(random_return)
    if not np.isfinite(span) or span == 0.0:
        raise ValueError(
            f"cannot normalise by random_return={random_return!r} and nsb_return={nsb_return!r}: they must be finite and differ"
        )
    return (np.asarray(returns, dtype=float) - float(random_return)) / span


def _matrices(scores: Mapping[str, Any], reps: int) -> dict[str, np.ndarray]:
    if reps < 1:
        raise ValueError(f"reps={reps} is invalid: the bootstrap needs at least one replicate")
    out = {}
    for name, value in scores.items():
        matrix = np.asarray(value, dtype=float)
        if matrix.ndim != 2 or matrix.size == 0 or not np.all(np.isfinite(matrix)):
            raise ValueError(
                f"the scores of {name!r} must be a finite matrix (runs, tasks) with at least one entry, got shape {matrix.shape}"
            )
        out[name] = matrix
    return out


@contextmanager
def _global_numpy_seed(seed: int) -> Iterator[None]:
    """numpy's global generator seeded with ``seed`` inside the block, its former state restored after it."""
    state = np.random.get_state()  # noqa: NPY002 (rliable's bootstrap draws from the legacy global generator)
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _aggregates(scores: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(scores), metrics.aggregate_mean(scores)])


def interval_estimates(scores: Mapping[str, Any], reps: int, seed: int) -> dict[str, dict[str, Any]]:
    """IQM and mean of every policy's score matrix, with 95 % stratified bootstrap intervals (rliable).

    Args:
        scores: policy name -> scores (runs, tasks).
        reps: bootstrap replicates.
        seed: seed of the bootstrap's draws (each policy's from the same seed).

    Returns:
        policy name -> ``{"iqm": x, "mean": y, "ci95": {"iqm": [lo, hi], "mean": [lo, hi]}}``.
    """
    from rliable import library

    out: dict[str, dict[str, Any]] = {}
    for name, matrix in _matrices(scores, reps).items():
        if matrix.shape[0] == 1:  # one run per scenario: each replicate is the matrix itself
            iqm, mean = low = high = _aggregates(matrix)
        else:
            with _global_numpy_seed(seed):
                points, intervals = library.get_interval_estimates({name: matrix}, _aggregates, reps=reps)
            (iqm, mean), (low, high) = points[name], intervals[name]
        out[name] = {
            "iqm": float(iqm),
            "mean": float(mean),
            "ci95": {"iqm": [float(low[0]), float(high[0])], "mean": [float(low[1]), float(high[1])]},
        }
    return out


def performance_profiles(scores: Mapping[str, Any], taus: np.ndarray, reps: int, seed: int) -> dict[str, dict[str, np.ndarray]]:
    """Score distributions: the fraction of a policy's (run, task) scores above each threshold, with 95 % intervals.

    Args:
        scores: policy name -> scores (runs, tasks).
        taus: thresholds (K,).
        reps: bootstrap replicates of the intervals.
        seed: seed of the bootstrap's draws.

    Returns:
        policy name -> ``{"profile": (K,), "ci95": (2, K)}`` (lower and upper bounds).
    """
    from rliable import library

    taus = np.asarray(taus, dtype=float)
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, matrix in _matrices(scores, reps).items():
        if matrix.shape[0] == 1:  # one run per scenario: each replicate is the matrix itself
            profile = _score_distribution(matrix, taus)
            out[name] = {"profile": profile, "ci95": np.stack([profile, profile])}
            continue
        with _global_numpy_seed(seed):
            profiles, intervals = library.create_performance_profile(
                {name: matrix}, taus, custom_profile_func=_score_distribution, reps=reps
            )
        out[name] = {"profile": np.asarray(profiles[name], dtype=float), "ci95": np.asarray(intervals[name], dtype=float)}
    return out


def _score_distribution(scores: np.ndarray, taus: np.ndarray) -> np.ndarray:
    """The fraction of the entries of ``scores`` above each of ``taus`` (K,): rliable's ``score_distributions``, vectorised."""
    return np.mean(np.asarray(scores).reshape(-1, 1) > np.asarray(taus).reshape(1, -1), axis=0)
