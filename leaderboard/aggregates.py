"""Across-task aggregates of one comparison key: normalised scores, their IQM and mean with
stratified-bootstrap intervals, performance profiles, probability of improvement, runtime ECDFs.

Normalised score (Bayesmark's convention): on each task, a run's final best fitness mapped so
that random search scores 0 and the best known fitness scores 1::

    score = (final best - random) / (best known - random)

where ``best known`` is the best fitness any run of the key reached on the task and ``random``
is the mean final best fitness of the key's random-search runs on it (optimizer
:data:`RANDOM_SEARCH`; with several parameter settings, the default one, else the first). A task
without a random-search run takes the worst valid fitness of the key on that task as its 0, and
every table says so. A task whose best known fitness does not exceed its 0 is left out of the
aggregates (named in the notes).

Runtime ECDF (COCO's post-processing, Hansen et al. 2021, "COCO: a platform for comparing
continuous optimizers in a black-box setting", section on runtime distributions): targets are
the fractions :data:`ECDF_FRACTIONS` of the way from the task's worst valid fitness to its best
known one (the same scale as the evaluations-to-reach metric); for each run and target the
runtime is the number of evaluations after which the run's best reaches the target. The ECDF at
``n`` evaluations is the share of (run, target) pairs reached within ``n``, averaged over tasks
with equal weight, so that every task counts the same whatever its number of runs. Pairs never
reached never count: the curve's final height is the share of targets the method reached at all.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from morphbench.leaderboard.defaults import CONFIDENCE
from morphbench.leaderboard.inference import (
    Interval,
    bootstrap,
    improvement_interval,
    iqm_interval,
    performance_profile,
    pooled_mean,
    runs_rng,
    stable_rng,
)
from morphbench.leaderboard.metrics import KeyResult, TaskResult

RANDOM_SEARCH = "random"
"""Registry name of random search, the 0 of the normalised scores."""
ECDF_FRACTIONS: np.ndarray = np.round(np.linspace(0.05, 1.0, 20), 10)
"""Targets of the runtime ECDF, as fractions from the worst valid to the best known fitness."""
PROFILE_TAUS: np.ndarray = np.round(np.linspace(0.0, 1.0, 101), 10)
"""Normalised-score thresholds at which performance profiles are evaluated."""


@dataclass
class Normalisation:
    """How one task's scores were normalised.

    Attributes:
        zero: the fitness that scores 0.
        one: the fitness that scores 1 (the best known).
        zero_source: ``"random search"`` or ``"worst valid fitness"``.
    """

    zero: float
    one: float
    zero_source: str

    @property
    def usable(self) -> bool:
        """The scale has positive width (else the task is left out of the aggregates)."""
        return self.one > self.zero

    def score(self, fitness: np.ndarray) -> np.ndarray:
        """Normalised scores of final best fitness values."""
        return (np.asarray(fitness, dtype=np.float64) - self.zero) / (self.one - self.zero)


@dataclass
class KeyAggregates:
    """The across-task analysis of one comparison key.

    Attributes:
        normalisation: task -> its scale.
        scores: method -> task -> ``(runs,)`` normalised scores (usable tasks the method ran).
        tasks_used: the tasks entering the aggregates.
        complete: the methods that ran every task used (only they are aggregated).
        iqm, mean: method -> aggregate normalised score with its interval.
        profile_taus: thresholds of the profiles.
        profiles: method -> ``(profile, low, high)`` at :attr:`profile_taus`.
        improvement: (X, Y) -> P(X > Y) with its interval, for every ordered pair of complete methods.
        ecdf: method -> ``(budget,)`` share of (run, target) pairs reached after n = 1..budget
            evaluations, averaged over the tasks the method ran.
        runs_per_method: method -> the fewest runs it has on any used task.
        notes: what a reader must know (the 0 of each task, tasks left out).
    """

    normalisation: dict[str, Normalisation]
    scores: dict[str, dict[str, np.ndarray]]
    tasks_used: list[str]
    complete: list[str]
    iqm: dict[str, Interval] = field(default_factory=dict)
    mean: dict[str, Interval] = field(default_factory=dict)
    profile_taus: np.ndarray = field(default_factory=lambda: PROFILE_TAUS.copy())
    profiles: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=dict)
    improvement: dict[tuple[str, str], Interval] = field(default_factory=dict)
    ecdf: dict[str, np.ndarray] = field(default_factory=dict)
    runs_per_method: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def normalisation(result: KeyResult, task: TaskResult) -> Normalisation:
    """The scale of ``task``: random search's mean final best is 0 (else the worst valid fitness)."""
    randoms = [label for label, method in result.methods.items()
               if method.optimizer == RANDOM_SEARCH and label in task.methods]
    if randoms:
        default = [label for label in randoms if result.methods[label].params == "{}"]
        chosen = (default or randoms)[0]
        return Normalisation(float(np.mean(task.methods[chosen].final_best)), task.best_known, "random search")
    return Normalisation(task.low, task.best_known, "worst valid fitness")


def fraction_targets(low: float, best: float, fractions: np.ndarray) -> np.ndarray:
    """Fitness targets ``low + q (best - low)``, never above ``best`` (rounding could put q = 1 above it)."""
    return np.minimum(low + np.asarray(fractions) * (best - low), best)


def runtimes(curves: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """``(runs, targets)`` 1-based evaluations after which each run's best-so-far curve reaches each
    target (``inf``: never). Curves are non-decreasing (NaN before a run's first evaluation)."""
    filled = np.nan_to_num(np.asarray(curves, dtype=np.float64), nan=-np.inf)
    found = np.stack([np.searchsorted(row, targets, side="left") for row in filled]).astype(np.float64)
    found[found >= filled.shape[1]] = np.inf
    return found + 1


def runtime_ecdf(task_runtimes: list[np.ndarray], budget: int) -> np.ndarray:
    """``(budget,)`` share of (run, target) pairs with runtime <= n for n = 1..budget, averaged over tasks."""
    per_task = []
    for found in task_runtimes:
        finite = found[np.isfinite(found)].astype(np.int64)
        counts = np.bincount(finite, minlength=budget + 1)[1:budget + 1]
        per_task.append(np.cumsum(counts) / found.size)
    return np.mean(per_task, axis=0)


def key_aggregates(result: KeyResult, confidence: float = CONFIDENCE) -> KeyAggregates:
    """Normalised-score aggregates, profiles, probabilities of improvement and runtime ECDFs of a key."""
    scales = {name: normalisation(result, task) for name, task in result.tasks.items()}
    used = [name for name, scale in scales.items() if scale.usable]
    scores: dict[str, dict[str, np.ndarray]] = {label: {} for label in result.methods}
    for name in used:
        for label, method in result.tasks[name].methods.items():
            scores[label][name] = scales[name].score(method.final_best)
    complete = [label for label in result.methods if used and all(name in scores[label] for name in used)]
    aggregates = KeyAggregates(scales, scores, used, complete)
    run_ids = {label: sorted({run_id for name in used for run_id in result.tasks[name].methods[label].run_ids})
               for label in complete}
    tasks = ",".join(used)
    for label in complete:
        strata = [scores[label][name] for name in used]
        aggregates.runs_per_method[label] = min(len(s) for s in strata)
        aggregates.iqm[label] = iqm_interval(strata, runs_rng("normalised iqm", tasks, run_ids[label]), confidence)
        aggregates.mean[label] = bootstrap(pooled_mean, strata, runs_rng("normalised mean", tasks, run_ids[label]),
                                           confidence)
        aggregates.profiles[label] = performance_profile(strata, aggregates.profile_taus,
                                                         runs_rng("profile", tasks, run_ids[label]), confidence)
    for x in complete:
        for y in complete:
            if x != y:
                aggregates.improvement[(x, y)] = improvement_interval(
                    [scores[x][name] for name in used], [scores[y][name] for name in used],
                    stable_rng("improvement", tasks, tuple(run_ids[x]), tuple(run_ids[y])), confidence)
    for label in result.methods:
        found = []
        for task in result.tasks.values():
            if label in task.methods:
                targets = fraction_targets(task.low, task.best_known, ECDF_FRACTIONS)
                found.append(runtimes(task.methods[label].curves, targets))
        if found:
            aggregates.ecdf[label] = runtime_ecdf(found, result.key.budget)
    aggregates.notes = _notes(result, aggregates)
    return aggregates


def _notes(result: KeyResult, aggregates: KeyAggregates) -> list[str]:
    zeros = [f"{name}: 0 = {scale.zero_source} ({scale.zero:.4g}), 1 = best known ({scale.one:.4g})"
             for name, scale in aggregates.normalisation.items()]
    notes = ["Normalised score per run and task: (final best - zero) / (best known - zero); " + "; ".join(zeros) + "."]
    left_out = [name for name in aggregates.normalisation if name not in aggregates.tasks_used]
    if left_out:
        notes.append("Left out (best known fitness not above the zero): " + ", ".join(left_out) + ".")
    partial = [label for label in result.methods if label not in aggregates.complete]
    if partial:
        notes.append("Not aggregated (did not run every task used): " + ", ".join(partial) + ".")
    return notes


def ecdf_at(curve: np.ndarray, fraction: float) -> float:
    """The ECDF's value after ``fraction`` of the budget (at least one evaluation)."""
    n = max(1, math.ceil(fraction * len(curve) - 1e-9))
    return float(curve[n - 1])
