"""The leaderboard's metrics per (comparison key, task, method), computed over seeds.

The paper's three metrics and two summaries of them:

maximal fitness
    per run, the best fitness among its first ``n`` evaluations for ``n = 1 .. budget``
    (:func:`best_so_far`); per method the mean over runs with a Student-t confidence band
    (:data:`CONFIDENCE`), and the final best fitness of each run.
fitness distribution
    every charged evaluation of every run of the method pooled (invalid designs included, at
    the task's penalty fitness, since they were charged).
evaluations to reach a fraction q of the best known fitness
    the threshold is ``low + q (best - low)`` where ``best`` is the best fitness any run of the
    key reached on the task and ``low`` the worst fitness of a valid, successful evaluation on
    it (so q = 1 means matching the best known design, and the definition holds for fitness of
    any sign); per run, the 1-based count of evaluations after which its best reaches the
    threshold, infinite when it never does.
diversity (top k %)
    the valid evaluations of every method on the task are pooled; the top ``k`` % by fitness are
    kept (``ceil(k N / 100)`` of ``N``, every evaluation tied with the last kept one included);
    each method's diversity is the mean pairwise Hamming distance (in cells) among its designs
    in that pool, ``None`` ("n/a") with fewer than two.

Ranks: within a task methods are ranked per metric (1 = best, ties share the mean rank, a
method without a value ranks after every method with one); average ranks are taken over the
tasks a method ran.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from morphbench.leaderboard.defaults import CONFIDENCE, DIVERSITY_TOP_PERCENTS, REACH_FRACTIONS
from morphbench.leaderboard.loading import ComparisonKey, Dataset, Method, Run, TaskEvaluations

BEST_DESIGNS_SHOWN = 4
"""Distinct best designs kept per method and task for the renders."""
N_MATERIALS = 5
PROVENANCE_CHARS = 48
"""Longest version or git revision shown in a caption (a git hash with ``+dirty`` is 46)."""

FINAL_BEST = "final best fitness"
MEDIAN_FITNESS = "median fitness"


def diversity_metric(percent: float) -> str:
    """Name of the diversity metric for the top ``percent`` %."""
    return f"diversity top {percent:g}%"


def reach_metric(fraction: float) -> str:
    """Name of the evaluations-to-reach metric for ``fraction`` of the best known fitness."""
    return f"evaluations to {fraction:g} of best"


@dataclass
class MethodResult:
    """One method on one task of one comparison key.

    Attributes:
        label: the method's name in tables.
        run_ids: the runs, in seed order.
        seeds: their seeds.
        curves: ``(runs, budget)`` best fitness after ``n = 1 .. budget`` evaluations (NaN before
            a run's first evaluation).
        curve_mean, curve_low, curve_high: ``(budget,)`` mean over runs and its confidence band
            (the band equals the mean with a single run).
        final_best: ``(runs,)`` each run's best fitness.
        fitness: every evaluation's fitness, all runs pooled.
        n_invalid: evaluations of invalid designs.
        n_failed: evaluations that recorded an error.
        reach: fraction -> ``(runs,)`` evaluations needed to reach the threshold (``inf``: never).
        diversity: top percent -> mean pairwise Hamming distance, ``None`` when n/a.
        n_in_top: top percent -> number of the method's evaluations in the pooled top.
        best_designs: up to :data:`BEST_DESIGNS_SHOWN` distinct ``(design digits, fitness)``, best first.
        seconds: total evaluation wall time (s).
    """

    label: str
    run_ids: list[str]
    seeds: list[int]
    curves: np.ndarray
    curve_mean: np.ndarray
    curve_low: np.ndarray
    curve_high: np.ndarray
    final_best: np.ndarray
    fitness: np.ndarray
    n_invalid: int
    n_failed: int
    reach: dict[float, np.ndarray] = field(default_factory=dict)
    diversity: dict[float, float | None] = field(default_factory=dict)
    n_in_top: dict[float, int] = field(default_factory=dict)
    best_designs: list[tuple[np.ndarray, float]] = field(default_factory=list)
    seconds: float = 0.0

    def value(self, metric: str) -> float | None:
        """The method's summary value of a metric (``None`` when not available)."""
        if metric == FINAL_BEST:
            return float(np.mean(self.final_best))
        if metric == MEDIAN_FITNESS:
            return float(np.median(self.fitness))
        for percent, value in self.diversity.items():
            if metric == diversity_metric(percent):
                return value
        for fraction, counts in self.reach.items():
            if metric == reach_metric(fraction):
                return float(np.median(counts))
        raise KeyError(f"unknown metric {metric!r}")


@dataclass
class TaskResult:
    """Every method on one task of one comparison key.

    Attributes:
        task: the task name.
        best_known: the best fitness any run reached.
        low: the worst valid, successful fitness (the 0 of the reach fractions).
        thresholds: fraction -> fitness threshold of the evaluations-to-reach metric.
        methods: label -> result, in the key's method order.
        ranks: metric -> label -> rank (1 = best).
    """

    task: str
    best_known: float
    low: float
    thresholds: dict[float, float]
    methods: dict[str, MethodResult]
    ranks: dict[str, dict[str, float]] = field(default_factory=dict)


@dataclass
class KeyResult:
    """The analysis of every run sharing one comparison key.

    Attributes:
        key: the comparison key.
        methods: label -> method (optimizer and parameters), in display order.
        tasks: task name -> result, sorted by name.
        metrics: the ranked metrics, with whether higher is better.
        average_ranks: metric -> label -> rank averaged over the tasks the method ran.
        runs: the runs.
    """

    key: ComparisonKey
    methods: dict[str, Method]
    tasks: dict[str, TaskResult]
    metrics: dict[str, bool]
    average_ranks: dict[str, dict[str, float]]
    runs: list[Run]

    @property
    def seeds(self) -> list[int]:
        """Every seed used by a run of the key."""
        return sorted({run.record.spec.seed for run in self.runs})

    @property
    def versions(self) -> list[str]:
        """The morphbench versions (with git revisions) that produced the runs."""
        return sorted({f"{_shown(r.record.provenance.morphbench_version)} ({_shown(r.record.provenance.git_revision)})"
                       for r in self.runs})


def _shown(text: str) -> str:
    """A provenance text cut to :data:`PROVENANCE_CHARS` for captions."""
    return text if len(text) <= PROVENANCE_CHARS else text[:PROVENANCE_CHARS] + "..."


def best_so_far(evaluations: TaskEvaluations, budget: int) -> np.ndarray:
    """Best fitness after ``n = 1 .. budget`` evaluations of one run on one task.

    Returns:
        ``(budget,)`` float64; NaN before the first recorded evaluation, and the last value
        carried forward after the last one (a finished or stalled run evaluates nothing more).
    """
    values = np.full(budget, -np.inf)
    values[evaluations.index] = evaluations.fitness
    curve = np.maximum.accumulate(values)
    curve[np.isneginf(curve)] = np.nan
    return curve


def mean_band(curves: np.ndarray, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (rows) and its Student-t confidence band, per column.

    Columns where only one run has a value get a band of zero width.
    """
    present = np.isfinite(curves)
    count = present.sum(axis=0)
    total = np.where(present, curves, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
        squares = np.where(present, (curves - mean) ** 2, 0.0).sum(axis=0)
        std = np.sqrt(squares / np.maximum(count - 1, 1))
        scale = stats.t.ppf(0.5 + confidence / 2, np.maximum(count - 1, 1)) / np.sqrt(np.maximum(count, 1))
    half = np.where(count > 1, std * scale, 0.0)
    return mean, mean - half, mean + half


def evaluations_to_reach(curve: np.ndarray, threshold: float) -> float:
    """1-based number of evaluations after which ``curve`` first reaches ``threshold`` (``inf``: never)."""
    reached = np.flatnonzero(np.nan_to_num(curve, nan=-np.inf) >= threshold)
    return float(reached[0] + 1) if reached.size else math.inf


def mean_pairwise_hamming(designs: np.ndarray) -> float | None:
    """Mean Hamming distance (differing cells) over all unordered pairs of rows; ``None`` with fewer than two.

    Args:
        designs: ``(n, cells)`` material ids 0..4; repeated designs count as separate members.
    """
    n, cells = designs.shape
    if n < 2:
        return None
    counts = np.stack([(designs == m).sum(axis=0) for m in range(N_MATERIALS)])
    same_pairs = (counts.astype(np.float64) * (counts - 1) / 2).sum()
    return float(cells - same_pairs / (n * (n - 1) / 2))


def top_percent_mask(fitness: np.ndarray, percent: float) -> np.ndarray:
    """Members of the top ``percent`` % by fitness: the best ``ceil(percent N / 100)`` plus ties with the last."""
    if fitness.size == 0:
        return np.zeros(0, dtype=bool)
    keep = max(1, math.ceil(percent * fitness.size / 100 - 1e-9))
    cutoff = np.sort(fitness)[::-1][keep - 1]
    return fitness >= cutoff


def rank_methods(values: dict[str, float | None], higher_is_better: bool) -> dict[str, float]:
    """Ranks 1..n (ties share the mean rank); methods with ``None`` rank after all others, tied."""
    labels = list(values)
    keys = np.array([math.inf if values[m] is None else (-values[m] if higher_is_better else values[m])
                     for m in labels], dtype=np.float64)
    ranks = stats.rankdata(keys, method="average")
    return dict(zip(labels, (float(r) for r in ranks)))


def method_labels(methods: Sequence[Method]) -> dict[Method, str]:
    """Table labels: the optimizer name, with what tells its variants apart when it has several.

    A variant is told apart by its parameters when those differ, and by how many tasks it
    shared (``(6 tasks)``, ``(1 task)``) when that differs. Labels are unique even when a
    (hostile) optimizer name looks like another's derived label: a repeated label gets `` #2``,
    `` #3``, ... in method order.
    """
    variants: dict[str, list[Method]] = {}
    for method in dict.fromkeys(methods):
        variants.setdefault(method.optimizer, []).append(method)
    labels: dict[Method, str] = {}
    taken: set[str] = set()
    for method in dict.fromkeys(methods):
        siblings = variants[method.optimizer]
        label = method.optimizer
        if len({m.params for m in siblings}) > 1:
            label += f" {method.params}"
        if len({m.shared_tasks for m in siblings}) > 1:
            count = len(method.shared_tasks) or 1
            label += f" ({count} task{'s' if count > 1 else ''})"
        unique, number = label, 1
        while unique in taken:
            number += 1
            unique = f"{label} #{number}"
        taken.add(unique)
        labels[method] = unique
    return labels


def check_metric_options(fractions: Sequence[float], top_percents: Sequence[float]) -> None:
    """Raise ``ValueError`` naming a reach fraction outside [0, 1] or a top percent outside (0, 100]."""
    for fraction in fractions:
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"reach fractions must be in [0, 1], got {fraction}")
    for percent in top_percents:
        if not 0.0 < percent <= 100.0:
            raise ValueError(f"diversity top percents must be in (0, 100], got {percent}")


def analyse(
    dataset: Dataset,
    fractions: Sequence[float] = REACH_FRACTIONS,
    top_percents: Sequence[float] = DIVERSITY_TOP_PERCENTS,
    confidence: float = CONFIDENCE,
) -> list[KeyResult]:
    """Every metric for every comparison key of the dataset, one :class:`KeyResult` per key."""
    check_metric_options(fractions, top_percents)
    return [
        analyse_key(key, dataset.runs_of(key), fractions, top_percents, confidence) for key in dataset.keys()
    ]


def analyse_key(
    key: ComparisonKey,
    runs: Sequence[Run],
    fractions: Sequence[float] = REACH_FRACTIONS,
    top_percents: Sequence[float] = DIVERSITY_TOP_PERCENTS,
    confidence: float = CONFIDENCE,
) -> KeyResult:
    """Every metric for the runs of one comparison key (all must have that key)."""
    if any(run.key != key for run in runs):
        raise ValueError("analyse_key: runs of different comparison keys cannot be ranked together")
    ordered = sorted(
        runs, key=lambda r: (r.method.optimizer, r.method.params, r.method.shared_tasks, r.record.spec.seed, r.run_id)
    )
    labels = method_labels(list(dict.fromkeys(run.method for run in ordered)))
    metrics = {FINAL_BEST: True, MEDIAN_FITNESS: True}
    metrics.update({diversity_metric(p): True for p in top_percents})
    metrics.update({reach_metric(f): False for f in fractions})
    task_names = sorted({task for run in ordered for task in run.tasks})
    tasks = {
        task: _analyse_task(key, task, [r for r in ordered if task in r.tasks], labels, fractions, top_percents,
                            confidence, metrics)
        for task in task_names
    }
    average: dict[str, dict[str, float]] = {}
    for metric in metrics:
        average[metric] = {}
        for label in labels.values():
            ranks = [t.ranks[metric][label] for t in tasks.values() if label in t.ranks[metric]]
            if ranks:
                average[metric][label] = float(np.mean(ranks))
    return KeyResult(key, {label: method for method, label in labels.items()}, tasks, metrics, average, list(ordered))


def _analyse_task(
    key: ComparisonKey,
    task: str,
    runs: list[Run],
    labels: dict[Method, str],
    fractions: Sequence[float],
    top_percents: Sequence[float],
    confidence: float,
    metrics: dict[str, bool],
) -> TaskResult:
    budget = key.budget
    curves = {run.run_id: best_so_far(run.tasks[task], budget) for run in runs}
    best_known = max(float(np.nanmax(c)) for c in curves.values())
    good = [e.fitness[e.valid & ~e.failed] for e in (run.tasks[task] for run in runs)]
    good_values = np.concatenate(good)
    low = float(good_values.min()) if good_values.size else min(float(run.tasks[task].fitness.min()) for run in runs)
    low = min(low, best_known)
    thresholds = {f: low + f * (best_known - low) for f in fractions}

    by_method: dict[str, list[Run]] = {}
    for run in runs:
        by_method.setdefault(labels[run.method], []).append(run)
    results: dict[str, MethodResult] = {}
    for label, method_runs in by_method.items():
        stack = np.stack([curves[r.run_id] for r in method_runs])
        mean, lo_band, hi_band = mean_band(stack, confidence)
        evaluations = [r.tasks[task] for r in method_runs]
        results[label] = MethodResult(
            label=label,
            run_ids=[r.run_id for r in method_runs],
            seeds=[r.record.spec.seed for r in method_runs],
            curves=stack,
            curve_mean=mean,
            curve_low=lo_band,
            curve_high=hi_band,
            final_best=np.nanmax(stack, axis=1),
            fitness=np.concatenate([e.fitness for e in evaluations]),
            n_invalid=int(sum((~e.valid).sum() for e in evaluations)),
            n_failed=int(sum(e.failed.sum() for e in evaluations)),
            reach={f: np.array([evaluations_to_reach(row, t) for row in stack]) for f, t in thresholds.items()},
            best_designs=_best_designs(evaluations),
            seconds=float(sum(e.seconds.sum() for e in evaluations)),
        )
    _diversity(task, by_method, results, top_percents)
    ranks = {
        metric: rank_methods({label: result.value(metric) for label, result in results.items()}, higher)
        for metric, higher in metrics.items()
    }
    return TaskResult(task, best_known, low, thresholds, results, ranks)


def _diversity(task: str, by_method: dict[str, list[Run]], results: dict[str, MethodResult],
               top_percents: Sequence[float]) -> None:
    fitness, designs, owner = [], [], []
    for number, (label, method_runs) in enumerate(by_method.items()):
        for run in method_runs:
            evaluations = run.tasks[task]
            keep = evaluations.valid & ~evaluations.failed
            fitness.append(evaluations.fitness[keep])
            designs.append(evaluations.designs[keep])
            owner.append(np.full(int(keep.sum()), number))
    pooled_fitness = np.concatenate(fitness)
    pooled_designs = np.concatenate(designs)
    pooled_owner = np.concatenate(owner)
    for percent in top_percents:
        top = top_percent_mask(pooled_fitness, percent)
        for number, label in enumerate(by_method):
            members = pooled_designs[top & (pooled_owner == number)]
            results[label].n_in_top[percent] = int(members.shape[0])
            results[label].diversity[percent] = mean_pairwise_hamming(members)


def _best_designs(evaluations: list[TaskEvaluations]) -> list[tuple[np.ndarray, float]]:
    """The best distinct valid, successful designs, best first."""
    fitness = np.concatenate([e.fitness[e.valid & ~e.failed] for e in evaluations])
    designs = np.concatenate([e.designs[e.valid & ~e.failed] for e in evaluations])
    chosen: list[tuple[np.ndarray, float]] = []
    seen: set[bytes] = set()
    for position in np.argsort(-fitness, kind="stable"):
        code = designs[position].tobytes()
        if code not in seen:
            seen.add(code)
            chosen.append((designs[position].copy(), float(fitness[position])))
            if len(chosen) == BEST_DESIGNS_SHOWN:
                break
    return chosen
