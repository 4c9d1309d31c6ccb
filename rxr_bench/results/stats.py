"""Aggregate statistics for leaderboards: the interquartile mean and its bootstrap interval.

Following Agarwal et al. (2021, "Deep RL at the edge of the statistical precipice"): a cell's
score is the interquartile mean (IQM) over seeds, the mean of the middle 50 % of the scores
(``scipy.stats.trim_mean`` with 25 % cut from each end), and its uncertainty a percentile
bootstrap confidence interval. Over several objects the bootstrap is stratified: each
resample draws seeds with replacement within every object separately, then takes the IQM of
all drawn scores together (``scipy.stats.bootstrap`` with one sample per object).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import stats

CONFIDENCE = 0.95
RESAMPLES = 2000
BOOTSTRAP_SEED = 0
"""Fixed, so a table built twice from the same runs is identical to the last digit."""


def iqm(values: Sequence[float] | np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50 % (with 3 values, their mean)."""
    return float(stats.trim_mean(np.asarray(values, dtype=float), 0.25))


def _pooled_iqm(*samples: np.ndarray, axis: int = -1) -> np.ndarray:
    return stats.trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis)


def _percentile_interval(samples: tuple[np.ndarray, ...], statistic, confidence: float,
                         resamples: int, seed: int) -> tuple[float, float]:  # fmt: skip
    """scipy's percentile bootstrap of ``statistic`` over independently resampled ``samples``."""
    result = stats.bootstrap(
        samples,
        statistic,
        n_resamples=resamples,
        confidence_level=confidence,
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    interval = result.confidence_interval
    return (float(interval.low), float(interval.high))


def bootstrap_ci(
    strata: Sequence[Sequence[float] | np.ndarray],
    confidence: float = CONFIDENCE,
    resamples: int = RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float]:
    """Stratified percentile-bootstrap interval of the pooled IQM of ``strata`` (one array
    of seed scores per object). NaN when a stratum has fewer than two scores: one seed says
    nothing about the spread over seeds."""
    samples = tuple(np.asarray(s, dtype=float) for s in strata)
    if not samples or any(len(s) < 2 for s in samples):
        return (float("nan"), float("nan"))
    if all(np.all(s == s[0]) for s in samples) and len({float(s[0]) for s in samples}) == 1:
        value = iqm(np.concatenate(samples))  # the cell's own IQM, to its last bit
        return (value, value)
    return _percentile_interval(samples, _pooled_iqm, confidence, resamples, seed)


def difference_ci(
    strata: Sequence[Sequence[float] | np.ndarray],
    reference: Sequence[Sequence[float] | np.ndarray],
    confidence: float = CONFIDENCE,
    resamples: int = RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float]:
    """(difference, low, high): the pooled IQM of ``strata`` minus that of ``reference`` (one
    array of seed scores per object in each, the objects in the same order), with its
    stratified percentile-bootstrap interval: every object's seeds of both are resampled
    independently. The interval is NaN when a stratum has fewer than two scores."""
    ours = tuple(np.asarray(s, dtype=float) for s in strata)
    theirs = tuple(np.asarray(s, dtype=float) for s in reference)
    if len(ours) != len(theirs) or not ours:
        raise ValueError("difference_ci needs the same objects on both sides")
    difference = iqm(np.concatenate(ours)) - iqm(np.concatenate(theirs))
    samples = ours + theirs
    if any(len(s) < 2 for s in samples):
        return (difference, float("nan"), float("nan"))
    if all(np.all(s == s[0]) for s in samples):
        return (difference, difference, difference)
    k = len(ours)

    def statistic(*resampled: np.ndarray, axis: int = -1) -> np.ndarray:
        return _pooled_iqm(*resampled[:k], axis=axis) - _pooled_iqm(*resampled[k:], axis=axis)

    low, high = _percentile_interval(samples, statistic, confidence, resamples, seed)
    return (difference, low, high)
