"""``bench verify``: audit run stores and re-simulate a sample of their records.

    bench verify --store PATH [PATH ...] | --reference  [--sample N | --all] [--run ID [ID ...]]
                 [--rtol R] [--seed S] [--workers N] [--executor process | inline | ray[:ADDRESS]]
                 [--no-replay] [--ledger PATH]

Every evaluation is a pure function of (run seed, task, design) and the run's protocol, so a
record can be checked by doing it again. For every run of every store this module checks

1. **the rules**, without simulating (:func:`rule_problems`): the run id is the hash of the
   recorded spec; every record belongs to a task of the run; per task the designs are distinct,
   the indices are 0..n-1, there are no more records than the budget (exactly the budget when
   the run finished); generations never decrease along the charge order and stay below the
   run's generation count; every design is a design of the run's shape, marked invalid exactly
   when the installed design space or task refuses it, and invalid or failed records carry the
   task's penalty fitness;
2. **the provenance** (:func:`provenance_problems`): versions, git revision and machine present;
3. **the optimizer** (:func:`optimizer_problems`), where it is installed and the run ended: its
   ask/tell loop is replayed against the records by the harness's own resume
   (:func:`morphbench.harness.replay`) with an executor that refuses to evaluate anything, so
   it must propose the recorded designs, in the recorded generations and order, and nothing else
   (one run per local process, ``--workers`` of them, since a replay redoes the optimizer's work);
4. **the records** (:func:`verify_stores`): a seeded sample of each run's simulated records
   (every task's best record first, then others drawn with ``--seed``; ``--all`` takes every
   one) is evaluated again through the executors of ``bench run``, and the fitness compared
   with the record, bit-identical by default (then the info too), within a relative tolerance
   ``--rtol`` for stores made on other CPUs; any artifact the protocol keeps must be stored
   and equal.

A differing record is explained (:func:`mismatch_causes`) by what differs between the run's
recorded provenance and this installation: task or simulator versions, package versions, the
source revision, the platform; with none of these it is a real mismatch. A run is ``verified``
when nothing failed and every sampled record reproduced, ``failed`` when a record differs or a
check found a problem, ``unverified`` when records could not be checked (task or protocol not
installed). The exit status is 0 only when every run is verified. ``--ledger PATH`` keeps each
run's verdict as it becomes final (:mod:`morphbench.ledger`), so that a rerun resumes a long
verification. ``--reference`` verifies the
reference shipped with morphbench (:mod:`morphbench.reference`) like any store, ``--run`` only
the runs named. See docs/verify.md and docs/reference.md.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import itertools
import json
import math
import multiprocessing
import os
import platform
import shlex
import sys
from collections.abc import Callable, Collection, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import morphbench
from morphbench.design import DesignSpace, InvalidDesignError
from morphbench.executors import EvaluationJob, Executor, JobOutcome, make_executor
from morphbench.harness import (
    NO_PROTOCOL,
    RunFailed,
    evaluation_job,
    git_revision,
    job_protocol_params,
    machine,
    provenance,
    replay,
)
from morphbench.ledger import LedgerError, VerificationLedger
from morphbench.params import ParameterError
from morphbench.protocols.base import Protocol
from morphbench.reference import reference_store
from morphbench.registry import OPTIMIZERS, PROTOCOLS, TASKS, RegistryError
from morphbench.sim import SIM_VERSION
from morphbench.states import VerificationStatus
from morphbench.stopping import exit_status, ignore_further_stops, stopped_how, stops_raise
from morphbench.store import EvaluationRecord, RunRecord, RunStatus, RunStore, StoreError, canonical_json
from morphbench.tasks.spec import TaskSpec

DEFAULT_SAMPLE = 5
"""Records re-evaluated per run by default: each task's best, then random ones (minutes for a store)."""
DEFAULT_SEED = 0
"""Seed of the sample of records."""
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
UNKNOWN = "unknown"
"""What the store records for a version it was not given."""


# the checks without simulation ------------------------------------------------------------------


def _decode(space: DesignSpace, digits: str) -> np.ndarray | None:
    try:
        return space.decode(digits)
    except InvalidDesignError:
        return None


def _installed_task(name: str) -> TaskSpec | None:
    try:
        return TASKS.get(name)
    except RegistryError:
        return None


def _task_rules(run: RunRecord, task_name: str, records: list[EvaluationRecord]) -> list[str]:
    """Budget, distinctness, order, validity and penalty problems of one task's records."""
    problems = []
    budget, ended = run.spec.budget, run.status.is_final()
    if len(records) > budget:
        problems.append(f"{task_name} has {len(records)} records, above the run's budget of {budget}")
    elif run.status == RunStatus.FINISHED and len(records) < budget:
        problems.append(f"{task_name} has {len(records)} records but the run is finished with a budget of {budget}")
    indices = sorted(r.index for r in records)
    if indices != list(range(len(records))):
        problems.append(f"{task_name}'s record indices are not 0..{len(records) - 1} (duplicated or missing indices)")
    seen: dict[str, int] = {}
    for record in records:
        seen[record.design] = seen.get(record.design, 0) + 1
    for digits, count in seen.items():
        if count > 1:
            problems.append(f"{task_name} design {digits} is recorded {count} times (designs must be distinct per task)")
    by_index = sorted(records, key=lambda r: r.index)
    for earlier, later in itertools.pairwise(by_index):
        if later.generation < earlier.generation:
            problems.append(
                f"{task_name} #{later.index} ({later.design}) is in generation {later.generation}, before "
                f"#{earlier.index}'s generation {earlier.generation} (charges are in generation order)"
            )
            break
    for record in records:
        if record.generation < 0 or (ended and record.generation >= run.generations):
            problems.append(
                f"{task_name} design {record.design} is in generation {record.generation}, outside the run's "
                f"{run.generations} generations"
            )
    problems += _validity_rules(run, task_name, records)
    return problems


def _validity_rules(run: RunRecord, task_name: str, records: list[EvaluationRecord]) -> list[str]:
    """Designs readable, marked invalid exactly when refused, penalty fitness where due."""
    problems = []
    space = DesignSpace(run.spec.design_shape)
    task = _installed_task(task_name)
    for record in records:
        design = _decode(space, record.design)
        label = f"{task_name} design {record.design}"
        if design is None:
            problems.append(f"{label} is not a design of shape {run.spec.design_shape[0]}x{run.spec.design_shape[1]}")
            continue
        if not math.isfinite(record.fitness):
            problems.append(f"{label} has a non-finite fitness {record.fitness!r}")
        if task is None:
            continue
        refusal = space.validate(design) or task.check(design)
        if record.valid and refusal is not None:
            problems.append(f"{label} is recorded valid but is invalid ({refusal})")
        if not record.valid and refusal is None:
            problems.append(f"{label} is recorded invalid but the design is valid")
        if (not record.valid or record.error is not None) and record.fitness != task.invalid_fitness:
            what = "invalid" if not record.valid else "failed"
            problems.append(f"{label} is {what} but carries fitness {record.fitness!r}, not the penalty {task.invalid_fitness!r}")
    return problems


def rule_problems(run: RunRecord, records: Sequence[EvaluationRecord]) -> list[str]:
    """What breaks the benchmark's rules in a run's records (empty when nothing does).

    Penalties and validity are checked where the task is installed.
    """
    problems = []
    if run.spec.run_id != run.run_id:
        problems.append(f"the run id is not the hash of its recorded spec ({run.spec.run_id}): the spec was edited")
    by_task: dict[str, list[EvaluationRecord]] = {}
    for record in records:
        by_task.setdefault(record.task, []).append(record)
    strangers = sorted(set(by_task) - set(run.spec.tasks))
    if strangers:
        problems.append(f"records of tasks outside the run ({', '.join(strangers)}; the run's: {', '.join(run.spec.tasks)})")
    for task_name in run.spec.tasks:
        problems += _task_rules(run, task_name, by_task.get(task_name, []))
    return problems


def provenance_problems(run: RunRecord) -> list[str]:
    """Provenance fields a run lacks (empty when complete)."""
    recorded = run.provenance
    problems = [
        f"no {name.replace('_', ' ')} recorded"
        for name in ("optimizer_version", "morphbench_version", "git_revision")
        if not str(getattr(recorded, name) or "").strip()
    ]
    missing = [key for key in ("platform", "machine", "python", "packages") if key not in recorded.machine]
    if missing:
        problems.append(f"the recorded machine lacks {', '.join(missing)}")
    if recorded.sim_version in ("", UNKNOWN):
        problems.append("no simulator version recorded")
    unversioned = [task for task in run.spec.tasks if recorded.task_versions.get(task, UNKNOWN) in ("", UNKNOWN)]
    if unversioned:
        problems.append(f"no task version recorded for {', '.join(unversioned)}")
    return problems


# the optimizer's replay ------------------------------------------------------------------------


class RecordsOnly(Executor):
    """An executor that evaluates nothing: a replay that needs an evaluation has diverged.

    Args:
        optimizer: the replayed optimizer's name, for the message.
    """

    workers = 1

    def __init__(self, optimizer: str) -> None:
        super().__init__()
        self.optimizer = optimizer

    def submit(self, job: EvaluationJob) -> int:
        """Refuse the job.

        Raises:
            RunFailed: naming the design, which is not in the records.
        """
        raise RunFailed(
            f"replay diverged: {self.optimizer} proposed {job.task} design {job.design}, which is not in the records"
        )

    def collect(self, timeout: float | None = None) -> list[tuple[int, JobOutcome]]:
        """Nothing is ever evaluated."""
        return []


class ReplayStore(RunStore):
    """A store opened read-only for replays: its records are read, nothing is ever written.

    A replayed optimizer's diagnostics are dropped (the run recorded them already); a new
    evaluation, which the harness records at once for an invalid design, means the replay
    diverged, and so does a generation whose surrogate rollouts differ from the recorded ones.

    Args:
        path: the store file.
    """

    def __init__(self, path: str | Path) -> None:
        super().__init__(path, readonly=True)
        self._rollouts: dict[str, dict[int, tuple[int, int]]] = {}

    def add_evaluation(self, record: EvaluationRecord, artifacts: Mapping[str, bytes] | None = None) -> None:
        """Refuse: the record is not in the store.

        Raises:
            RunFailed: naming the design.
        """
        raise RunFailed(f"replay diverged: {record.task} design {record.design} was proposed, which is not in the records")

    def add_diagnostics(self, run_id: str, generation: int, task: str | None, data: Mapping[str, Any]) -> None:
        """Ignore what the replayed optimizer reports."""

    def record_surrogate_rollouts(self, run_id: str, generation: int, rollouts: int, steps: int) -> None:
        """Compare what the replayed generation spent on surrogate rollouts with the record.

        Raises:
            RunFailed: the replay ran other rollouts than the run did in that generation.
        """
        if run_id not in self._rollouts:
            self._rollouts[run_id] = {g: (r, n) for g, r, n in self.surrogate_rollouts(run_id)}
        recorded = self._rollouts[run_id].get(generation, (0, 0))
        if recorded != (int(rollouts), int(steps)):
            raise RunFailed(
                f"replay diverged: generation {generation} ran {rollouts} surrogate rollouts of {steps} steps, "
                f"the run recorded {recorded[0]} of {recorded[1]}"
            )


def _replay_stall_limit(run: RunRecord, records: Sequence[EvaluationRecord]) -> int:
    """The stall limit the run stopped with (stalled), or one it cannot reach (finished)."""
    if run.status == RunStatus.STALLED and records:
        return max(1, run.generations - max(r.generation for r in records) - 1)
    return run.generations + 1


def optimizer_problems(store: ReplayStore, run: RunRecord, records: Sequence[EvaluationRecord]) -> tuple[list[str], list[str]]:
    """Replay the run's optimizer against its records; return (problems, notes).

    Not replayed (a note says why) when the run is not complete (a failed or running run has no
    complete loop to replay) or the optimizer is not installed.
    """
    if not run.status.is_complete():
        return [], [f"optimizer not replayed: the run is {run.status}"]
    try:
        OPTIMIZERS.get(run.spec.optimizer)
    except RegistryError:
        return [], [f"optimizer not replayed: {run.spec.optimizer} is not installed"]
    missing = [task for task in run.spec.tasks if _installed_task(task) is None]
    if missing:
        return [], [f"optimizer not replayed: task {', '.join(missing)} not installed"]
    if run.spec.protocol != NO_PROTOCOL:
        try:
            PROTOCOLS.get(run.spec.protocol)
        except RegistryError:
            return [], [f"optimizer not replayed: protocol {run.spec.protocol} not installed"]
    installed = provenance(run.spec.optimizer).optimizer_version
    version = ""
    if installed != run.provenance.optimizer_version:
        version = f" (recorded with {run.spec.optimizer} {run.provenance.optimizer_version}, {installed} installed)"
    summary = replay(run.spec, store, RecordsOnly(run.spec.optimizer), _replay_stall_limit(run, records))
    if summary.status == RunStatus.FAILED:
        lines = (summary.reason or "").strip().splitlines()
        reason = lines[0] if len(lines) < 2 else f"{lines[0]} ... {lines[-1]}"
        elsewhere = _another_cpu(run.provenance.machine, machine())
        if elsewhere and reason.startswith("replay diverged"):
            version += (f" (possible cause: {elsewhere}: an optimizer whose own arithmetic (a network's training, "
                        "a GP's fit) runs on these kernels replays only on the kind of CPU its run was made on, "
                        "docs/verify.md)")
        return [f"{reason}{version}"], []
    problems = []
    replayed = sum(summary.evaluations.values())
    if replayed != len(records):
        problems.append(f"the replayed {run.spec.optimizer} charged {replayed} of the {len(records)} records{version}")
    if summary.status != run.status or summary.generations != run.generations:
        problems.append(
            f"the replay {summary.status} after {summary.generations} generations, the run is recorded "
            f"{run.status} after {run.generations}{version}"
        )
    return problems, []


# re-evaluation ---------------------------------------------------------------------------------


@dataclass
class RecordCheck:
    """The re-evaluation of one record.

    Attributes:
        task: the record's task.
        design: its design digits.
        recorded: its recorded fitness.
        replayed: the fitness evaluated again, or ``None`` when not evaluated or failed.
        reproduced: True or False, or ``None`` when it could not be checked.
        reason: why it differs or was not checked.
        seconds: wall time of the re-evaluation in its worker.
    """

    task: str
    design: str
    recorded: float
    replayed: float | None = None
    reproduced: bool | None = None
    reason: str | None = None
    seconds: float = 0.0


@dataclass
class RunVerification:
    """Everything checked about one run of one store.

    Attributes:
        store: the store's path.
        run: the run.
        checks: the re-evaluated records.
        problems: what the rules, provenance and optimizer checks found.
        notes: what was not checked and why.
        from_ledger: the findings were read from a ledger (``--ledger``), not checked again.
    """

    store: Path
    run: RunRecord
    checks: list[RecordCheck] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    from_ledger: bool = False

    def verdict(self) -> dict[str, Any]:
        """The findings as JSON data, what a ledger keeps (:mod:`morphbench.ledger`); fitness
        values as :meth:`float.hex`, exact and whatever they are."""
        return {
            "checks": [
                {"task": c.task, "design": c.design, "recorded": c.recorded.hex(),
                 "replayed": None if c.replayed is None else c.replayed.hex(),
                 "reproduced": c.reproduced, "reason": c.reason, "seconds": c.seconds}
                for c in self.checks
            ],
            "problems": list(self.problems),
            "notes": list(self.notes),
        }

    def restore(self, verdict: Mapping[str, Any]) -> None:
        """Take the findings of :meth:`verdict` (read from a ledger) as this run's.

        Raises:
            ValueError: ``verdict`` is not what :meth:`verdict` writes.
        """
        try:
            if any(c["reproduced"] not in (True, False, None) for c in verdict["checks"]):
                raise ValueError("a check's reproduced is not true, false or null")
            checks = [
                RecordCheck(str(c["task"]), str(c["design"]), float.fromhex(c["recorded"]),
                            None if c["replayed"] is None else float.fromhex(c["replayed"]), c["reproduced"],
                            None if c["reason"] is None else str(c["reason"]), float(c["seconds"]))
                for c in verdict["checks"]
            ]
            problems, notes = [str(p) for p in verdict["problems"]], [str(n) for n in verdict["notes"]]
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            raise ValueError(f"malformed verdict ({type(error).__name__}: {error})") from None
        self.checks, self.problems, self.notes, self.from_ledger = checks, problems, notes, True

    @property
    def status(self) -> VerificationStatus:
        """``failed`` (a problem or a differing record), ``unverified`` (records unchecked) or ``verified``."""
        if self.problems or any(check.reproduced is False for check in self.checks):
            return VerificationStatus.FAILED
        if any(check.reproduced is None for check in self.checks):
            return VerificationStatus.UNVERIFIED
        return VerificationStatus.VERIFIED

    def counts(self) -> tuple[int, int, int]:
        """(checked, reproduced, differing) records."""
        checked = [c for c in self.checks if c.reproduced is not None]
        reproduced = sum(c.reproduced is True for c in checked)
        return len(checked), reproduced, len(checked) - reproduced


def sample_records(
    run_id: str, records: Sequence[EvaluationRecord], size: int | None, seed: int = DEFAULT_SEED
) -> list[EvaluationRecord]:
    """The records to re-evaluate: every simulated record (``size`` None), else ``size`` of them.

    Each task's best record comes first (the ones a leaderboard ranks by), then the others in
    an order drawn from ``seed`` and the run id.
    """
    simulated = [r for r in records if r.valid and r.error is None]
    if size is None:
        return simulated
    best: dict[str, EvaluationRecord] = {}
    for record in simulated:
        current = best.get(record.task)
        if current is None or record.fitness > current.fitness:
            best[record.task] = record
    chosen = [best[task] for task in sorted(best)]
    rest = [r for r in simulated if all(r is not b for b in chosen)]
    run_hash = int.from_bytes(hashlib.blake2b(run_id.encode(), digest_size=8).digest(), "big")
    order = np.random.default_rng([int(seed), run_hash]).permutation(len(rest))
    return (chosen + [rest[i] for i in order])[: max(0, size)]


def _same(recorded: float, replayed: float, rtol: float) -> bool:
    if rtol == 0.0:
        return recorded == replayed
    return math.isclose(recorded, replayed, rel_tol=rtol, abs_tol=0.0)


def _same_artifact(name: str, recorded: bytes, replayed: bytes) -> bool:
    """Equal content; ``.npz`` archives compare their arrays (their zip headers carry times)."""
    if recorded == replayed:
        return True
    if not name.endswith(".npz"):
        return False
    try:
        with np.load(io.BytesIO(recorded), allow_pickle=False) as a, np.load(io.BytesIO(replayed), allow_pickle=False) as b:
            return sorted(a.files) == sorted(b.files) and all(np.array_equal(a[k], b[k]) for k in a.files)
    except (OSError, ValueError):
        return False


def _installed_versions() -> dict[str, str]:
    versions = {"morphbench": morphbench.__version__}
    versions.update(machine()["packages"])
    return versions


def _recorded_versions(run: RunRecord) -> dict[str, str]:
    versions = {"morphbench": run.provenance.morphbench_version}
    versions.update(run.provenance.machine.get("packages", {}))
    return versions


def mismatch_causes(run: RunRecord, task: str) -> str:
    """Why a record of ``task`` in ``run`` may not reproduce here: what differs from its provenance."""
    causes = []
    if run.provenance.sim_version != SIM_VERSION:
        causes.append(f"simulator version {run.provenance.sim_version} recorded, {SIM_VERSION} installed")
    recorded_task = run.provenance.task_versions.get(task, "unknown")
    installed_task = getattr(_installed_task(task), "version", None)
    if installed_task is not None and recorded_task != installed_task:
        causes.append(f"task {task} version {recorded_task} recorded, {installed_task} installed")
    recorded, installed = _recorded_versions(run), _installed_versions()
    packages = [
        f"{name} {recorded[name]} recorded, {installed.get(name, 'none')} installed"
        for name in sorted(recorded)
        if recorded[name] != installed.get(name)
    ]
    if packages:
        causes.append("package versions: " + "; ".join(packages))
    here = git_revision()
    if "unknown" not in (run.provenance.git_revision, here) and run.provenance.git_revision != here:
        causes.append(f"source revision {run.provenance.git_revision} recorded, {here} installed")
    causes += _machine_causes(run.provenance.machine, machine(), run.spec.protocol)
    if not causes:
        return "real mismatch: same versions and platform, the record does not reproduce"
    return "possible causes: " + "; ".join(causes)


def cross_cpu_rtol(protocol: str) -> float | None:
    """The installed ``protocol``'s :attr:`~morphbench.protocols.base.Protocol.cross_cpu_rtol`;
    ``None`` when it declares none, is not installed, or the run has no protocol (a synthetic
    task's arithmetic was never measured across CPUs)."""
    if protocol == NO_PROTOCOL:
        return None
    try:
        return PROTOCOLS.get(protocol).cross_cpu_rtol
    except RegistryError:
        return None


def _machine_causes(recorded: Mapping[str, Any], here: Mapping[str, Any], protocol: str) -> list[str]:
    """How the recording machine's floating point may differ from this one's
    (:func:`_another_cpu`), with what that means for ``protocol``'s records."""
    tolerance = cross_cpu_rtol(protocol)
    if tolerance is None:
        hint = (f"{protocol} records reproduce only on the kind of CPU they were made on, as its search carries "
                "a last-digit difference on (docs/verify.md)")
    else:
        hint = f"floating point may differ in the last digits: --rtol {tolerance:g} accepts another CPU's"
    elsewhere = _another_cpu(recorded, here)
    return [f"{elsewhere}, {hint}"] if elsewhere else []


def _another_cpu(recorded: Mapping[str, Any], here: Mapping[str, Any]) -> str | None:
    """How the recording machine's floating point may differ from this one's, or ``None``: the
    kernels recorded from morphbench 0.2 on (:func:`morphbench.harness.floating_point_kernels`),
    else the processor and operating system."""
    kernels = [
        f"{name} {'+'.join(recorded[name]) or 'none'} recorded, {'+'.join(here[name]) or 'none'} here"
        for name in ("simd", "blas")
        if name in recorded and list(recorded[name]) != list(here[name])
    ]
    if kernels:
        return f"another CPU's kernels ({'; '.join(kernels)})"
    if (recorded.get("machine"), recorded.get("platform")) != (here["machine"], here["platform"]):
        return f"recorded on {recorded.get('machine')} {recorded.get('platform')}"
    return None


def _job_settings(run: RunRecord) -> tuple[Protocol | None, tuple[tuple[str, Any], ...]]:
    """The run's protocol and the parameters its evaluations ran with, as the harness sets them.

    Without the run's optimizer installed its protocol options are unknown: the run's
    parameters are used (an option changes what an evaluation keeps, never its fitness).
    """
    try:
        params = job_protocol_params(run.spec)
    except (RegistryError, ParameterError):
        params = dict(run.spec.protocol_params)
    protocol = None
    if run.spec.protocol != NO_PROTOCOL:
        try:
            protocol = PROTOCOLS.get(run.spec.protocol)(**run.spec.protocol_params)
        except (RegistryError, ParameterError):
            protocol = None
    return protocol, tuple(sorted(params.items()))


def _unchecked_reason(run: RunRecord, task: str) -> str | None:
    """Why records of ``task`` in ``run`` cannot be evaluated here, or ``None``."""
    spec = _installed_task(task)
    if spec is None:
        return f"task {task} is not installed"
    if not spec.uses_protocol:
        return None
    try:
        PROTOCOLS.get(run.spec.protocol)(**run.spec.protocol_params)
    except RegistryError:
        return f"protocol {run.spec.protocol} is not installed"
    except ParameterError as error:
        return f"the installed protocol refuses the run's parameters: {error}"
    return None


@dataclass
class _Pending:
    """A sampled record waiting for its re-evaluation."""

    verification: RunVerification
    check: RecordCheck
    info: dict[str, Any]
    artifacts: dict[str, bytes]


def _differing_info(recorded: Mapping[str, Any], replayed: Mapping[str, Any]) -> list[str]:
    """Keys whose values differ once both are JSON data (the record went through JSON)."""
    replayed = json.loads(canonical_json(dict(replayed)))
    return sorted(key for key in set(recorded) | set(replayed) if recorded.get(key) != replayed.get(key))


def _compare(pending: _Pending, outcome: JobOutcome, rtol: float) -> None:
    check, run = pending.check, pending.verification.run
    check.seconds = outcome.seconds
    if outcome.error is not None or outcome.fitness is None:
        last = (outcome.error or "no fitness").strip().splitlines()[-1]
        check.reproduced, check.reason = False, f"the re-evaluation failed: {last}"
        return
    check.replayed = float(outcome.fitness)
    reasons = []
    if not _same(check.recorded, check.replayed, rtol):
        reasons.append(mismatch_causes(run, check.task))
    elif rtol == 0.0:
        keys = _differing_info(pending.info, outcome.info)
        if keys:
            reasons.append(f"recorded info differs in {', '.join(keys)}")
    for name, data in sorted(outcome.artifacts.items()):
        if name not in pending.artifacts:
            reasons.append(f"missing artifact {name}")
        elif not _same_artifact(name, pending.artifacts[name], data):
            reasons.append(f"artifact {name} differs")
    check.reproduced = not reasons
    check.reason = "; ".join(reasons) or None


def _artifacts(store: RunStore, run_id: str, record: EvaluationRecord) -> dict[str, bytes]:
    names = store.artifact_names(run_id, record.task, record.design)
    return {name: store.artifact(run_id, record.task, record.design, name) or b"" for name in names}


def replay_run(path: str, run_id: str) -> tuple[list[str], list[str]]:
    """:func:`optimizer_problems` of one run of the store at ``path``, opened here: what a
    replay process runs (module-level, so that a spawned process can import it)."""
    with ReplayStore(path) as store:
        run = store.run(run_id)
        if run is None:
            raise StoreError(f"{path}: run {run_id} vanished while it was verified")
        return optimizer_problems(store, run, store.evaluations(run_id))


def _replay_target(target: tuple[int, str, str]) -> tuple[int, tuple[list[str], list[str]]]:
    """(position, :func:`replay_run` of the store and run) for a replay process."""
    position, path, run_id = target
    return position, replay_run(path, run_id)


def _replays(targets: Sequence[tuple[Path, str]], workers: int) -> Iterator[tuple[int, tuple[list[str], list[str]]]]:
    """(position in ``targets``, :func:`replay_run` of it) for every (store, run id), in this
    process when ``workers`` is 1, else in that many spawned processes, as each ends. The
    processes are terminated when the caller stops early (Ctrl-C, SIGTERM): a replay in one
    can take as long as its run's optimizer did."""
    if workers <= 1 or len(targets) <= 1:
        for position, (path, run_id) in enumerate(targets):
            yield position, replay_run(str(path), run_id)
        return
    context = multiprocessing.get_context("spawn")
    with context.Pool(min(workers, len(targets))) as pool:  # leaving the block terminates the processes
        yield from pool.imap_unordered(
            _replay_target, [(position, str(path), run_id) for position, (path, run_id) in enumerate(targets)]
        )


def verdict_conditions(
    run: RunRecord, sample: int | None, seed: int, rtol: float, replay_optimizers: bool
) -> dict[str, Any]:
    """What a run's verdict depends on besides its records: the options of the sample and of the
    comparison, and what of this installation decides an evaluation and a replay (morphbench's and
    the key packages' versions, the simulator's, the run's tasks' and optimizer's, where they are
    installed; the processor architecture, the operating system and its C library, whose
    mathematical functions numpy's float64 ``sin`` calls, and the floating-point kernels). A
    ledger's verdict is reused only under equal conditions (:mod:`morphbench.ledger`). Neither
    the git revision nor the kernel's release is among them: as for a resumed run, a version
    stands for its behaviour, and the kernel does no arithmetic of an evaluation."""
    here = machine()
    try:
        optimizer_version: str | None = provenance(run.spec.optimizer).optimizer_version
    except RegistryError:
        optimizer_version = None
    return {
        "sample": "all" if sample is None else int(sample), "seed": int(seed), "rtol": float(rtol),
        "replay": bool(replay_optimizers), "versions": _installed_versions(), "sim_version": SIM_VERSION,
        "task_versions": {task: getattr(_installed_task(task), "version", None) for task in run.spec.tasks},
        "optimizer_version": optimizer_version,
        "platform": {"machine": here.get("machine"), "system": platform.system(), "libc": "-".join(platform.libc_ver()),
                     "simd": here.get("simd"), "blas": here.get("blas")},
    }


@dataclass
class _Open:
    """A run whose checks are under way: its conditions and digest (with a ledger), and how many
    of its checks (re-evaluations, the replay) have not ended."""

    verification: RunVerification
    outstanding: int = 0
    conditions: dict[str, Any] | None = None
    digest: str | None = None


def verify_stores(
    paths: Sequence[Path],
    executor: Executor,
    sample: int | None = DEFAULT_SAMPLE,
    rtol: float = 0.0,
    seed: int = DEFAULT_SEED,
    replay_optimizers: bool = True,
    run_ids: Collection[str] | None = None,
    replay_workers: int = 1,
    ledger: VerificationLedger | None = None,
    on_verdict: Callable[[RunVerification], None] | None = None,
) -> list[RunVerification]:
    """Check every run of every store (see the module docstring).

    The sampled records of every run are evaluated again first, then the optimizers replayed; a
    run's verdict is final when its last check ends, and is then added to ``ledger`` and handed
    to ``on_verdict``.

    Args:
        paths: run store files (opened read-only).
        executor: where the sampled records are evaluated again.
        sample: records re-evaluated per run; ``None`` for all of them.
        rtol: relative tolerance of the fitness comparison (0: bit-identical).
        seed: seed of the sample.
        replay_optimizers: replay each run's optimizer against its records.
        run_ids: check only these runs (``None``: every run).
        replay_workers: processes the optimizers are replayed in, one run each at a time (1: in
            this process). A replay redoes the optimizer's own work (a VAE's training, a GP's
            fits, surrogate rollouts), which for some optimizers outweighs the re-simulation.
        ledger: where each run's verdict is kept as it becomes final; a run it holds a verdict
            for, with the same records (:meth:`~morphbench.store.RunStore.run_digest`) and
            :func:`verdict_conditions`, is not checked again but takes that verdict
            (``from_ledger``).
        on_verdict: called with each run's verification when its verdict is final (a verdict
            from the ledger too), for progress.

    Raises:
        StoreError: a store cannot be read.
        LedgerError: a verdict in ``ledger`` is malformed.
        OSError: ``ledger`` cannot be written.
    """
    verifications: list[RunVerification] = []
    opened: list[_Open] = []
    pending: list[tuple[_Open, _Pending]] = []
    jobs: list[EvaluationJob] = []
    replays: list[tuple[Path, str]] = []
    replayed: list[_Open] = []

    def ended(entry: _Open) -> None:
        entry.outstanding -= 1
        if entry.outstanding == 0:
            final(entry)

    def final(entry: _Open) -> None:
        if ledger is not None and entry.digest is not None and entry.conditions is not None:
            ledger.add(entry.verification.run.run_id, entry.digest, entry.conditions, entry.verification.verdict(),
                       git_revision())
        if on_verdict is not None:
            on_verdict(entry.verification)

    for path in paths:
        with ReplayStore(path) as store:
            for run in store.runs():
                if run_ids is not None and run.run_id not in run_ids:
                    continue
                verification = RunVerification(Path(path), run)
                verifications.append(verification)
                entry = _Open(verification)
                if ledger is not None:
                    entry.conditions = verdict_conditions(run, sample, seed, rtol, replay_optimizers)
                    entry.digest = store.run_digest(run.run_id)
                    kept = ledger.entry(run.run_id, entry.digest, entry.conditions)
                    if kept is not None:
                        try:
                            verification.restore(kept["verdict"])
                        except ValueError as error:
                            raise LedgerError(f"{ledger.path}: the verdict of run {run.run_id} is malformed ({error}); "
                                              f"remove its line to verify the run again") from None
                        if on_verdict is not None:
                            on_verdict(verification)
                        continue
                opened.append(entry)
                records = store.evaluations(run.run_id)
                verification.problems += rule_problems(run, records)
                verification.problems += provenance_problems(run)
                if replay_optimizers:
                    replays.append((Path(path), run.run_id))
                    replayed.append(entry)
                    entry.outstanding += 1
                settings = _job_settings(run)
                for record in sample_records(run.run_id, records, sample, seed):
                    check = RecordCheck(record.task, record.design, record.fitness)
                    verification.checks.append(check)
                    check.reason = _unchecked_reason(run, record.task)
                    if check.reason is None:
                        pending.append((entry, _Pending(verification, check, record.info,
                                                        _artifacts(store, run.run_id, record))))
                        jobs.append(evaluation_job(run.spec, record.task, record.design, *settings))
                        entry.outstanding += 1
    for entry in opened:
        if entry.outstanding == 0:
            final(entry)
    for position, outcome in executor.run(jobs) if jobs else ():
        entry, waiting = pending[position]
        _compare(waiting, outcome, rtol)
        ended(entry)
    for position, (problems, notes) in _replays(replays, replay_workers):
        replayed[position].verification.problems += problems
        replayed[position].verification.notes += notes
        ended(replayed[position])
    return verifications


def statuses(verifications: Sequence[RunVerification]) -> dict[str, VerificationStatus]:
    """run id -> ``verified`` | ``unverified`` | ``failed`` (a run in several stores: its worst, the
    statuses ranking from best to worst in :class:`VerificationStatus`'s order)."""
    order = list(VerificationStatus)
    result: dict[str, VerificationStatus] = {}
    for verification in verifications:
        run_id, status = verification.run.run_id, verification.status
        if run_id not in result or order.index(status) > order.index(result[run_id]):
            result[run_id] = status
    return result


def verification_statuses(paths: Sequence[Path], sample: int, workers: int | None = None) -> dict[str, VerificationStatus]:
    """run id -> status after verifying ``sample`` records per run on local worker processes.

    What ``bench report`` and ``bench leaderboard`` run for ``--verify N`` before publishing.

    Raises:
        ValueError: ``sample`` is negative.
        StoreError: a store cannot be read.
    """
    if sample < 0:
        raise ValueError(f"--verify must be >= 0, got {sample}")
    with make_executor("process", workers) as executor:
        return statuses(verify_stores(paths, executor, sample, replay_workers=executor.workers))


def describe_statuses(verification: Mapping[str, VerificationStatus]) -> str:
    """One line: how many runs are verified, unverified and failed, naming the ones not verified."""
    counts = ", ".join(f"{sum(s == status for s in verification.values())} {status}" for status in VerificationStatus)
    named = "; ".join(f"{run_id} {status}" for run_id, status in sorted(verification.items())
                      if status != VerificationStatus.VERIFIED)
    return f"verification of {len(verification)} run(s): {counts}" + (f" ({named})" if named else "")


# the command -----------------------------------------------------------------------------------


def format_report(verifications: Sequence[RunVerification]) -> list[str]:
    """The lines ``bench verify`` prints: one per run, one per finding, a total."""
    lines = []
    for v in verifications:
        checked, reproduced, differing = v.counts()
        unchecked = len(v.checks) - checked
        extra = f", unchecked {unchecked}" if unchecked else ""
        lines.append(
            f"{v.store} run {v.run.run_id} ({v.run.spec.label()}, {v.run.spec.protocol}): checked {checked}, reproduced {reproduced}, "
            f"differing {differing}{extra}; {len(v.problems)} problem(s): {v.status}"
        )
        for check in v.checks:
            if check.reproduced is False:
                replayed = "none" if check.replayed is None else repr(check.replayed)
                lines.append(
                    f"  DIFFERS run {v.run.run_id} {check.task} design {check.design}: recorded {check.recorded!r}, "
                    f"replayed {replayed} ({check.reason})"
                )
            elif check.reproduced is None:
                lines.append(f"  UNCHECKED run {v.run.run_id} {check.task} design {check.design}: {check.reason}")
        lines += [f"  PROBLEM run {v.run.run_id}: {problem}" for problem in v.problems]
        lines += [f"  note: {note}" for note in dict.fromkeys(v.notes)]
    counts = {status: sum(v.status == status for v in verifications) for status in VerificationStatus}
    kept = sum(v.from_ledger for v in verifications)
    lines.append(
        f"{len(verifications)} run(s): " + ", ".join(f"{counts[status]} {status}" for status in VerificationStatus)
        + (f"; {kept} of them from the ledger, verified before on the same records with the same options and "
           "versions" if kept else "")
    )
    drifts = _cross_cpu_drifts(verifications)
    if drifts and all(tolerance is not None and drift <= tolerance for drift, tolerance in drifts):
        largest = max(drift for drift, _ in drifts)
        accepting = max(tolerance for _, tolerance in drifts if tolerance is not None)
        lines.append(
            f"note: every differing fitness is within a relative {largest:.1e} of its record, the size of the "
            f"floating-point differences between CPUs for its protocol (docs/verify.md); --rtol {accepting:g} "
            "accepts them"
        )
    return lines


def _cross_cpu_drifts(verifications: Sequence[RunVerification]) -> list[tuple[float, float | None]]:
    """(relative difference from its record, its protocol's cross-CPU tolerance) of every
    re-evaluated fitness that did not reproduce."""
    return [
        (abs(check.recorded - check.replayed) / max(abs(check.recorded), abs(check.replayed)),
         cross_cpu_rtol(v.run.spec.protocol))
        for v in verifications for check in v.checks
        if check.reproduced is False and check.replayed is not None and check.recorded != check.replayed
    ]


def register_command(subparsers: Any) -> None:
    """Add ``verify`` to the ``bench`` sub-command parsers; its ``func`` returns an exit code."""
    verify = subparsers.add_parser(
        "verify", help="check run stores against the rules and re-simulate a sample of their records",
        description="Check each run's records against the benchmark's rules, replay its optimizer against them "
                    "and evaluate a seeded sample of them again; exit 0 only when every run is verified.",
    )
    verify.add_argument("--store", nargs="+", default=[], type=Path, metavar="PATH",
                        help="run store files (required unless --reference)")
    verify.add_argument("--reference", action="store_true",
                        help="verify the reference shipped with morphbench (with the stores given, if any)")
    verify.add_argument("--run", nargs="+", default=None, metavar="ID",
                        help="verify only these runs (run ids) of the stores")
    amount = verify.add_mutually_exclusive_group()
    amount.add_argument("--sample", type=int, default=DEFAULT_SAMPLE, metavar="N",
                        help=f"records re-evaluated per run, each task's best first (default {DEFAULT_SAMPLE})")
    amount.add_argument("--all", action="store_true", help="re-evaluate every simulated record")
    verify.add_argument("--rtol", type=float, default=0.0, metavar="R",
                        help="relative tolerance of the fitness comparison (default 0: bit-identical; "
                             "for stores made on other CPUs, see docs/verify.md)")
    verify.add_argument("--seed", type=int, default=DEFAULT_SEED, metavar="S", help=f"seed of the sample (default {DEFAULT_SEED})")
    verify.add_argument("--workers", type=int, default=None, metavar="N",
                        help="worker processes for the re-simulation, and local processes for the optimizers' replays "
                             "(default: all cores)")
    verify.add_argument("--executor", default="process", metavar="process|inline|ray[:ADDRESS]")
    verify.add_argument("--no-replay", action="store_true", help="do not replay the optimizers against the records")
    verify.add_argument("--ledger", type=Path, default=None, metavar="PATH",
                        help="keep each run's verdict in PATH as it ends, and take the verdicts PATH already holds "
                             "for the same records, options and versions: a long verification resumes")
    verify.set_defaults(func=verify_command)


def verify_command(args: argparse.Namespace) -> int:
    """Run ``bench verify``; returns 0 when every run is verified, 1 otherwise, 2 on bad input,
    130 or 143 when Ctrl-C or SIGTERM stopped it (the verdicts already kept stay in the ledger)."""
    if args.sample < 0:
        return _usage(f"--sample must be >= 0, got {args.sample}")
    if not (args.rtol >= 0.0 and math.isfinite(args.rtol)):
        return _usage(f"--rtol must be a finite number >= 0, got {args.rtol}")
    paths = list(args.store)
    if args.reference:
        try:
            paths.append(reference_store()[0])
        except StoreError as error:
            return _usage(str(error))
    if not paths:
        return _usage("give the run stores to verify with --store PATH [PATH ...], or --reference for the reference "
                      "shipped with morphbench")
    ledger = None
    if args.ledger is not None:
        from morphbench.cli import writable_problem  # the command line imports this module

        problem = writable_problem(args.ledger)
        if problem:
            return _usage(f"--ledger {args.ledger}: {problem}; choose a writable --ledger PATH")
        try:
            ledger = VerificationLedger(args.ledger)
        except LedgerError as error:
            return _usage(str(error))
    try:
        executor = make_executor(args.executor, args.workers)
    except (ValueError, ImportError) as error:
        return _usage(str(error))
    progress = _Progress()
    try:
        with executor, stops_raise():
            verifications = verify_stores(
                paths, executor, None if args.all else args.sample, args.rtol, args.seed, not args.no_replay, args.run,
                replay_workers=_replay_workers(args.executor, args.workers), ledger=ledger, on_verdict=progress,
            )
    except (StoreError, LedgerError) as error:
        return _usage(str(error))
    except KeyboardInterrupt as stop:
        ignore_further_stops()
        kept = (f"{ledger.added} run verdict(s) added to {args.ledger}, which keeps {len(ledger)}; resume with: "
                f"bench {shlex.join(args.argv)}" if ledger is not None
                else "no verdict is kept; give --ledger PATH to keep each run's verdict as it ends and resume")
        print(f"bench verify: {stopped_how(stop)}; {kept}", file=sys.stderr)
        return exit_status(stop)
    if args.run is not None:
        unknown = sorted(set(args.run) - {v.run.run_id for v in verifications})
        if unknown:
            return _usage(f"--run {' '.join(unknown)}: no such run in {', '.join(map(str, paths))}")
    for line in format_report(verifications):
        print(line)
    return EXIT_OK if all(v.status == VerificationStatus.VERIFIED for v in verifications) else EXIT_FAILED


class _Progress:
    """``bench verify``'s progress on stderr: one line per run whose verdict is final."""

    def __init__(self) -> None:
        self.ended = 0

    def __call__(self, verification: RunVerification) -> None:
        self.ended += 1
        source = "from the ledger" if verification.from_ledger else "checked"
        print(f"bench verify: run {verification.run.run_id} ({verification.run.spec.label()}): {verification.status}, "
              f"{source} ({self.ended} run(s) ended)", file=sys.stderr, flush=True)


def _replay_workers(executor: str, workers: int | None) -> int:
    """Processes for the optimizers' replays: none apart for ``inline``, else ``--workers`` or
    every core of this machine (replays run here, whatever the executor of the records)."""
    if executor == "inline":
        return 1
    return workers or os.cpu_count() or 1


def _usage(message: str) -> int:
    print(f"bench verify: {message}", file=sys.stderr)
    return EXIT_USAGE
