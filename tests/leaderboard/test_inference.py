"""Interval estimates over runs: IQM, stratified bootstrap, profiles, probability of improvement, curve bands."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from morphbench.leaderboard.inference import (
    bootstrap,
    bootstrap_mean_curve,
    improvement_interval,
    iqm,
    iqm_interval,
    mean_interval,
    performance_profile,
    pooled_improvement_interval,
    pooled_mean,
    stable_rng,
)


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 values: the 2 lowest and 2 highest are trimmed, whatever their size.
    assert iqm(np.array([-100.0, 1, 2, 3, 4, 5, 6, 1000])) == pytest.approx(3.5)
    assert iqm(np.array([1.0, 2.0, 3.0])) == pytest.approx(2.0)  # nothing to trim from 3 values


def test_the_bootstrap_is_seeded_by_names():
    values = np.array([1.0, 4.0, 2.0, 8.0, 5.0])
    first = mean_interval(values, stable_rng("a", "b"))
    assert mean_interval(values, stable_rng("a", "b")) == first
    assert mean_interval(values, stable_rng("a", "c")) != first


def test_mean_interval_holds_the_mean_and_stays_within_the_data():
    values = np.array([1.0, 4.0, 2.0, 8.0, 5.0])
    interval = mean_interval(values, stable_rng("x"))
    assert interval.value == pytest.approx(4.0)
    assert 1.0 <= interval.low < 4.0 < interval.high <= 8.0


def test_equal_runs_give_a_zero_width_interval():
    interval = iqm_interval([np.full(5, 3.0)], stable_rng("x"))
    assert (interval.value, interval.low, interval.high) == (3.0, 3.0, 3.0)


def test_the_bootstrap_resamples_within_each_stratum():
    # Each stratum has one value repeated: any resample within strata keeps the pooled mean at 5,
    # while resampling across strata would spread it from 0 to 10.
    interval = bootstrap(pooled_mean, [np.zeros(4), np.full(4, 10.0)], stable_rng("strata"))
    assert (interval.low, interval.value, interval.high) == (5.0, 5.0, 5.0)


def test_probability_of_improvement_of_a_known_shift():
    rng = np.random.default_rng(0)
    base = [rng.normal(size=5) for _ in range(3)]
    shifted = [b + 100.0 for b in base]
    better = improvement_interval(shifted, base, stable_rng("shift"))
    assert (better.value, better.low, better.high) == (1.0, 1.0, 1.0)
    worse = improvement_interval(base, shifted, stable_rng("shift"))
    assert worse.value == 0.0
    same = improvement_interval(base, base, stable_rng("same"))
    assert same.value == pytest.approx(0.5) and same.low < 0.5 < same.high


def test_probability_of_improvement_counts_ties_one_half_and_averages_tasks():
    # Task 1: x always above y (1.0); task 2: all tied (0.5): the mean is 0.75.
    x = [np.array([2.0, 3.0]), np.array([1.0, 1.0])]
    y = [np.array([0.0, 1.0]), np.array([1.0, 1.0])]
    assert improvement_interval(x, y, stable_rng("ties")).value == pytest.approx(0.75)


def test_performance_profile_is_the_share_of_runs_above_tau_averaged_over_tasks():
    taus = np.array([0.0, 0.5, 1.0])
    strata = [np.array([0.2, 0.6, 0.8, 1.0]), np.array([0.9, 0.9])]
    profile, low, high = performance_profile(strata, taus, stable_rng("profile"))
    # tau 0: all runs above in both tasks; tau 0.5: 3/4 and 2/2; tau 1: none.
    np.testing.assert_allclose(profile, [1.0, (0.75 + 1.0) / 2, 0.0])
    assert np.all(low <= profile) and np.all(profile <= high)
    assert np.all((0 <= low) & (high <= 1))


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 6), st.integers(1, 30)),
              elements=st.floats(-1e6, 1e6, allow_nan=False)))
def test_curve_bands_never_leave_the_range_the_runs_attained(values):
    curves = np.maximum.accumulate(values, axis=1)
    mean, low, high = bootstrap_mean_curve(curves, stable_rng("band"), reps=200)
    tolerance = 1e-9 * (1 + np.abs(curves).max())
    assert np.all(low >= curves.min(axis=0) - tolerance)
    assert np.all(high <= curves.max(axis=0) + tolerance)
    assert np.all((low <= mean + tolerance) & (mean <= high + tolerance))


def test_pooled_improvement_is_the_share_of_pairs_of_pooled_values():
    x_runs = [np.array([1.0, 4.0]), np.array([3.0])]
    y_runs = [np.array([2.0, 3.0, 0.0])]
    # Pairs of x in (1, 4, 3) with y in (2, 3, 0): 1 beats 0; 4 beats all; 3 beats 2 and 0, ties 3.
    expected = (1 + 3 + 2.5) / 9
    interval = pooled_improvement_interval(x_runs, y_runs, stable_rng("pooled"))
    assert interval.value == pytest.approx(expected)
    assert interval.low <= expected <= interval.high


def test_pooled_improvement_resamples_runs_not_values():
    # Two runs of X: one far above Y, one far below. Pooled, X wins half the pairs; resampling runs,
    # the interval spans from "every pair lost" to "every pair won", as two such runs leave open.
    x_runs = [np.full(500, 10.0), np.full(500, -10.0)]
    y_runs = [np.zeros(500), np.zeros(500)]
    interval = pooled_improvement_interval(x_runs, y_runs, stable_rng("runs"))
    assert interval.value == pytest.approx(0.5)
    assert interval.low == 0.0 and interval.high == 1.0
