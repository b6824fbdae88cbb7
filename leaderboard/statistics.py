"""Statistical tests between methods: pairwise Wilcoxon rank-sum tests and a Friedman/Nemenyi analysis.

Per task, methods are compared pairwise with the two-sided Wilcoxon rank-sum (Mann-Whitney U)
test of :func:`scipy.stats.mannwhitneyu`, on the final best fitness of their runs and on the
fitness of all their evaluations. The p-values of one family (one task, one metric, every pair
of methods) are corrected for multiple comparisons with Holm's step-down method. A table marks
a method whose corrected p-value against the column's best method is below :data:`ALPHA`.

Across tasks, the Friedman test (:func:`scipy.stats.friedmanchisquare`, tasks as blocks, the
mean final best fitness over seeds as the value) checks whether the methods' ranks differ at
all; the Nemenyi post-hoc test then gives the critical difference
``CD = q_alpha / sqrt(2) * sqrt(k (k + 1) / (6 N))`` (Demšar 2006; ``q_alpha`` from
:data:`scipy.stats.studentized_range` with infinite degrees of freedom) for ``k`` methods on
``N`` tasks: two methods whose average ranks differ by more than CD differ significantly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from morphbench.leaderboard.defaults import ALPHA
from morphbench.leaderboard.metrics import FINAL_BEST, MEDIAN_FITNESS, KeyResult

MIN_CD_METHODS = 3
"""The Friedman test compares at least three methods."""
MIN_CD_TASKS = 3
"""Fewest tasks (blocks) for which the Friedman/Nemenyi analysis is drawn."""
MIN_CD_SEEDS = 2
"""Fewest runs per method and task for the analysis: a single run's best is too noisy a value."""


@dataclass
class PairwiseTests:
    """Pairwise two-sided rank-sum tests in one family.

    Attributes:
        labels: the methods, in matrix order.
        p_raw: ``(k, k)`` uncorrected p-values (NaN on the diagonal and where a sample is empty).
        p_adjusted: ``(k, k)`` Holm-corrected p-values.
    """

    labels: list[str]
    p_raw: np.ndarray
    p_adjusted: np.ndarray

    def p(self, a: str, b: str) -> float:
        """Corrected p-value between two methods."""
        return float(self.p_adjusted[self.labels.index(a), self.labels.index(b)])


@dataclass
class CriticalDifference:
    """A Friedman test with the Nemenyi critical difference.

    Attributes:
        labels: the methods.
        average_ranks: ``(k,)`` average rank of each method over the blocks (1 = best).
        statistic: Friedman chi-square statistic.
        p_value: its p-value.
        cd: Nemenyi critical difference of average ranks at :attr:`alpha`.
        alpha: significance level.
        n_blocks: number of blocks (tasks).
        groups: sets of methods (indices in rank order) whose ranks differ by less than ``cd``,
            maximal and with at least two members: the bars of a critical-difference diagram.
    """

    labels: list[str]
    average_ranks: np.ndarray
    statistic: float
    p_value: float
    cd: float
    alpha: float
    n_blocks: int
    groups: list[list[str]] = field(default_factory=list)


@dataclass
class KeyStatistics:
    """Tests for one comparison key.

    Attributes:
        pairwise: task -> metric -> tests (metrics :data:`FINAL_BEST` and :data:`MEDIAN_FITNESS`,
            the latter on the whole fitness distribution).
        critical_difference: the Friedman/Nemenyi analysis, or ``None``.
        critical_difference_note: why it is absent, or which methods it leaves out.
    """

    pairwise: dict[str, dict[str, PairwiseTests]]
    critical_difference: CriticalDifference | None
    critical_difference_note: str


TESTED_METRICS: tuple[str, ...] = (FINAL_BEST, MEDIAN_FITNESS)
"""Metrics with pairwise tests: final best on runs, median fitness on all evaluations."""


def rank_sum_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided Wilcoxon rank-sum (Mann-Whitney U) p-value; NaN when a sample is empty."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size == 0 or b.size == 0:
        return math.nan
    p = float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
    return 1.0 if math.isnan(p) else p


def smallest_p(n1: int, n2: int) -> float:
    """The smallest two-sided p-value the exact rank-sum test can give for samples of sizes ``n1``, ``n2``.

    It is ``2 / C(n1 + n2, n1)`` (every value of one sample above every value of the other, no ties):
    0.1 for three runs against three, so three seeds can never show p < 0.05.
    """
    return min(1.0, 2.0 / math.comb(n1 + n2, n1))


def holm(p_values: Sequence[float]) -> np.ndarray:
    """Holm's step-down correction; NaN entries stay NaN and do not count as hypotheses."""
    p = np.asarray(p_values, dtype=float)
    adjusted = np.full(p.shape, np.nan)
    present = np.flatnonzero(~np.isnan(p))
    order = present[np.argsort(p[present], kind="stable")]
    m = order.size
    running = 0.0
    for step, position in enumerate(order):
        running = max(running, min(1.0, (m - step) * p[position]))
        adjusted[position] = running
    return adjusted


def pairwise_rank_sum(samples: dict[str, np.ndarray]) -> PairwiseTests:
    """Rank-sum tests between every pair of methods, Holm-corrected as one family."""
    labels = list(samples)
    k = len(labels)
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)]
    raw = [rank_sum_p(samples[labels[i]], samples[labels[j]]) for i, j in pairs]
    corrected = holm(raw)
    p_raw = np.full((k, k), np.nan)
    p_adjusted = np.full((k, k), np.nan)
    for (i, j), p, q in zip(pairs, raw, corrected):
        p_raw[i, j] = p_raw[j, i] = p
        p_adjusted[i, j] = p_adjusted[j, i] = q
    return PairwiseTests(labels, p_raw, p_adjusted)


def significantly_worse(
    tests: PairwiseTests, values: dict[str, float | None], higher_is_better: bool, alpha: float = ALPHA
) -> dict[str, bool]:
    """Per method: is it worse than the column's best method, with corrected p below ``alpha``?"""
    known = {m: v for m, v in values.items() if v is not None and not math.isnan(v)}
    if not known:
        return {m: False for m in values}
    best = (max if higher_is_better else min)(known, key=lambda m: known[m])
    marks = {}
    for method in values:
        if method == best or method not in tests.labels or best not in tests.labels:
            marks[method] = False
            continue
        p = tests.p(method, best)
        marks[method] = bool(not math.isnan(p) and p < alpha)
    return marks


def friedman_nemenyi(
    values: np.ndarray, labels: Sequence[str], higher_is_better: bool = True, alpha: float = ALPHA
) -> CriticalDifference:
    """Friedman test over blocks (rows) and the Nemenyi critical difference.

    Args:
        values: ``(blocks, methods)`` one value per method and block.
        labels: the methods (columns).
        higher_is_better: rank the largest value 1.
        alpha: significance level of the critical difference.

    Raises:
        ValueError: fewer than :data:`MIN_CD_METHODS` methods or fewer than two blocks, or a
            value that is not finite.
    """
    values = np.asarray(values, dtype=float)
    n_blocks, k = values.shape
    if k < MIN_CD_METHODS or n_blocks < 2:
        raise ValueError(f"the Friedman test needs at least {MIN_CD_METHODS} methods and 2 blocks, got {k} and {n_blocks}")
    if not np.isfinite(values).all():
        raise ValueError("the Friedman test needs a finite value for every method in every block")
    ranks = stats.rankdata(-values if higher_is_better else values, axis=1, method="average")
    average = ranks.mean(axis=0)
    statistic, p_value = stats.friedmanchisquare(*values.T)
    q_alpha = stats.studentized_range.ppf(1 - alpha, k, np.inf) / math.sqrt(2)
    cd = float(q_alpha * math.sqrt(k * (k + 1) / (6 * n_blocks)))
    order = np.argsort(average, kind="stable")
    groups: list[list[str]] = []
    last_end = -1
    for start in range(k):
        end = start
        while end + 1 < k and average[order[end + 1]] - average[order[start]] < cd:
            end += 1
        if end > start and end > last_end:
            groups.append([labels[i] for i in order[start:end + 1]])
            last_end = end
    statistic = float(statistic) if np.isfinite(statistic) else 0.0
    p_value = float(p_value) if np.isfinite(p_value) else 1.0
    return CriticalDifference(list(labels), average, statistic, p_value, cd, alpha, n_blocks, groups)


def key_statistics(result: KeyResult, alpha: float = ALPHA) -> KeyStatistics:
    """Pairwise tests per task and the Friedman/Nemenyi analysis of one comparison key."""
    pairwise: dict[str, dict[str, PairwiseTests]] = {}
    for task, task_result in result.tasks.items():
        pairwise[task] = {
            FINAL_BEST: pairwise_rank_sum({m: r.final_best for m, r in task_result.methods.items()}),
            MEDIAN_FITNESS: pairwise_rank_sum({m: r.fitness for m, r in task_result.methods.items()}),
        }
    complete = [
        label for label in result.methods
        if all(label in t.methods and len(t.methods[label].final_best) >= MIN_CD_SEEDS for t in result.tasks.values())
    ]
    left_out = [label for label in result.methods if label not in complete]
    note = ""
    if left_out:
        note = (f"left out (not run on every task with at least {MIN_CD_SEEDS} seeds): "
                + ", ".join(left_out))
    if len(result.tasks) < MIN_CD_TASKS or len(complete) < MIN_CD_METHODS:
        reason = (f"needs at least {MIN_CD_METHODS} methods run on at least {MIN_CD_TASKS} tasks with "
                  f"{MIN_CD_SEEDS} seeds each; found {len(complete)} such methods on {len(result.tasks)} tasks")
        return KeyStatistics(pairwise, None, reason)
    values = np.array([[float(np.mean(t.methods[m].final_best)) for m in complete] for t in result.tasks.values()])
    return KeyStatistics(pairwise, friedman_nemenyi(values, complete, True, alpha), note)
