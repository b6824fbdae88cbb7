"""Interval estimates over runs (the seed is the unit), after rliable (Agarwal et al. 2021).

"Deep reinforcement learning at the edge of the statistical precipice" recommends reporting,
instead of p-values over a handful of runs, point estimates with stratified-bootstrap confidence
intervals: the interquartile mean (IQM) of scores, performance profiles (the fraction of runs
above each score threshold) and the probability of improvement of one method over another.
This module computes them on numpy and scipy; it follows rliable's definitions (repository
google-research/rliable), written anew:

- IQM: the 25 % trimmed mean of all (run, task) scores pooled, ``scipy.stats.trim_mean(x, 0.25)``
  (rliable/metrics.py:61-70, ``aggregate_iqm``).
- Stratified bootstrap: each replicate resamples runs with replacement *within each task*
  independently (the task is the stratum; tasks are not resampled), rliable/library.py:26-124
  (``StratifiedBootstrap``, ``update_indices``); percentile intervals, as rliable's default
  ``method='percentile'`` (library.py:211-282). We draw :data:`BOOTSTRAP_REPS` replicates (rliable
  uses 50 000 for aggregates and 2 000 for profiles): the report must stay fast, and the interval
  ends move by well under a percent of the interval width between 2 000 and 50 000.
- Performance profile: at threshold tau, the fraction of runs whose score exceeds tau
  (``run_score_deviation``, library.py:287-289), averaged over tasks with equal weight (rliable
  pools a runs x tasks matrix, which weighs tasks equally when every task has the same number
  of runs; ours may differ per task, so we average per-task fractions).
- Probability of improvement P(X > Y): per task the Mann-Whitney U statistic over all pairs of
  runs divided by the number of pairs (ties count one half), averaged over tasks
  (metrics.py:73-97, ``probability_of_improvement``); its interval resamples the runs of X and
  of Y independently within each task (library.py:127-208, ``StratifiedIndependentBootstrap``).

Every bootstrap draws from a generator seeded by :func:`stable_rng` from the names of what it
estimates, so a report is the same, byte for byte, every time it is built. Estimates of runs are
seeded by the runs themselves (:func:`runs_rng`: their ids, not the label a table gives their
method), so the same runs get the same interval in every table that shows them: with or without
other methods beside them, labelled as the reference's or not. Where a method has
fewer than :data:`MIN_RUNS_FOR_INTERVALS` runs, a bootstrap over them understates the
uncertainty (it cannot show variation those few runs did not see): tables mark such entries.
"""

from __future__ import annotations

import hashlib
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from morphbench.leaderboard.defaults import CONFIDENCE

BOOTSTRAP_REPS = 2000
"""Bootstrap replicates of every interval."""
BOOTSTRAP_SEED = 20211213
"""Base seed of every bootstrap (mixed with the names of what is estimated): reports are reproducible."""
MIN_RUNS_FOR_INTERVALS = 5
"""Fewer runs than this per method and task: intervals are shown but marked as resting on thin evidence."""
IQM_TRIM = 0.25
"""The interquartile mean trims this fraction of scores from each end."""


@dataclass(frozen=True)
class Interval:
    """A point estimate with its bootstrap confidence interval.

    Attributes:
        value: the estimate on the data.
        low, high: the interval's ends (equal to ``value`` when there is nothing to resample).
    """

    value: float
    low: float
    high: float


def stable_rng(*names: object) -> np.random.Generator:
    """A generator seeded from :data:`BOOTSTRAP_SEED` and ``names`` (the same names, the same draws)."""
    digest = hashlib.sha256(repr((BOOTSTRAP_SEED, *names)).encode("utf-8", "surrogatepass")).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "big"))


def runs_rng(purpose: str, task: str, run_ids: Sequence[str]) -> np.random.Generator:
    """The generator of a bootstrap over the runs ``run_ids`` on ``task`` (the same runs, the same
    draws, whatever the table and the label of their method)."""
    return stable_rng(purpose, task, *sorted(run_ids))


def iqm(scores: np.ndarray, axis: int | None = None) -> np.ndarray | float:
    """Interquartile mean: the mean of the middle half of ``scores`` (25 % trimmed from each end)."""
    return stats.trim_mean(scores, IQM_TRIM, axis=axis)


def resample(strata: Sequence[np.ndarray], rng: np.random.Generator, reps: int = BOOTSTRAP_REPS) -> list[np.ndarray]:
    """Stratified bootstrap replicates: per stratum a ``(reps, n)`` array of its values drawn with replacement."""
    return [np.asarray(values, dtype=np.float64)[rng.integers(0, len(values), size=(reps, len(values)))]
            for values in strata]


def percentile_interval(estimate: float | np.ndarray, replicates: np.ndarray,
                        confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """Percentile interval ends of bootstrap ``replicates`` (first axis: replicates)."""
    tail = 100 * (1 - confidence) / 2
    low, high = np.percentile(replicates, [tail, 100 - tail], axis=0)
    return np.minimum(low, estimate), np.maximum(high, estimate)


def bootstrap(statistic: Callable[[Sequence[np.ndarray]], np.ndarray], strata: Sequence[np.ndarray],
              rng: np.random.Generator, confidence: float = CONFIDENCE, reps: int = BOOTSTRAP_REPS) -> Interval:
    """A statistic of stratified samples with its percentile interval.

    Args:
        statistic: maps a list of per-stratum arrays of shape ``(r, n_stratum)`` to ``(r,)`` values;
            it is called once on the data (``r = 1``) and once on all replicates.
        strata: one 1-D array of run values per stratum (task); every one non-empty.
        rng: the generator (see :func:`stable_rng`).
    """
    strata = [np.asarray(s, dtype=np.float64) for s in strata]
    value = float(statistic([s[None, :] for s in strata])[0])
    if all(len(s) < 2 for s in strata):
        return Interval(value, value, value)
    low, high = percentile_interval(value, statistic(resample(strata, rng, reps)), confidence)
    return Interval(value, float(low), float(high))


def pooled_mean(samples: Sequence[np.ndarray]) -> np.ndarray:
    """Mean of every (run, stratum) value, per replicate: ``(r,)``."""
    return np.concatenate(samples, axis=1).mean(axis=1)


def pooled_iqm(samples: Sequence[np.ndarray]) -> np.ndarray:
    """Interquartile mean of every (run, stratum) value, per replicate: ``(r,)``."""
    return np.asarray(iqm(np.concatenate(samples, axis=1), axis=1))


def mean_interval(values: np.ndarray, rng: np.random.Generator, confidence: float = CONFIDENCE) -> Interval:
    """Mean of one sample of runs with its bootstrap interval."""
    return bootstrap(pooled_mean, [values], rng, confidence)


def iqm_interval(strata: Sequence[np.ndarray], rng: np.random.Generator, confidence: float = CONFIDENCE) -> Interval:
    """IQM of the pooled runs of every stratum with its stratified-bootstrap interval."""
    return bootstrap(pooled_iqm, strata, rng, confidence)


def score_profile(samples: Sequence[np.ndarray], taus: np.ndarray) -> np.ndarray:
    """Fraction of runs with a score above each tau, averaged over strata: ``(r, len(taus))``."""
    return np.mean([(s[:, :, None] > taus[None, None, :]).mean(axis=1) for s in samples], axis=0)


def performance_profile(strata: Sequence[np.ndarray], taus: np.ndarray, rng: np.random.Generator,
                        confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Performance profile (run-score distribution) at ``taus`` with pointwise bootstrap bands.

    Returns:
        ``(profile, low, high)``, each ``(len(taus),)``.
    """
    strata = [np.asarray(s, dtype=np.float64) for s in strata]
    profile = score_profile([s[None, :] for s in strata], taus)[0]
    if all(len(s) < 2 for s in strata):
        return profile, profile.copy(), profile.copy()
    low, high = percentile_interval(profile, score_profile(resample(strata, rng), taus), confidence)
    return profile, low, high


def improvement_probability(x: Sequence[np.ndarray], y: Sequence[np.ndarray]) -> np.ndarray:
    """P(X > Y) per replicate: per stratum the share of (x run, y run) pairs with x above y (ties one
    half), averaged over strata. ``x`` and ``y`` hold per-stratum ``(r, n)`` arrays in the same order."""
    per_stratum = []
    for a, b in zip(x, y):
        above = (a[:, :, None] > b[:, None, :]).mean(axis=(1, 2))
        tied = (a[:, :, None] == b[:, None, :]).mean(axis=(1, 2))
        per_stratum.append(above + 0.5 * tied)
    return np.mean(per_stratum, axis=0)


def improvement_interval(x: Sequence[np.ndarray], y: Sequence[np.ndarray], rng: np.random.Generator,
                         confidence: float = CONFIDENCE) -> Interval:
    """P(X > Y) over the strata both ran, with an interval resampling X's and Y's runs independently."""
    x = [np.asarray(s, dtype=np.float64) for s in x]
    y = [np.asarray(s, dtype=np.float64) for s in y]
    value = float(improvement_probability([s[None, :] for s in x], [s[None, :] for s in y])[0])
    if all(len(s) < 2 for s in x + y):
        return Interval(value, value, value)
    replicates = improvement_probability(resample(x, rng), resample(y, rng))
    low, high = percentile_interval(value, replicates, confidence)
    return Interval(value, float(low), float(high))


def pooled_improvement_interval(x_runs: Sequence[np.ndarray], y_runs: Sequence[np.ndarray], rng: np.random.Generator,
                                confidence: float = CONFIDENCE, reps: int = BOOTSTRAP_REPS) -> Interval:
    """P(X > Y) between values pooled over runs (a design of X against a design of Y, ties one half),
    with an interval that resamples runs, not values: the run stays the unit, as the seed is.

    A pooled sample's value is the share of (x value, y value) pairs with x above y; over
    resampled runs it is the pair-weighted mean of the per-run-pair shares, so each run pair's
    share is computed once (``A[i, j]`` with weight ``n_i n_j``) and a replicate only indexes it.

    Args:
        x_runs, y_runs: one 1-D array of values per run (e.g. every fitness a run evaluated on a
            task); every array non-empty.
    """
    shares = np.empty((len(x_runs), len(y_runs)))
    for j, ys in enumerate(y_runs):
        ordered = np.sort(np.asarray(ys, dtype=np.float64))
        for i, xs in enumerate(x_runs):
            below = np.searchsorted(ordered, xs, side="left")
            tied = np.searchsorted(ordered, xs, side="right") - below
            shares[i, j] = (below.sum() + 0.5 * tied.sum()) / (len(xs) * len(ordered))
    weights = np.outer([len(xs) for xs in x_runs], [len(ys) for ys in y_runs]).astype(np.float64)
    value = float((shares * weights).sum() / weights.sum())
    if len(x_runs) < 2 and len(y_runs) < 2:
        return Interval(value, value, value)
    i = rng.integers(0, len(x_runs), size=(reps, len(x_runs)))[:, :, None]
    j = rng.integers(0, len(y_runs), size=(reps, len(y_runs)))[:, None, :]
    replicates = (shares[i, j] * weights[i, j]).sum(axis=(1, 2)) / weights[i, j].sum(axis=(1, 2))
    low, high = percentile_interval(value, replicates, confidence)
    return Interval(value, float(low), float(high))


def bootstrap_mean_curve(curves: np.ndarray, rng: np.random.Generator, confidence: float = CONFIDENCE,
                         reps: int = BOOTSTRAP_REPS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean best-so-far curve over runs (rows) with a pointwise bootstrap band.

    The band is the percentile interval of the means of resampled runs: a mean of observed values
    lies between their minimum and maximum, so the band never leaves the range the runs attained
    (a Student-t band can: above a task's maximum fitness, below its minimum). Columns where no run
    has a value are NaN.

    Returns:
        ``(mean, low, high)``, each ``(columns,)``.
    """
    curves = np.asarray(curves, dtype=np.float64)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns stay NaN
        mean = np.nanmean(curves, axis=0)
        if curves.shape[0] < 2:
            return mean, mean.copy(), mean.copy()
        drawn = curves[rng.integers(0, curves.shape[0], size=(reps, curves.shape[0]))]
        replicates = np.nanmean(drawn, axis=1)
        tail = 100 * (1 - confidence) / 2
        spread = np.nanpercentile if np.isnan(replicates).any() else np.percentile
        low, high = spread(replicates, [tail, 100 - tail], axis=0)
    return mean, np.fmin(low, mean), np.fmax(high, mean)
