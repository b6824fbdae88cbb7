"""The harness: plans runs and spends each run's budget through its optimizer's ask/tell loop.

A *run* is one (optimizer, task set, seed, protocol, budget, design shape) with resolved
parameters (:class:`morphbench.store.RunSpec`). A single-task optimizer gets one run per task; a
multitask optimizer one run over every task. For each generation the harness

1. asks the optimizer for candidates and checks them: a candidate that is not a
   :class:`Candidate`, names a task outside the run, or whose design cannot be read as a design
   of the run's shape fails the run (with the reason stored);
2. answers a design already recorded for its task from the records, free of charge
   (``info["cached"] = True``);
3. charges every new (task, design) in ask order, its per-task index fixed at charge time; a
   candidate beyond the task's budget is told back with ``info["rejected"]`` and not charged;
4. records invalid designs at once with the task's penalty fitness and ``valid=False``, and
   sends the valid ones to the executor, committing each result to the store as it arrives;
5. tells the optimizer every result, in ask order.

A run ends when every task's budget is spent, or when :data:`STALL_LIMIT` consecutive
generations charge nothing new (status ``stalled``).

Concurrent runs: :func:`execute` keeps several runs open on one executor (the executor is a
stream of jobs, :mod:`morphbench.executors`). The moment the last evaluation of a run's
generation arrives, that run is told and asked again and its new jobs queue behind the others,
so a free worker takes the next job of whichever run has work and never waits for one run's
tail. Runs are opened in spec order (claimed, or skipped, when they are reached); a new one
opens when fewer evaluations are out than the executor has workers, so at most one run per
worker is ever open, about ``workers / generation size + 1`` in practice (``concurrent_runs``
fixes the number instead; 1 runs them one after another). A run's records depend only on its
own ask/tell sequence, never on the runs beside it, so they are exactly those it gets alone.
The optimizers' ask and tell run in the calling thread, one at a time, or in optimizer
processes (``optimizer_processes``, :mod:`morphbench.hosts`), where several runs' optimizer work
proceeds at once; a run with a call out on its process is not told or asked again until the
reply arrives, and its records are the same as in the calling thread.

Resume: re-running a spec that is not finished rebuilds its optimizer and replays the loop.
Recorded designs are answered from the store exactly as they were answered the first time (a
record charged in generation *g* counts as new in generation *g*), so the optimizer reaches the
same state and the run continues with the records an uninterrupted run would have. A replay
whose optimizer asks differently from what was recorded fails the run as non-deterministic.
"""

from __future__ import annotations

import contextlib
import functools
import os
import platform
import socket
import subprocess
import threading
import time
import traceback
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol as TypingProtocol

import numpy as np

import morphbench
from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import DEFAULT_SHAPE, DesignSpace, InvalidDesignError
from morphbench.evaluation import evaluation_seed
from morphbench.executors import EvaluationJob, Executor, ExecutorError, JobOutcome
from morphbench.hosts import (
    CallFailure,
    LocalOptimizer,
    OptimizerProcesses,
    OptimizerReply,
    OptimizerRequest,
    ProcessOptimizer,
)
from morphbench.params import ParameterError, resolve_params
from morphbench.protocols.base import Protocol
from morphbench.registry import OPTIMIZERS, PROTOCOLS, TASKS, RegistryError
from morphbench.states import TextEnum
from morphbench.store import (
    LEASE_STALE_S,
    EvaluationRecord,
    Provenance,
    RunRecord,
    RunSpec,
    RunStatus,
    RunStore,
)
from morphbench.tasks.spec import TaskSpec

STALL_LIMIT = 20
"""Consecutive generations without a new (task, design) after which a run stops as stalled."""
DEFAULT_PROTOCOL = "sine-es"
"""The protocol of robot tasks when a run names none: the one the protocol-fidelity study's
evidence chooses (:func:`morphbench.leaderboard.protocol_fidelity.evidence_default` on the shipped
study; tests/leaderboard/test_protocol_agreement.py checks that they agree). docs/protocols.md
gives the rule and the study."""
NO_PROTOCOL = "none"
"""Recorded as the protocol of runs none of whose tasks uses one (synthetic tasks)."""
BUDGET_PARAMETER = "budget"
"""An optimizer declaring a parameter of this name gets the run's budget in it; no user may set it."""
HEARTBEAT_S = 10.0
"""Seconds between refreshes of a running run's lease in the store."""
PROCESS_POLL_S = 0.01
"""How often the scheduler looks for optimizer processes' replies while evaluations are out."""


class PlanError(ValueError):
    """A requested run cannot be planned: unknown name, bad parameter, incompatible task."""


class Skipped(TextEnum):
    """The status of a run's summary when this invocation did not run it; never stored.

    A summary otherwise carries the run's :class:`~morphbench.store.RunStatus`: how it ended (or
    had ended before). A run leased by another live process, recorded with versions other than
    the installed ones, or not opened before the command's drain time (``drain_after``) is
    :attr:`SKIPPED`, its summary's reason says why, and the run keeps its stored status.
    """

    SKIPPED = "skipped"


@dataclass
class RunSummary:
    """How one run ended (or why it was skipped).

    Attributes:
        spec: the run.
        run_id: its id in the store.
        status: the final :class:`~morphbench.store.RunStatus` (finished, stalled, failed), or
            :attr:`Skipped.SKIPPED` (leased by another process, or recorded with other versions).
        reason: why a run stalled, failed or was skipped.
        evaluations: charged evaluations per task.
        best: best valid fitness per task (``None`` without a valid evaluation).
        invalid: charged designs that were invalid.
        failed: evaluations that failed (error recorded).
        rejected: candidates refused (beyond the budget or unreadable), not charged.
        generations: ask/tell rounds done.
        seconds: wall time of this invocation.
        resumed: True when records existed before this invocation.
        already_ended: True when the run had ended before this invocation (nothing was run).
        cpu_seconds: CPU time of the evaluations run in this invocation.
    """

    spec: RunSpec
    run_id: str
    status: RunStatus | Skipped
    reason: str | None = None
    evaluations: dict[str, int] = field(default_factory=dict)
    best: dict[str, float | None] = field(default_factory=dict)
    invalid: int = 0
    failed: int = 0
    rejected: int = 0
    generations: int = 0
    seconds: float = 0.0
    resumed: bool = False
    already_ended: bool = False
    cpu_seconds: float = 0.0


class Reporter(TypingProtocol):
    """Receives progress: the CLI shows it live; tests ignore it."""

    def run_started(self, spec: RunSpec, run_id: str, total: int, done: int) -> None:
        """A run begins (or resumes) with ``done`` of ``total`` evaluations recorded."""

    def progress(self, run_id: str, done: int, best: float | None) -> None:
        """``done`` evaluations are recorded; ``best`` is the best valid fitness so far."""

    def run_ended(self, summary: RunSummary) -> None:
        """A run ended or was skipped."""


class SilentReporter:
    """A reporter that shows nothing."""

    def run_started(self, spec: RunSpec, run_id: str, total: int, done: int) -> None:
        """Ignore."""

    def progress(self, run_id: str, done: int, best: float | None) -> None:
        """Ignore."""

    def run_ended(self, summary: RunSummary) -> None:
        """Ignore."""


# planning ---------------------------------------------------------------------------------------


def _scoped_params(optimizer: str, given: Mapping[str, Any], all_optimizers: Sequence[str]) -> dict[str, Any]:
    """The ``--param`` values meant for ``optimizer``: unscoped ones and ``optimizer.key`` ones."""
    params: dict[str, Any] = {}
    for key, value in given.items():
        scope, dot, name = key.rpartition(".")
        if not dot:
            params[key] = value
        elif scope == optimizer:
            params[name] = value
        elif scope not in all_optimizers:
            raise PlanError(f"--param {key}: {scope!r} is not one of the requested optimizers ({', '.join(all_optimizers)})")
    return params


def resolve_tasks(names: Sequence[str]) -> list[str]:
    """Task names with ``all`` expanded to every registered task that uses a protocol (the robot tasks)."""
    if list(names) == ["all"]:
        robot = []
        for name in TASKS.names():
            entry = TASKS.entry(name)
            if entry.error is None and getattr(entry.value, "uses_protocol", False):
                robot.append(name)
        if not robot:
            raise PlanError("--task all: no robot task is registered")
        return robot
    for name in names:
        try:
            TASKS.get(name)
        except RegistryError as error:
            raise PlanError(str(error)) from error
    return list(dict.fromkeys(names))


def plan_runs(
    optimizers: Sequence[str],
    tasks: Sequence[str],
    seeds: Sequence[int] = (0,),
    budget: int = 1000,
    protocol: str | None = None,
    protocol_params: Mapping[str, Any] | None = None,
    optimizer_params: Mapping[str, Any] | None = None,
    shape: Sequence[int] = DEFAULT_SHAPE,
) -> list[RunSpec]:
    """Every run of optimizers x tasks x seeds, with names checked and parameters resolved.

    Args:
        optimizers: optimizer registry names.
        tasks: task registry names, or ``["all"]``.
        seeds: run seeds.
        budget: distinct evaluations per task.
        protocol: protocol registry name; ``None`` means :data:`DEFAULT_PROTOCOL` (only used
            when a task of the run uses a protocol).
        protocol_params: the protocol's parameters.
        optimizer_params: optimizer parameters; a key ``name.key`` applies to optimizer
            ``name`` only, a plain key to every optimizer.
        shape: the design shape.

    Raises:
        PlanError: an unknown or broken name, or a bad parameter; nothing has been run.
    """
    if budget < 1:
        raise PlanError(f"--budget must be at least 1, got {budget}")
    if not optimizers:
        raise PlanError("no optimizer given")
    try:
        space = DesignSpace(shape)
    except ValueError as error:
        raise PlanError(f"--shape: {error}") from error
    task_names = resolve_tasks(tasks)
    for name in task_names:
        problem = _task_shape_problem(TASKS.get(name), space)
        if problem:
            raise PlanError(problem)
    protocol_name = protocol or DEFAULT_PROTOCOL
    needs_protocol = {name: TASKS.get(name).uses_protocol for name in task_names}
    resolved_protocol: dict[str, Any] = {}
    if any(needs_protocol.values()):
        try:
            protocol_class = PROTOCOLS.get(protocol_name)
            resolved_protocol = _identity_params(protocol_class(**dict(protocol_params or {})))
        except (RegistryError, ParameterError) as error:
            raise PlanError(str(error)) from error
    specs: list[RunSpec] = []
    for optimizer_name in optimizers:
        try:
            optimizer_class = OPTIMIZERS.get(optimizer_name)
        except RegistryError as error:
            raise PlanError(str(error)) from error
        if not (isinstance(optimizer_class, type) and issubclass(optimizer_class, Optimizer)):
            raise PlanError(f"optimizer {optimizer_name!r} is a {type(optimizer_class).__name__}, not an Optimizer subclass")
        given = _scoped_params(optimizer_name, optimizer_params or {}, optimizers)
        declared = optimizer_class.declared_parameters()
        if BUDGET_PARAMETER in given:
            raise PlanError(
                f"--param {BUDGET_PARAMETER}: the harness fills an optimizer's {BUDGET_PARAMETER!r} parameter "
                "with the run's budget; use --budget instead"
            )
        if BUDGET_PARAMETER in declared:
            given[BUDGET_PARAMETER] = budget
        try:
            params = resolve_params(optimizer_name, declared, given)
            optimizer_class.check_parameters(params)
        except ParameterError as error:
            raise PlanError(str(error)) from error
        groups = [task_names] if optimizer_class.multitask else [[name] for name in task_names]
        for group in groups:
            uses = any(needs_protocol[name] for name in group)
            for seed in seeds:
                specs.append(
                    RunSpec(
                        optimizer=optimizer_name,
                        tasks=tuple(sorted(group)),
                        seed=int(seed),
                        protocol=protocol_name if uses else NO_PROTOCOL,
                        protocol_params=dict(resolved_protocol) if uses else {},
                        optimizer_params=params,
                        budget=int(budget),
                        design_shape=space.shape,
                    )
                )
    return specs


def _identity_params(protocol: Protocol) -> dict[str, Any]:
    """The protocol parameters recorded in a run's spec (and so in its id).

    The result-free parameters every protocol shares (:attr:`Protocol.result_free` of the base
    class: the time limit and ``keep_actions``) are left out at their defaults: they decide only
    whether a slow evaluation is stopped and what an evaluation keeps, never a result, so leaving
    them out keeps the ids of runs recorded before they existed. A protocol's own result-free
    parameters (ppo's ``keep_policy``) stay recorded, as they always were, so the ids of its
    earlier runs hold. A value given explicitly is recorded like any parameter.
    """
    params = dict(protocol.params)
    declared = type(protocol).parameters
    for name in Protocol.result_free:
        if name in params and params[name] == declared[name].default:
            del params[name]
    return params


def job_protocol_params(spec: RunSpec) -> dict[str, Any]:
    """The protocol parameters of ``spec``'s evaluations: the run's, with the optimizer's
    :attr:`~morphbench.api.Optimizer.protocol_options` set where the protocol declares them.

    The options decide what an evaluation keeps (e.g. ``keep_actions``), never its fitness, so
    the run's recorded protocol parameters stay those its comparison is made on.
    """
    params = dict(spec.protocol_params)
    if spec.protocol == NO_PROTOCOL:
        return params
    declared = PROTOCOLS.get(spec.protocol).parameters
    options = getattr(OPTIMIZERS.get(spec.optimizer), "protocol_options", {})
    params.update({name: value for name, value in options.items() if name in declared})
    return resolve_params(spec.protocol, declared, params)


def _task_shape_problem(task: TaskSpec, space: DesignSpace) -> str | None:
    check = getattr(task, "check_space", None)
    return check(space) if check is not None else None


# provenance -------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=1)
def git_revision() -> str:
    """The git commit of the morphbench source tree (``+dirty`` with local changes), or ``unknown``."""
    source = Path(morphbench.__file__).resolve().parent
    try:
        revision = subprocess.run(
            ["git", "-C", str(source), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(source), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=10, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return revision + ("+dirty" if dirty else "")


@functools.lru_cache(maxsize=1)
def floating_point_kernels() -> dict[str, list[str]]:
    """What chooses the compiled kernels of this machine's floating-point arithmetic.

    Returns ``{"simd": [...], "blas": [...]}``: the SIMD extensions numpy's loops dispatch to
    (its baseline and those found at run time, e.g. ``["X86_V2", "X86_V3"]``) and the core of
    each BLAS numpy and torch loaded (e.g. ``["openblas Haswell"]``). The simulator's matrix
    products and ``einsum`` run these kernels, whose vector widths and fused multiply-adds
    change the last bits of a result, so two CPUs that differ here may record fitnesses that
    differ in their last digits. A run records them so that ``bench verify`` can name another
    CPU as the cause of such a record (docs/verify.md).
    """
    from threadpoolctl import threadpool_info

    extensions = np.show_config(mode="dicts")["SIMD Extensions"]
    blas = sorted({f"{info['internal_api']} {info.get('architecture') or 'unknown'}"
                   for info in threadpool_info() if info.get("user_api") == "blas"})
    return {"simd": [*extensions["baseline"], *extensions["found"]], "blas": blas}


@functools.lru_cache(maxsize=1)
def machine() -> dict[str, Any]:
    """The machine a run started on: host, platform, Python, cores, the kernels of its
    floating-point arithmetic (:func:`floating_point_kernels`) and key package versions."""
    from importlib.metadata import PackageNotFoundError, version

    packages = {}
    for name in ("numpy", "scipy", "pymunk", "gymnasium", "torch", "cma"):
        try:
            packages[name] = version(name)
        except PackageNotFoundError:
            continue
    return {
        "hostname": socket.gethostname(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "cpus": os.cpu_count(),
        **floating_point_kernels(),
        "packages": packages,
    }


def provenance(optimizer: str, tasks: Sequence[str] = ()) -> Provenance:
    """Versions, git revision and machine recorded with a new run of ``optimizer`` on ``tasks``."""
    from morphbench.sim import SIM_VERSION

    entry = OPTIMIZERS.entry(optimizer)
    declared = getattr(entry.value, "version", None)
    return Provenance(
        optimizer_version=str(declared or entry.version),
        morphbench_version=morphbench.__version__,
        git_revision=git_revision(),
        machine=machine(),
        sim_version=SIM_VERSION,
        task_versions={name: TASKS.get(name).version for name in tasks},
    )


# running ----------------------------------------------------------------------------------------


class RunFailed(Exception):
    """The run cannot go on; the message is stored as its reason."""


def _run_protocol(spec: RunSpec, tasks: Iterable[TaskSpec]) -> Protocol | None:
    """The run's protocol (for its time limits), or ``None`` when no task uses one or it cannot be
    built (then every evaluation records why)."""
    if not any(task.uses_protocol for task in tasks):
        return None
    try:
        return PROTOCOLS.get(spec.protocol)(**spec.protocol_params)
    except (RegistryError, ParameterError):
        return None


def evaluation_job(
    spec: RunSpec, task: str, digits: str, protocol: Protocol | None, protocol_params: tuple[tuple[str, Any], ...]
) -> EvaluationJob:
    """The job that evaluates ``digits`` on ``task`` in run ``spec``, its seed derived from the run's.

    ``protocol`` is the run's protocol (``None`` without one) and ``protocol_params`` the sorted
    items of :func:`job_protocol_params`.
    """
    task_spec = TASKS.get(task)
    return EvaluationJob(
        task=task, design=digits, shape=spec.design_shape, protocol=spec.protocol,
        protocol_params=protocol_params, seed=evaluation_seed(spec.seed, task, digits),
        time_limit=protocol.evaluation_time_limit(task_spec) if task_spec.uses_protocol and protocol else 0.0,
    )


@dataclass
class _Asked:
    """A generation between its ask and its tell: what is answered so far and what is still out."""

    candidates: list[Candidate]
    results: list[Result | None]
    first_position: dict[tuple[str, str], int]
    """(task, digits) -> the position whose result answers every candidate of that design."""
    placeholders: list[EvaluationRecord]
    """The record each job completes, by job position."""
    charged: int
    """(task, design) pairs this generation charged."""
    outstanding: int


class _Run:
    """One run's ask/tell loop against the store, in steps a scheduler drives.

    :meth:`start` gives the run its optimizer (here or in an optimizer process);
    :meth:`next_request` is the next call on it (tell the asked generation, all of it answered,
    then ask the next one unless the run stalls or its budget is spent) or the run's ending;
    :meth:`take_reply` applies the call's reply (the tell's reports, rollout costs and stall
    count, then the new generation answered from the records and the rules and charged) and
    returns the evaluations it needs; :meth:`receive` records each as it arrives;
    :meth:`conclude` ends a spent run.
    """

    def __init__(self, spec: RunSpec, store: RunStore, reporter: Reporter, stall_limit: int):
        self.spec = spec
        self.store = store
        self.reporter = reporter
        self.stall_limit = stall_limit
        self.run_id = spec.run_id
        self.space = DesignSpace(spec.design_shape)
        self.tasks = {name: TASKS.get(name) for name in spec.tasks}
        self.protocol = _run_protocol(spec, self.tasks.values())
        self.records: dict[tuple[str, str], EvaluationRecord] = {
            (r.task, r.design): r for r in store.evaluations(self.run_id)
        }
        self.resumed = bool(self.records)
        self.charged = {name: 0 for name in spec.tasks}
        self.best: dict[str, float | None] = {name: None for name in spec.tasks}
        self.invalid = 0
        self.failed = 0
        self.rejected = 0
        self.generation = 0
        self.job_protocol_params = tuple(sorted(job_protocol_params(spec).items()))
        self.cpu_seconds = 0.0
        """CPU time of the evaluations this run received in this invocation."""
        self.began = time.perf_counter()
        self.optimizer: LocalOptimizer | ProcessOptimizer | None = None
        self.stalled_for = 0
        self.asked: _Asked | None = None
        self.calling = False
        """True while a call on the optimizer (in an optimizer process) is out."""

    def summary(self, status: RunStatus | Skipped, reason: str | None, seconds: float) -> RunSummary:
        return RunSummary(
            spec=self.spec, run_id=self.run_id, status=status, reason=reason, evaluations=dict(self.charged),
            best=dict(self.best), invalid=self.invalid, failed=self.failed, rejected=self.rejected,
            generations=self.generation, seconds=seconds, resumed=self.resumed, cpu_seconds=self.cpu_seconds,
        )

    def _note(self, record: EvaluationRecord) -> None:
        if record.valid and record.error is None:
            current = self.best[record.task]
            if current is None or record.fitness > current:
                self.best[record.task] = record.fitness
        self.invalid += not record.valid
        self.failed += record.error is not None

    def _overall_best(self) -> float | None:
        values = [b for b in self.best.values() if b is not None]
        return max(values) if values else None

    def _result(self, record: EvaluationRecord, cached: bool, artifacts: Mapping[str, bytes] | None = None) -> Result:
        """The result told for ``record``; its artifacts are read from the store unless given."""
        info = dict(record.info)
        if record.error is not None:
            info["error"] = record.error
        if cached:
            info["cached"] = True
        if artifacts is None:
            artifacts = {
                name: self.store.artifact(self.run_id, record.task, record.design, name) or b""
                for name in self.store.artifact_names(self.run_id, record.task, record.design)
            }
        return Result(record.task, self.space.decode(record.design), record.fitness, record.valid, info, dict(artifacts))

    def _rejected(self, candidate: Candidate, task: TaskSpec, reason: str) -> Result:
        self.rejected += 1
        return Result(candidate.task, np.asarray(candidate.design), task.invalid_fitness, False, {"rejected": reason})

    def _validated(self, candidates: Any) -> list[Candidate]:
        """``ask()``'s answer, checked: a non-empty list of :class:`Candidate` of the run's tasks."""
        if not isinstance(candidates, list):
            raise RunFailed(f"{self.spec.optimizer}.ask() returned {type(candidates).__name__}, expected a list of Candidate")
        if not candidates:
            raise RunFailed(f"{self.spec.optimizer}.ask() returned no candidates in generation {self.generation}")
        for position, candidate in enumerate(candidates):
            if not isinstance(candidate, Candidate):
                raise RunFailed(
                    f"{self.spec.optimizer}.ask() item {position} is a {type(candidate).__name__}, expected a Candidate"
                )
            if candidate.task not in self.tasks:
                raise RunFailed(
                    f"{self.spec.optimizer}.ask() item {position} names task {candidate.task!r}, "
                    f"not a task of this run ({', '.join(self.spec.tasks)})"
                )
        return candidates

    def _job(self, task: str, digits: str) -> EvaluationJob:
        return evaluation_job(self.spec, task, digits, self.protocol, self.job_protocol_params)

    def _record(self, record: EvaluationRecord, artifacts: Mapping[str, bytes] = {}) -> None:
        self.store.add_evaluation(record, artifacts)
        self.records[(record.task, record.design)] = record
        self._note(record)
        self.reporter.progress(self.run_id, len(self.records), self._overall_best())

    def start(self, processes: OptimizerProcesses | None) -> None:
        """Give the run its optimizer: in this process, or in one of ``processes``. It is built
        (with its surrogate rollouts, when it uses them) by the first call."""
        self.began = time.perf_counter()
        self.optimizer = LocalOptimizer(self.spec) if processes is None else processes.optimizer(self.spec)

    def spent(self) -> bool:
        """True when every task's budget is spent."""
        return min(self.charged.values()) >= self.spec.budget

    @property
    def waiting(self) -> bool:
        """True while evaluations of the asked generation are out."""
        return self.asked is not None and self.asked.outstanding > 0

    def _charge(self, candidates: list[Candidate]) -> list[EvaluationJob]:
        """Take the asked generation: answer what the records and the rules answer, charge the
        new designs; return the evaluations still needed, by job position (see the module doc)."""
        assert self.asked is None
        asked = _Asked(candidates, [None] * len(candidates), {}, [], 0, 0)
        jobs: list[EvaluationJob] = []
        for position, candidate in enumerate(candidates):
            task = self.tasks[candidate.task]
            try:
                digits = self.space.encode(candidate.design)
            except InvalidDesignError as error:
                asked.results[position] = self._rejected(candidate, task, f"unreadable design: {error}")
                continue
            key = (candidate.task, digits)
            if key in asked.first_position:
                continue
            recorded = self.records.get(key)
            if recorded is not None and recorded.generation < self.generation:
                asked.results[position] = self._result(recorded, cached=True)
                continue
            if recorded is not None and recorded.generation > self.generation:
                raise RunFailed(
                    f"replay diverged: {candidate.task} design {digits} was recorded in generation "
                    f"{recorded.generation} but is asked in generation {self.generation}; "
                    f"{self.spec.optimizer} is not deterministic given its seed and results"
                )
            if self.charged[candidate.task] >= self.spec.budget:
                asked.results[position] = self._rejected(candidate, task, "the task's budget is spent")
                continue
            index = self.charged[candidate.task]
            self.charged[candidate.task] += 1
            asked.charged += 1
            asked.first_position[key] = position
            if recorded is not None:
                if recorded.index != index:
                    raise RunFailed(
                        f"replay diverged: {candidate.task} design {digits} was recorded as evaluation "
                        f"#{recorded.index} but is charged as #{index} now; {self.spec.optimizer} is not "
                        "deterministic given its seed and results"
                    )
                self._note(recorded)
                asked.results[position] = self._result(recorded, cached=False)
                continue
            design = self.space.decode(digits)
            problem = self.space.validate(design) or task.check(design)
            if problem is not None:
                record = EvaluationRecord(
                    self.run_id, candidate.task, index, self.generation, digits, task.invalid_fitness, False, 0.0,
                    info={"reason": problem},
                )
                self._record(record)
                asked.results[position] = self._result(record, cached=False, artifacts={})
                continue
            asked.placeholders.append(EvaluationRecord(self.run_id, candidate.task, index, self.generation, digits, 0.0, True, 0.0))
            jobs.append(self._job(candidate.task, digits))
        asked.outstanding = len(jobs)
        self.asked = asked
        return jobs

    def receive(self, position: int, outcome: JobOutcome) -> None:
        """Record the outcome of the asked generation's job at ``position``."""
        assert self.asked is not None
        self.cpu_seconds += outcome.cpu_seconds or 0.0
        record = self._complete(self.asked.placeholders[position], outcome)
        kept = outcome.artifacts if outcome.error is None else {}
        self._record(record, kept)
        self.asked.results[self.asked.first_position[(record.task, record.design)]] = self._result(record, cached=False, artifacts=kept)
        self.asked.outstanding -= 1

    def next_request(self) -> OptimizerRequest | tuple[RunStatus, str | None]:
        """The next call on the optimizer, with nothing of the asked generation out: tell its
        results, all of them answered, and ask the next one unless the run then stalls or its
        budget is spent; or the run's ending when there is nothing to tell or ask."""
        assert not self.waiting and not self.calling
        results = None
        stalls = False
        if self.asked is not None:
            for position, candidate in enumerate(self.asked.candidates):
                if self.asked.results[position] is None:
                    digits = self.space.encode(candidate.design)
                    self.asked.results[position] = self._result(self.records[(candidate.task, digits)], cached=True)
            results = list(self.asked.results)
            stalls = (0 if self.asked.charged else self.stalled_for + 1) >= self.stall_limit
        ask = not stalls and not self.spent()
        if results is None and not ask:
            return self.conclude()
        return OptimizerRequest(self.run_id, results, ask)  # type: ignore[arg-type]

    def take_reply(self, reply: OptimizerReply) -> list[EvaluationJob] | tuple[RunStatus, str | None]:
        """Apply the optimizer's reply: the tell (its reports and rollout costs kept, the
        generation counted, the stall rule applied), then the new generation charged. Returns
        the evaluations it needs, or the run's ending (stalled, or finished with its budget spent).

        Raises:
            RunFailed: the call failed, or ``ask()`` returned something else than candidates.
        """
        self.calling = False
        if reply.told:
            assert self.asked is not None
            asked, self.asked = self.asked, None
            for task, data in reply.reports:
                self.store.add_diagnostics(self.run_id, self.generation, task, data)
            if reply.rollouts is not None and reply.rollouts[1]:
                self.store.record_surrogate_rollouts(self.run_id, self.generation, reply.rollouts[1], reply.rollouts[0])
            self.generation += 1
            self.stalled_for = 0 if asked.charged else self.stalled_for + 1
        if reply.failure is not None:
            raise RunFailed(self._failure(*reply.failure))
        if self.stalled_for >= self.stall_limit:
            return RunStatus.STALLED, (
                f"{self.spec.optimizer} proposed nothing new for {self.stalled_for} consecutive generations "
                f"(stall limit {self.stall_limit}); stopped at {sum(self.charged.values())} evaluations"
            )
        if reply.candidates is None:
            return self.conclude()
        return self._charge(self._validated(reply.candidates))

    def _failure(self, what: CallFailure, detail: str) -> str:
        """The reason stored for a failed call on the optimizer."""
        if what == CallFailure.CONSTRUCTED:
            return f"{self.spec.optimizer} could not be constructed:\n{detail}"
        if what in (CallFailure.ASK, CallFailure.TELL):
            return f"{self.spec.optimizer}.{what}() raised in generation {self.generation}:\n{detail}"
        if what == CallFailure.SENT:
            return f"{self.spec.optimizer}'s answer could not be sent from its optimizer process:\n{detail}"
        return f"{self.spec.optimizer}: {detail}"

    def conclude(self) -> tuple[RunStatus, None]:
        """End a run whose budget is spent: ``(RunStatus.FINISHED, None)``.

        Raises:
            RunFailed: recorded evaluations were never asked again (a diverged replay).
        """
        unreplayed = len(self.records) - sum(self.charged.values())
        if unreplayed > 0:
            raise RunFailed(f"replay diverged: {unreplayed} recorded evaluations were never asked again")
        return RunStatus.FINISHED, None

    def _complete(self, placeholder: EvaluationRecord, outcome: JobOutcome) -> EvaluationRecord:
        if outcome.error is not None or outcome.fitness is None:
            placeholder.fitness = self.tasks[placeholder.task].invalid_fitness
            placeholder.error = outcome.error or "evaluation produced no fitness"
        else:
            placeholder.fitness = outcome.fitness
            placeholder.info = outcome.info
        placeholder.seconds = outcome.seconds
        placeholder.cpu_seconds = outcome.cpu_seconds
        return placeholder

class _Scheduler:
    """Drives the ask/tell loops of several runs over one executor, generations of all in flight.

    Every open run either has evaluations out on the executor, or a call out on its optimizer
    process, or is being told and asked again: as soon as the last evaluation of a run's
    generation arrives, the run is told, asked its next generation and its new jobs are queued
    behind the others, so a worker never waits for one run's tail while another run has work. A
    new run is opened from ``runs`` when ``concurrent_runs`` is given and fewer runs are open, or
    else when fewer evaluations are out than the executor has workers (a worker would idle): so
    open runs never outnumber the workers, and with generations of g designs about ``workers / g
    + 1`` are open. With optimizer processes a run waiting for its optimizer holds no
    evaluations, so a run also opens only when one of them has no call out, and never more than
    workers + processes are open (each worker busy with one run's evaluations, each process with
    another's call).

    Args:
        executor: where evaluations run.
        concurrent_runs: how many runs to keep open; ``None`` chooses as above.
        ended: called with each run and its final ``(status, reason)`` when it ends.
        processes: where the runs' optimizers live; ``None``: in this process, each call
            answered at once.
    """

    def __init__(self, executor: Executor, concurrent_runs: int | None, ended: Callable[[_Run, RunStatus, str | None], None],
                 processes: OptimizerProcesses | None = None):
        self.executor = executor
        self.concurrent_runs = concurrent_runs
        self.ended = ended
        self.processes = processes
        self.open: list[_Run] = []
        self.tickets: dict[int, tuple[_Run, int]] = {}
        """Executor ticket -> (run, job position in its generation)."""
        self.calls: dict[str, _Run] = {}
        """Run id -> run, for the runs whose optimizer process has a call out."""

    def _wants_run(self) -> bool:
        if self.concurrent_runs is not None:
            return len(self.open) < self.concurrent_runs
        if self.processes is None:
            return len(self.tickets) < self.executor.workers
        return (len(self.tickets) < self.executor.workers and self.processes.idle()
                and len(self.open) < self.executor.workers + self.processes.count)

    def drive(self, runs: Iterator[_Run]) -> None:
        """Open runs from ``runs`` as capacity frees and drive each to its end.

        Raises:
            KeyboardInterrupt, ExecutorError: evaluations still out are cancelled first; the
                open runs are left as they are (their records kept).
        """
        remaining = True
        try:
            while True:
                while remaining and self._wants_run():
                    run = next(runs, None)
                    if run is None:
                        remaining = False
                    else:
                        self.open.append(run)
                        self._step(run, functools.partial(self._open, run))
                if not self.tickets and not self.calls:
                    if not remaining:
                        return
                    continue
                if self.calls:
                    assert self.processes is not None
                    outcomes = self.executor.collect(PROCESS_POLL_S) if self.tickets else []
                    for reply in self.processes.replies(0.0 if self.tickets else None):
                        run = self.calls.pop(reply.run_id)
                        self._step(run, functools.partial(self._advance, run, reply))
                else:
                    outcomes = self.executor.collect()
                for ticket, outcome in outcomes:
                    entry = self.tickets.pop(ticket, None)
                    if entry is not None:
                        run, position = entry
                        self._step(run, functools.partial(self._received, run, position, outcome))
        finally:
            if self.tickets:
                self.executor.cancel(list(self.tickets))
                self.tickets.clear()

    def _open(self, run: _Run) -> tuple[RunStatus, str | None] | None:
        run.start(self.processes)
        return self._advance(run)

    def _received(self, run: _Run, position: int, outcome: JobOutcome) -> tuple[RunStatus, str | None] | None:
        run.receive(position, outcome)
        return None if run.waiting else self._advance(run)

    def _step(self, run: _Run, action: Callable[[], tuple[RunStatus, str | None] | None]) -> None:
        """Do ``action`` for ``run`` (it returns the run's ending, if it ends); end it when it ends."""
        try:
            ending = action()
        except (KeyboardInterrupt, ExecutorError):
            raise
        except RunFailed as failure:
            ending = RunStatus.FAILED, str(failure)
        except Exception:
            ending = RunStatus.FAILED, f"harness error:\n{traceback.format_exc()}"
        if ending is not None:
            self._end(run, *ending)

    def _advance(self, run: _Run, reply: OptimizerReply | None = None) -> tuple[RunStatus, str | None] | None:
        """Apply ``reply`` (when given), then tell and ask ``run`` until it has evaluations or a
        call out (``None``) or it ends (its status and reason)."""
        assert run.optimizer is not None
        while True:
            if reply is None:
                request = run.next_request()
                if not isinstance(request, OptimizerRequest):
                    return request
                reply = run.optimizer.call(request)
                if reply is None:
                    run.calling = True
                    self.calls[run.run_id] = run
                    return None
            taken = run.take_reply(reply)
            reply = None
            if not isinstance(taken, list):
                return taken
            for position, job in enumerate(taken):
                self.tickets[self.executor.submit(job)] = (run, position)
            if run.waiting:
                return None

    def _end(self, run: _Run, status: RunStatus, reason: str | None) -> None:
        left = [ticket for ticket, (owner, _) in self.tickets.items() if owner is run]
        if left:
            self.executor.cancel(left)
            for ticket in left:
                del self.tickets[ticket]
        self.calls.pop(run.run_id, None)
        if run.optimizer is not None:
            run.optimizer.close()
        self.open.remove(run)
        self.ended(run, status, reason)


def replay(spec: RunSpec, store: RunStore, executor: Executor, stall_limit: int = STALL_LIMIT) -> RunSummary:
    """Replay a run's ask/tell loop against its records exactly as resume does, without its lease.

    Recorded designs are answered from ``store``; a design that is not recorded goes to
    ``executor`` (an executor that raises :class:`RunFailed` turns it into a divergence). The
    summary's status is ``failed`` with the reason when the optimizer asked differently from the
    records, else how the replayed loop ended.
    """
    run = _Run(spec, store, SilentReporter(), stall_limit)
    endings: list[RunSummary] = []
    _Scheduler(executor, 1, lambda run, status, reason: endings.append(run.summary(status, reason, 0.0))).drive(iter([run]))
    return endings[0]


def _version_mismatch(record: RunRecord, spec: RunSpec) -> str | None:
    """Why ``record`` cannot be resumed by the installed code, or ``None`` when it can."""
    current = provenance(spec.optimizer, spec.tasks)
    recorded = record.provenance
    if recorded.optimizer_version != current.optimizer_version:
        return (
            f"run {record.run_id} was recorded with {spec.optimizer} {recorded.optimizer_version} "
            f"but {current.optimizer_version} is installed; resume it with that version or use another store"
        )
    if recorded.sim_version != current.sim_version:
        return (
            f"run {record.run_id} was recorded with simulator version {recorded.sim_version} but this "
            f"morphbench simulates version {current.sim_version}; use another store for new runs"
        )
    for task, version in current.task_versions.items():
        if recorded.task_versions.get(task) != version:
            return (
                f"run {record.run_id} was recorded with {task} version {recorded.task_versions.get(task, 'unknown')} "
                f"but this morphbench has version {version}; use another store for new runs"
            )
    return None


def _owner_is_dead(owner: str | None) -> bool:
    """True when ``owner`` names a process of this host that no longer exists."""
    if not owner:
        return False
    host, _, rest = owner.partition(":")
    pid_text = rest.partition(":")[0]
    if host != socket.gethostname() or not pid_text.isdigit():
        return False
    try:
        os.kill(int(pid_text), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


class _Leases:
    """Keeps the leases of every open run of one :func:`execute` call fresh, from one background thread."""

    def __init__(self, store: RunStore, owner: str) -> None:
        self.path = store.path
        self.owner = owner
        self._runs: dict[str, _Run] = {}
        self._lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._beat, name="leases", daemon=True)

    def add(self, run: _Run) -> None:
        """Keep ``run``'s lease (just claimed) fresh."""
        with self._lock:
            self._runs[run.run_id] = run

    def discard(self, run: _Run) -> None:
        """Stop refreshing ``run``'s lease (it has ended)."""
        with self._lock:
            self._runs.pop(run.run_id, None)

    def held(self) -> list[_Run]:
        """The runs whose leases are kept."""
        with self._lock:
            return list(self._runs.values())

    def _beat(self) -> None:
        with RunStore(self.path) as store:
            while not self.stop.wait(HEARTBEAT_S):
                for run in self.held():
                    store.heartbeat(run.run_id, self.owner, run.generation, run.rejected)

    def __enter__(self) -> _Leases:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join()


@dataclass(frozen=True)
class Utilisation:
    """How busy the workers of one :func:`execute` call were.

    Attributes:
        cpu_seconds: CPU time of the evaluations it ran (each job's ``cpu_seconds``; answers
            from the records and invalid designs cost none).
        workers: the executor's workers.
        wall_seconds: wall time of the call, from planning the first run to the last run's end.
    """

    cpu_seconds: float
    workers: int
    wall_seconds: float

    @property
    def share(self) -> float:
        """Evaluation CPU time over workers x wall time (0 when no time passed)."""
        capacity = self.workers * self.wall_seconds
        return self.cpu_seconds / capacity if capacity > 0 else 0.0


class Execution(list[RunSummary]):
    """The summaries of one :func:`execute` call, one per spec in order, and its :class:`Utilisation`."""

    def __init__(self, summaries: Iterable[RunSummary], utilisation: Utilisation) -> None:
        super().__init__(summaries)
        self.utilisation = utilisation


def execute(
    specs: Sequence[RunSpec],
    store: RunStore,
    executor: Executor,
    reporter: Reporter | None = None,
    stall_limit: int = STALL_LIMIT,
    retry_failed: bool = False,
    concurrent_runs: int | None = None,
    optimizer_processes: int = 0,
    drain_after: float | None = None,
) -> Execution:
    """Run (or resume) every spec, several at once on one executor; a failing run is recorded
    and the others go on.

    Runs are opened in spec order as the executor has room (see :class:`_Scheduler`); each run's
    records are exactly those it gets when run alone, whatever runs beside it.

    Args:
        specs: the runs, from :func:`plan_runs`.
        store: the run store.
        executor: where evaluations run.
        reporter: receives progress (default: none shown).
        stall_limit: consecutive generations without anything new before a run stalls (>= 1).
        retry_failed: resume runs recorded as failed instead of only reporting them.
        concurrent_runs: how many runs to keep open at once (>= 1; 1 runs them one after
            another); ``None`` opens another run whenever a worker would otherwise idle.
        optimizer_processes: run the open runs' optimizers in this many local processes
            (:class:`morphbench.hosts.OptimizerProcesses`), so that several runs' optimizer work
            proceeds at once; 0 runs them in this process, one call at a time. The records are
            the same either way.
        drain_after: seconds after which no run is opened: the runs open then go on to their
            end, and the specs not reached are summarised ``skipped`` (a run that had ended is
            summarised as it ended), so that a session with a time limit stops without
            interrupting runs, whose resumption would redo their optimizer's work. ``None``:
            open runs to the last spec.

    Raises:
        ValueError: ``stall_limit`` or ``concurrent_runs`` is below 1, ``optimizer_processes``
            below 0, or ``drain_after`` negative; nothing has been run.
        KeyboardInterrupt, ExecutorError: the command was interrupted, or the executor cannot
            evaluate at all; every open run's records are kept and its lease released, so
            the same call resumes them.

    Returns:
        One summary per spec, in order, with the call's utilisation. A run already ended in the
        store is summarised from its records; a run leased by another live process, or recorded
        with another optimizer version, is ``skipped`` with the reason.
    """
    if stall_limit < 1:
        raise ValueError(f"the stall limit must be at least 1 generation, got {stall_limit}")
    if concurrent_runs is not None and concurrent_runs < 1:
        raise ValueError(f"concurrent runs must be at least 1, got {concurrent_runs}")
    if optimizer_processes < 0:
        raise ValueError(f"optimizer processes must be at least 0, got {optimizer_processes}")
    if drain_after is not None and not drain_after >= 0:
        raise ValueError(f"the drain time must be at least 0 seconds, got {drain_after}")
    began = time.perf_counter()
    reporter = reporter or SilentReporter()
    owner = f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
    leases = _Leases(store, owner)
    summaries: dict[str, RunSummary] = {}

    def summarise(summary: RunSummary) -> None:
        reporter.run_ended(summary)
        summaries[summary.run_id] = summary

    def claimed() -> Iterator[_Run]:
        """The specs' runs to run, each claimed; the others summarised on the way (a spec given
        twice is run once)."""
        for spec in {spec.run_id: spec for spec in specs}.values():
            draining = drain_after is not None and time.perf_counter() - began >= drain_after
            if draining:  # no new run and no reopened one: record nothing, not even a run's row
                record = store.run(spec.run_id)
            else:
                record = store.ensure_run(spec, provenance(spec.optimizer, spec.tasks))
                if record.status == RunStatus.FAILED and retry_failed:
                    store.reopen(spec.run_id)
                    record = store.run(spec.run_id) or record
            run = _Run(spec, store, reporter, stall_limit)
            if record is not None and record.status.is_final():
                for evaluation in run.records.values():
                    run.charged[evaluation.task] += 1
                    run._note(evaluation)
                run.generation = record.generations
                run.rejected = record.rejected
                summary = run.summary(record.status, record.reason, 0.0)
                summary.resumed = summary.already_ended = True
                summarise(summary)
                continue
            if record is None or draining:
                summarise(run.summary(Skipped.SKIPPED, f"not opened: no run opens after {drain_after:g} s of the "
                                                       "command (--drain-after); rerun it to go on", 0.0))
                continue
            mismatch = _version_mismatch(record, spec)
            stale_after = 0.0 if _owner_is_dead(record.owner) else LEASE_STALE_S
            if mismatch or not store.claim(spec.run_id, owner, stale_after):
                reason = mismatch or f"run {spec.run_id} is being run by another process ({record.owner})"
                summarise(run.summary(Skipped.SKIPPED, reason, 0.0))
                continue
            leases.add(run)
            reporter.run_started(spec, spec.run_id, spec.budget * len(spec.tasks), len(run.records))
            yield run

    def ended(run: _Run, status: RunStatus, reason: str | None) -> None:
        store.finish(run.run_id, owner, status, reason, run.generation, run.rejected)
        leases.discard(run)
        summarise(run.summary(status, reason, time.perf_counter() - run.began))

    processes = OptimizerProcesses(optimizer_processes) if optimizer_processes else None
    try:
        with leases, processes or contextlib.nullcontext():
            _Scheduler(executor, concurrent_runs, ended, processes).drive(claimed())
    except BaseException:
        for run in leases.held():
            store.release(run.run_id, owner)
        raise
    ordered = [summaries[spec.run_id] for spec in specs]
    cpu_seconds = sum(summary.cpu_seconds for summary in ordered)
    return Execution(ordered, Utilisation(cpu_seconds, executor.workers, time.perf_counter() - began))
