"""The leaderboard's metrics per (comparison key, task, method), computed over seeds.

The paper's three metrics and two summaries of them:

maximal fitness
    per run, the best fitness among its first ``n`` evaluations for ``n = 1 .. budget``
    (:func:`best_so_far`); per method the mean over runs with a bootstrap band
    (:func:`morphbench.leaderboard.inference.bootstrap_mean_curve`, level :data:`CONFIDENCE`),
    which never leaves the range the runs attained; the final best fitness of each run, its
    mean and interquartile mean over runs with bootstrap intervals.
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
    the top ``k`` % by fitness of a pool of valid evaluations are kept (``ceil(k N / 100)`` of
    ``N``, every evaluation tied with the last kept one included); diversity is the mean pairwise
    Hamming distance (in cells) among the kept designs, ``None`` ("n/a") with fewer than two. By
    default (:data:`POOL_RUNS`) each run is its own pool and a method's value is the mean over its
    runs (the seed is the unit). With :data:`POOL_SEEDS` the valid evaluations of every run of
    every method on the task are pooled, as the previous leaderboard did: each method's value is
    then the diversity of its designs in that one pool.
cost
    evaluations, simulator steps (the evaluations' ``info["env_steps"]``; invalid or failed
    evaluations without the count add 0; ``None`` when a valid evaluation lacks it) and the
    evaluations' CPU seconds.
quality-diversity
    per run an archive on two simulation-free descriptors
    (:mod:`morphbench.leaderboard.quality_diversity`), its QD-score and coverage.

Ranks: within a task methods are ranked per metric (1 = best, ties share the mean rank, a
method without a value ranks after every method with one); average ranks are taken over the
tasks a method ran.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import stats

from morphbench.core import MATERIALS
from morphbench.leaderboard.defaults import (
    CONFIDENCE,
    DIVERSITY_POOLINGS,
    DIVERSITY_TOP_PERCENTS,
    POOL_RUNS,
    POOL_SEEDS,
    REACH_FRACTIONS,
)
from morphbench.leaderboard.inference import (
    Interval,
    bootstrap_mean_curve,
    iqm_interval,
    mean_interval,
    runs_rng,
)
from morphbench.leaderboard.loading import (
    ComparisonKey,
    Dataset,
    Method,
    Run,
    TaskEvaluations,
    parameters_text,
)
from morphbench.leaderboard.quality_diversity import Archive, archive_of, pooled_archive
from morphbench.store import canonical_json

BEST_DESIGNS_SHOWN = 4
"""Distinct best designs kept per method and task for the renders."""
N_MATERIALS = len(MATERIALS)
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
        curve_mean, curve_low, curve_high: ``(budget,)`` mean over runs and its bootstrap band
            (the band equals the mean with a single run).
        final_best: ``(runs,)`` each run's best fitness.
        final_mean, final_iqm: mean and interquartile mean of ``final_best`` with bootstrap intervals.
        fitness: every evaluation's fitness, all runs pooled.
        n_invalid: evaluations of invalid designs.
        n_failed: evaluations that recorded an error.
        reach: fraction -> ``(runs,)`` evaluations needed to reach the threshold (``inf``: never).
        diversity: top percent -> the method's diversity (mean over runs, or of the pooled top),
            ``None`` when n/a.
        diversity_runs: top percent -> ``(runs,)`` each run's diversity (NaN: n/a); empty when
            seeds are pooled.
        pool_sizes: top percent -> ``(runs,)`` designs in each run's top (one entry, the method's
            designs in the pooled top, when seeds are pooled).
        n_in_top: top percent -> number of the method's evaluations in its tops, over runs.
        best_designs: up to :data:`BEST_DESIGNS_SHOWN` distinct ``(design digits, fitness, run id)``,
            best first.
        seconds: total evaluation wall time (s).
        n_evaluations: evaluations charged, over runs.
        env_steps: simulator steps of the evaluations, ``None`` when a valid evaluation lacks the count.
        archives: each run's quality-diversity archive.
        qd_score, coverage: mean over runs with bootstrap intervals (the offset is the task's).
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
    final_mean: Interval
    final_iqm: Interval
    reach: dict[float, np.ndarray] = field(default_factory=dict)
    diversity: dict[float, float | None] = field(default_factory=dict)
    diversity_runs: dict[float, np.ndarray] = field(default_factory=dict)
    pool_sizes: dict[float, np.ndarray] = field(default_factory=dict)
    n_in_top: dict[float, int] = field(default_factory=dict)
    best_designs: list[tuple[np.ndarray, float, str]] = field(default_factory=list)
    seconds: float = 0.0
    n_evaluations: int = 0
    env_steps: int | None = None
    archives: list[Archive] = field(default_factory=list)
    qd_score: Interval | None = None
    coverage: Interval | None = None

    @property
    def n_runs(self) -> int:
        """Runs of the method on the task."""
        return len(self.run_ids)

    def pooled_archive(self) -> Archive:
        """The archive of every run of the method pooled (each cell's best): the heat map."""
        return pooled_archive(self.archives)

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
        task: the column label: the task name, with its version when the key holds several.
        best_known: the best fitness any run reached.
        low: the worst valid, successful fitness (the 0 of the reach fractions, the QD-score offset).
        thresholds: fraction -> fitness threshold of the evaluations-to-reach metric.
        methods: label -> result, in the key's method order.
        ranks: metric -> label -> rank (1 = best).
        name: the task's registry name.
        version: the task version its runs recorded.
        pooling: how the diversity pools were formed (:data:`DIVERSITY_POOLINGS`).
    """

    task: str
    best_known: float
    low: float
    thresholds: dict[float, float]
    methods: dict[str, MethodResult]
    ranks: dict[str, dict[str, float]] = field(default_factory=dict)
    name: str = ""
    version: str = ""
    pooling: str = POOL_RUNS

    @property
    def qd_offset(self) -> float:
        """The fixed QD-score offset of the task: its worst valid, successful fitness."""
        return self.low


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


LABELLED_PARAMETERS = ("selection",)
"""Parameters named in a method's label whenever its runs record them, even when all its variants
share the value: they change what the method is. MorphVAE's ``selection`` (the paper's raw-fitness
softmax, or a scale-free rule: docs/fidelity.md) is one."""


def method_labels(methods: Sequence[Method]) -> dict[Method, str]:
    """Table labels: the optimizer name, with what tells its variants apart when it has several.

    A variant is told apart by the parameters whose values differ between the optimizer's
    variants, and by how many
    tasks it shared (``(6 tasks)``, ``(1 task)``) when that differs. A parameter of
    :data:`LABELLED_PARAMETERS` is always named (``morphvae-h (selection rank)``). A method from
    elsewhere than the stores given carries its source (``ga [reference 0.2.0]``). Labels are
    unique even when a (hostile) optimizer name looks like another's derived label: a repeated
    label gets `` #2``, `` #3``, ... in method order.
    """
    variants: dict[str, list[Method]] = {}
    for method in dict.fromkeys(methods):
        variants.setdefault(method.optimizer, []).append(method)
    labels: dict[Method, str] = {}
    taken: set[str] = set()
    for method in dict.fromkeys(methods):
        siblings = variants[method.optimizer]
        label = method.optimizer
        shown = _distinguishing_parameters(method.params, [m.params for m in siblings])
        if shown:
            label += f" ({shown})"
        if len({m.shared_tasks for m in siblings}) > 1:
            count = len(method.shared_tasks) or 1
            label += f" ({count} task{'s' if count > 1 else ''})"
        if method.source:
            label += f" [{method.source}]"
        unique, number = label, 1
        while unique in taken:
            number += 1
            unique = f"{label} #{number}"
        taken.add(unique)
        labels[method] = unique
    return labels


def _distinguishing_parameters(params: str, siblings: Sequence[str]) -> str:
    """Caption text of the parameters of ``params`` that tell it from ``siblings`` (itself included).

    Those whose values differ between the siblings (a parameter one of them lacks differs), and
    those of :data:`LABELLED_PARAMETERS`; ``defaults`` for a variant that sets none of them.
    All are canonical JSON objects (:class:`~morphbench.leaderboard.loading.Method`).
    """
    recorded = json.loads(params)
    others = [json.loads(other) for other in dict.fromkeys(siblings)]
    names = set(LABELLED_PARAMETERS) | {
        name for other in others for name in other
        if len({canonical_json({name: o[name]}) if name in o else "" for o in others}) > 1
    }
    shown = {name: recorded[name] for name in sorted(names) if name in recorded}
    if not shown and len(others) > 1:
        return "defaults"
    return parameters_text(canonical_json(shown))


def check_metric_options(fractions: Sequence[float], top_percents: Sequence[float],
                         diversity_pooling: str = POOL_RUNS) -> None:
    """Raise ``ValueError`` naming a reach fraction outside [0, 1], a top percent outside (0, 100] or
    an unknown diversity pooling."""
    if diversity_pooling not in DIVERSITY_POOLINGS:
        raise ValueError(f"diversity pooling must be one of {', '.join(DIVERSITY_POOLINGS)}, got {diversity_pooling!r}")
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
    diversity_pooling: str = POOL_RUNS,
) -> list[KeyResult]:
    """Every metric for every comparison key of the dataset, one :class:`KeyResult` per key."""
    check_metric_options(fractions, top_percents, diversity_pooling)
    return [
        analyse_key(key, dataset.runs_of(key), fractions, top_percents, confidence, diversity_pooling)
        for key in dataset.keys()
    ]


def task_columns(runs: Sequence[Run]) -> tuple[list[Run], dict[str, tuple[str, str]]]:
    """The runs with their tasks keyed by column label, and label -> (task name, version).

    A task recorded with one version in these runs is one column named after the task; a task
    recorded with several versions (a known one and ``unknown`` count as different) is one
    column per version, labelled ``Walker-v0 (version 2)``, so that runs of different versions
    are never ranked together. The returned runs are views of the given ones (same records).
    """
    versions: dict[str, set[str]] = {}
    for run in runs:
        for task in run.tasks:
            versions.setdefault(task, set()).add(run.task_version(task))
    columns: dict[str, tuple[str, str]] = {}
    views = []
    for run in runs:
        renamed = {}
        for task, evaluations in run.tasks.items():
            version = run.task_version(task)
            label = task if len(versions[task]) == 1 else f"{task} (version {version})"
            columns[label] = (task, version)
            renamed[label] = evaluations
        views.append(replace(run, tasks=renamed))
    return views, columns


def analyse_key(
    key: ComparisonKey,
    runs: Sequence[Run],
    fractions: Sequence[float] = REACH_FRACTIONS,
    top_percents: Sequence[float] = DIVERSITY_TOP_PERCENTS,
    confidence: float = CONFIDENCE,
    diversity_pooling: str = POOL_RUNS,
) -> KeyResult:
    """Every metric for the runs of one comparison key (all must have that key)."""
    if any(run.key != key for run in runs):
        raise ValueError("analyse_key: runs of different comparison keys cannot be ranked together")
    views, columns = task_columns(runs)
    ordered = sorted(  # the stores' own methods ("" source) first, then those from elsewhere
        views, key=lambda r: (r.method.source, r.method.optimizer, r.method.params, r.method.shared_tasks,
                              r.record.spec.seed, r.run_id)
    )
    labels = method_labels(list(dict.fromkeys(run.method for run in ordered)))
    metrics = {FINAL_BEST: True, MEDIAN_FITNESS: True}
    metrics.update({diversity_metric(p): True for p in top_percents})
    metrics.update({reach_metric(f): False for f in fractions})
    task_names = sorted({task for run in ordered for task in run.tasks})
    tasks = {
        task: _analyse_task(key, task, [r for r in ordered if task in r.tasks], labels, fractions, top_percents,
                            confidence, metrics, diversity_pooling)
        for task in task_names
    }
    for label, task_result in tasks.items():
        task_result.name, task_result.version = columns[label]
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
    diversity_pooling: str = POOL_RUNS,
) -> TaskResult:
    budget = key.budget
    curves = {run.run_id: best_so_far(run.tasks[task], budget) for run in runs}
    best_known = max(float(np.nanmax(c)) for c in curves.values())
    good = [e.fitness[e.valid & ~e.failed] for e in (run.tasks[task] for run in runs)]
    good_values = np.concatenate(good)
    low = float(good_values.min()) if good_values.size else min(float(run.tasks[task].fitness.min()) for run in runs)
    low = min(low, best_known)
    thresholds = {f: min(low + f * (best_known - low), best_known) for f in fractions}

    by_method: dict[str, list[Run]] = {}
    for run in runs:
        by_method.setdefault(labels[run.method], []).append(run)
    results: dict[str, MethodResult] = {}
    for label, method_runs in by_method.items():
        run_ids = [r.run_id for r in method_runs]
        stack = np.stack([curves[r.run_id] for r in method_runs])
        mean, lo_band, hi_band = bootstrap_mean_curve(stack, runs_rng("curve", task, run_ids), confidence)
        evaluations = [r.tasks[task] for r in method_runs]
        final_best = np.nanmax(stack, axis=1)
        archives = [archive_of(e.designs[e.valid & ~e.failed], e.fitness[e.valid & ~e.failed]) for e in evaluations]
        results[label] = MethodResult(
            label=label,
            run_ids=run_ids,
            seeds=[r.record.spec.seed for r in method_runs],
            curves=stack,
            curve_mean=mean,
            curve_low=lo_band,
            curve_high=hi_band,
            final_best=final_best,
            final_mean=mean_interval(final_best, runs_rng("final mean", task, run_ids), confidence),
            final_iqm=iqm_interval([final_best], runs_rng("final iqm", task, run_ids), confidence),
            fitness=np.concatenate([e.fitness for e in evaluations]),
            n_invalid=int(sum((~e.valid).sum() for e in evaluations)),
            n_failed=int(sum(e.failed.sum() for e in evaluations)),
            reach={f: np.array([evaluations_to_reach(row, t) for row in stack]) for f, t in thresholds.items()},
            best_designs=_best_designs(method_runs, task),
            seconds=float(sum(e.seconds.sum() for e in evaluations)),
            n_evaluations=int(sum(len(e) for e in evaluations)),
            env_steps=_env_steps(evaluations),
            archives=archives,
            qd_score=mean_interval(np.array([a.qd_score(low) for a in archives]), runs_rng("qd", task, run_ids),
                                   confidence),
            coverage=mean_interval(np.array([a.coverage() for a in archives]), runs_rng("coverage", task, run_ids),
                                   confidence),
        )
    if diversity_pooling == POOL_SEEDS:
        _pooled_diversity(task, by_method, results, top_percents)
    else:
        _run_diversity(task, by_method, results, top_percents)
    ranks = {
        metric: rank_methods({label: result.value(metric) for label, result in results.items()}, higher)
        for metric, higher in metrics.items()
    }
    return TaskResult(task, best_known, low, thresholds, results, ranks, pooling=diversity_pooling)


def _env_steps(evaluations: list[TaskEvaluations]) -> int | None:
    """Simulator steps of the evaluations; ``None`` when a valid, successful one does not record them."""
    total = 0
    for e in evaluations:
        known = e.env_steps >= 0
        if not known[e.valid & ~e.failed].all():
            return None
        total += int(e.env_steps[known].sum())
    return total


def _run_diversity(task: str, by_method: dict[str, list[Run]], results: dict[str, MethodResult],
                   top_percents: Sequence[float]) -> None:
    """Each run its own pool: a method's diversity is the mean over its runs (n/a runs left out)."""
    for label, method_runs in by_method.items():
        result = results[label]
        for percent in top_percents:
            values, sizes = [], []
            for run in method_runs:
                evaluations = run.tasks[task]
                keep = evaluations.valid & ~evaluations.failed
                members = evaluations.designs[keep][top_percent_mask(evaluations.fitness[keep], percent)]
                sizes.append(members.shape[0])
                value = mean_pairwise_hamming(members)
                values.append(math.nan if value is None else value)
            runs_values = np.array(values)
            result.diversity_runs[percent] = runs_values
            result.pool_sizes[percent] = np.array(sizes, dtype=np.int64)
            result.n_in_top[percent] = int(sum(sizes))
            known = runs_values[np.isfinite(runs_values)]
            result.diversity[percent] = float(known.mean()) if known.size else None


def _pooled_diversity(task: str, by_method: dict[str, list[Run]], results: dict[str, MethodResult],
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
            results[label].pool_sizes[percent] = np.array([int(top.sum())], dtype=np.int64)
            results[label].diversity[percent] = mean_pairwise_hamming(members)


def _best_designs(runs: list[Run], task: str) -> list[tuple[np.ndarray, float, str]]:
    """The best distinct valid, successful designs with the run that found them, best first."""
    evaluations = [run.tasks[task] for run in runs]
    fitness = np.concatenate([e.fitness[e.valid & ~e.failed] for e in evaluations])
    designs = np.concatenate([e.designs[e.valid & ~e.failed] for e in evaluations])
    owners = np.concatenate([np.full(int((e.valid & ~e.failed).sum()), i) for i, e in enumerate(evaluations)])
    chosen: list[tuple[np.ndarray, float, str]] = []
    seen: set[bytes] = set()
    for position in np.argsort(-fitness, kind="stable"):
        code = designs[position].tobytes()
        if code not in seen:
            seen.add(code)
            chosen.append((designs[position].copy(), float(fitness[position]), runs[int(owners[position])].run_id))
            if len(chosen) == BEST_DESIGNS_SHOWN:
                break
    return chosen
