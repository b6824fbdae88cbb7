"""Recorded evaluations of a run store and the controllers that earned them.

A record of a robot task was scored by its run's protocol; the protocol's
``controller(design, evaluation)`` rebuilds the controller from what the evaluation kept: a
stored artifact (``ppo``'s ``policy.npz``) or its info (``sine`` and ``sine-es`` record their
gait). Replayed from ``reset(seed=info["reset_seed"])`` it earns the recorded fitness. Where the
record cannot give the controller (the artifact was not kept, the protocol keeps nothing), the
protocol is run again with the record's evaluation seed
(:func:`morphbench.evaluation.evaluation_seed` of the run seed, task and design), which by the
rules of the benchmark gives the same evaluation.

``bench show --store`` finds records here (by run and rank, or by task and design) and plays
them; ``bench verify`` re-evaluates them through the executors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphbench.core import Controller
from morphbench.design import DesignSpace
from morphbench.evaluation import Evaluation, evaluation_seed
from morphbench.registry import PROTOCOLS
from morphbench.store import EvaluationRecord, RunRecord, RunStore
from morphbench.tasks.spec import DirectTask, TaskSpec

UNREPLAYABLE = (KeyError, NotImplementedError, TypeError, ValueError)
"""What a protocol's ``controller`` raises when an evaluation does not hold its controller."""


class RecordNotFound(LookupError):
    """No run, or no record, matches what was asked; the message says what exists instead."""


@dataclass
class RecordedEvaluation:
    """One evaluation record with its run and its artifacts.

    Attributes:
        run: the run that recorded it.
        record: the evaluation record.
        artifacts: the record's artifacts by name (e.g. ``policy.npz``).
    """

    run: RunRecord
    record: EvaluationRecord
    artifacts: dict[str, bytes]

    @property
    def seed(self) -> int:
        """The record's evaluation seed, derived from (run seed, task, design)."""
        return evaluation_seed(self.run.spec.seed, self.record.task, self.record.design)

    @property
    def design(self) -> np.ndarray:
        """The record's design as an array of the run's shape."""
        return DesignSpace(self.run.spec.design_shape).decode(self.record.design)

    def evaluation(self) -> Evaluation:
        """The record as the :class:`Evaluation` its protocol returned."""
        return Evaluation(self.record.fitness, dict(self.record.info), dict(self.artifacts))

    def describe(self) -> str:
        """``run ID (label, protocol) TASK design DIGITS``."""
        spec = self.run.spec
        return f"run {self.run.run_id} ({spec.label()}, {spec.protocol}) {self.record.task} design {self.record.design}"


def find_run(store: RunStore, run_id: str) -> RunRecord:
    """The run whose id is ``run_id`` or starts with it (a unique prefix).

    Raises:
        RecordNotFound: no run, or several runs, match.
    """
    exact = store.run(run_id)
    if exact is not None:
        return exact
    runs = store.runs()
    matches = [run for run in runs if run.run_id.startswith(run_id)] if run_id else []
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise RecordNotFound(f"run id {run_id!r} is ambiguous in {store.path}: it starts {', '.join(r.run_id for r in matches)}")
    known = ", ".join(f"{r.run_id} ({r.spec.label()})" for r in runs[:5]) or "none"
    more = f" and {len(runs) - 5} more" if len(runs) > 5 else ""
    raise RecordNotFound(f"no run {run_id!r} in {store.path}; its runs: {known}{more}")


def ranked(store: RunStore, run: RunRecord, task: str | None = None) -> list[EvaluationRecord]:
    """The run's valid, successful records (of one task, or all), best fitness first, ties by task and index."""
    records = [r for r in store.evaluations(run.run_id, task) if r.valid and r.error is None]
    return sorted(records, key=lambda r: (-r.fitness, r.task, r.index))


def _with_artifacts(store: RunStore, run: RunRecord, record: EvaluationRecord) -> RecordedEvaluation:
    names = store.artifact_names(run.run_id, record.task, record.design)
    artifacts = {name: store.artifact(run.run_id, record.task, record.design, name) or b"" for name in names}
    return RecordedEvaluation(run, record, artifacts)


def by_rank(store: RunStore, run_id: str, rank: int, task: str | None = None) -> RecordedEvaluation:
    """The run's ``rank``-th best valid record (1 is the best), of ``task`` when given.

    Raises:
        RecordNotFound: unknown run, a task outside the run, or a rank out of range.
    """
    run = find_run(store, run_id)
    if task is not None and task not in run.spec.tasks:
        raise RecordNotFound(f"run {run.run_id} has no task {task!r}; its tasks: {', '.join(run.spec.tasks)}")
    records = ranked(store, run, task)
    if not 1 <= rank <= len(records):
        scope = f" of {task}" if task else ""
        raise RecordNotFound(
            f"--rank {rank} is out of range: run {run.run_id} has {len(records)} valid records{scope} (ranks 1 to {len(records)})"
        )
    return _with_artifacts(store, run, records[rank - 1])


def by_design(store: RunStore, task: str, digits: str, run_id: str | None = None) -> RecordedEvaluation:
    """The record of ``digits`` on ``task``, in run ``run_id`` or the one run that recorded it.

    Raises:
        RecordNotFound: no run recorded it, or several did and no run was given.
    """
    runs = [find_run(store, run_id)] if run_id else store.runs()
    found = []
    for run in runs:
        for record in store.evaluations(run.run_id, task):
            if record.design == digits:
                found.append((run, record))
    if not found:
        where = f"run {runs[0].run_id}" if run_id else str(store.path)
        raise RecordNotFound(f"{task} design {digits} is not recorded in {where}")
    if len(found) > 1:
        ids = ", ".join(run.run_id for run, _ in found)
        raise RecordNotFound(f"{task} design {digits} is recorded by {len(found)} runs ({ids}): give --run ID")
    return _with_artifacts(store, *found[0])


@dataclass
class Replay:
    """How a record will be replayed.

    Attributes:
        controller: the controller to play, or ``None`` when it cannot be rebuilt (the protocol
            keeps nothing and has no ``controller``) or the task has no environment.
        reset_seed: the seed of the episode's ``reset``.
        source: where the controller came from, for people.
        fitness: a fitness computed without a controller to play (a re-run whose protocol
            cannot give its controller, or a direct task), else ``None``.
    """

    controller: Controller | None
    reset_seed: int
    source: str
    fitness: float | None = None


def recorded_controller(recorded: RecordedEvaluation, task: TaskSpec) -> Replay:
    """The controller that earned ``recorded``: from its artifacts or info, else a re-run of its protocol.

    Raises:
        RegistryError: the run's protocol is not installed.
        ParameterError: the installed protocol refuses the run's parameters.
    """
    seed = recorded.seed
    if isinstance(task, DirectTask):
        fitness, _ = task.fitness(recorded.design, seed)
        return Replay(None, seed, "the task's fitness with the record's evaluation seed", float(fitness))
    protocol = PROTOCOLS.get(recorded.run.spec.protocol)(**recorded.run.spec.protocol_params)
    evaluation = recorded.evaluation()
    try:
        controller = protocol.controller(recorded.design, evaluation)
    except UNREPLAYABLE:
        pass
    else:
        kept = ", ".join(sorted(evaluation.artifacts))
        source = f"stored artifact {kept}" if kept else "the record's info"
        return Replay(controller, int(evaluation.info.get("reset_seed", seed)), source)
    fresh = protocol.evaluate(task, recorded.design, seed)
    source = f"a re-run of {protocol.name} with the record's evaluation seed {seed}"
    try:
        controller = protocol.controller(recorded.design, fresh)
    except UNREPLAYABLE:
        return Replay(None, seed, source + f" ({protocol.name} cannot give its controller)", float(fresh.fitness))
    return Replay(controller, int(fresh.info.get("reset_seed", seed)), source)

