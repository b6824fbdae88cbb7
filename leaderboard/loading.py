"""Reading run stores for the leaderboard: validation of untrusted stores and merging.

Run stores come from strangers, so everything read here is checked before it is used:
:class:`morphbench.store.RunStore` checks the tables, columns and schema version; this module
adds what a hostile or damaged file could still hold (texts of any size or type, fitness that is
not a finite number, designs of the wrong length or with characters other than the material
digits, evaluations of unknown runs or tasks, indices outside the budget, run ids that are not
the hash of their spec). A store that fails any check is refused with :class:`StoreError`
naming the file, the run and the problem. Nothing is ever unpickled or evaluated: the
evaluations are read with one read-only SQL query against the documented schema (the store
module offers no bulk read); of the ``info`` text only the integer ``env_steps`` is extracted
(by SQLite's JSON functions, checked to be a non-negative integer) and the ``error`` text is
never loaded. The runs' simulator and task versions and surrogate steps (store schema 2) are
checked like every other field; a task a run did not record a version for has version
``unknown``. A store of an older schema is refused by :class:`RunStore` with the command that
upgrades it.

The runs' diagnostics (what an optimizer reported per generation through
:meth:`morphbench.api.Optimizer.record`, table ``diagnostics``) are optional extras, so a bad
one never refuses a store: rows that are not a JSON object of at most
:data:`MAX_DIAGNOSTIC_CHARS` characters, that name a task the run does not have or a generation
that is not a non-negative integer, keys that are not names, values that are not finite numbers
(``null`` is a missing point) and anything beyond :data:`MAX_DIAGNOSTIC_ROWS` rows or
:data:`MAX_DIAGNOSTIC_KEYS` keys of a run are skipped, each kind with one note on the run
(:attr:`Run.notes`). A store without the table has no diagnostics.

Several stores merge into one :class:`Dataset` keyed by run id (the hash of the run's spec):
the same run found twice is kept once when one copy's evaluations are all in the other (a run
copied from a machine before it finished is a prefix of the finished one), and a run whose
copies disagree raises :class:`MergeConflictError` naming both stores and the run.
"""

from __future__ import annotations

import json
import math
import os
import re
import sqlite3
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morphbench.core import MAX_SHAPE
from morphbench.store import RUN_WIDE, RunRecord, RunStatus, RunStore, StoreError, canonical_json

MAX_NAME_CHARS = 100
"""Longest optimizer, task or protocol name accepted: names are shown in tables and file names."""
MAX_TEXT_CHARS = 100_000
"""Longest text accepted in any run field (parameters, machine description, reason)."""
MAX_CELLS = MAX_SHAPE[0] * MAX_SHAPE[1]
"""Largest design (rows x cols) accepted: that of morphbench.core.MAX_SHAPE, the largest `bench run` makes."""
MAX_BUDGET = 10_000_000
"""Largest per-task budget accepted; larger values are taken as a damaged store."""

UNKNOWN_VERSION = "unknown"
"""The simulator or task version of a run whose store does not record it (schema 1): never equal to a
recorded version, so such runs are never ranked with runs of a known version."""

MAX_DIAGNOSTIC_CHARS = 20_000
"""Longest diagnostics row (one generation and task) read; a genuine one holds a few dozen numbers."""
MAX_DIAGNOSTIC_ROWS = 200_000
"""Most diagnostics rows read per run (a run of budget 10 000 with one design per generation on six
tasks has 70 000); the rest are skipped with a note."""
MAX_DIAGNOSTIC_KEYS = 48
"""Most distinct diagnostic keys kept per run (each is a panel of a figure); the rest are skipped with a note."""

_CONTROL = re.compile(r"[\x00-\x1f\x7f]")
_RUN_ID = re.compile(r"^[0-9a-f]{16}$")
_DIGIT_ZERO = ord("0")


class MergeConflictError(StoreError):
    """Two stores hold the same run (same run id) with records that disagree."""


@dataclass(frozen=True, order=True)
class ComparisonKey:
    """What makes runs comparable: the same protocol with the same parameters, budget, design shape
    and simulator version.

    Runs with different keys are never ranked together. Task versions are told apart within a key:
    a task recorded with two versions is two columns (see :func:`task_columns`). Keys sort by
    their fields in this order.

    Attributes:
        protocol: protocol registry name (``"none"`` for tasks without one).
        protocol_params: the protocol's parameters as canonical JSON.
        budget: distinct evaluations per task.
        design_shape: ``(rows, cols)`` of the design space.
        sim_version: the simulator version the runs recorded (:data:`UNKNOWN_VERSION` when the
            store does not record it).
    """

    protocol: str
    protocol_params: str
    budget: int
    design_shape: tuple[int, int]
    sim_version: str = UNKNOWN_VERSION

    def label(self) -> str:
        """Human label, e.g. ``sine-es (steps 100), budget 1000, design 5x5, simulator 1``."""
        rows, cols = self.design_shape
        return (f"{self.protocol}{self.params_text()}, budget {self.budget}, design {rows}x{cols}, "
                f"simulator {self.sim_version}")

    def params_text(self) -> str:
        """The protocol's parameters as `` (name value, ...)``, or ``""`` without any."""
        text = parameters_text(self.protocol_params)
        return f" ({text})" if text else ""

    @property
    def n_cells(self) -> int:
        """Cells per design."""
        return self.design_shape[0] * self.design_shape[1]


def comparison_key(record: RunRecord) -> ComparisonKey:
    """The comparison key of a run's record (what :attr:`Run.key` is)."""
    spec = record.spec
    return ComparisonKey(spec.protocol, canonical_json(spec.protocol_params), spec.budget, spec.design_shape,
                         record.provenance.sim_version or UNKNOWN_VERSION)


def run_method(record: RunRecord, source: str = "") -> Method:
    """The method of a run's record (what :attr:`Run.method` is)."""
    spec = record.spec
    shared = tuple(sorted(spec.tasks)) if len(spec.tasks) > 1 else ()
    return Method(spec.optimizer, canonical_json(spec.optimizer_params), shared, source)


def parameters_text(canonical: str) -> str:
    """Parameters (canonical JSON of an object) for captions: ``period 8, wavelength 1``; ``""`` for none."""
    params = json.loads(canonical)
    return ", ".join(f"{name} {_value_text(value)}" for name, value in params.items())


def _value_text(value: object) -> str:
    """A parameter value for captions: numbers and words bare, anything else as compact JSON."""
    if isinstance(value, bool) or value is None or isinstance(value, (list, dict)):
        return canonical_json(value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


@dataclass(frozen=True)
class Method:
    """One optimizer with one parameter setting and task sharing: what the leaderboard ranks.

    Attributes:
        optimizer: optimizer registry name.
        params: the optimizer's parameters as canonical JSON.
        shared_tasks: the tasks one instance served together (a multitask run over several
            tasks), or ``()`` for a run over one task. A multitask optimizer run on one task
            alone (the single-task ablation) is thus a different method from the same optimizer
            sharing six tasks, and the leaderboard shows what sharing buys.
        source: where the runs come from when that is not the user's own stores: ``""`` for
            the stores given, e.g. ``"reference 0.2.0"`` for the reference shipped with
            morphbench (:mod:`morphbench.leaderboard.reference_table`). Tables label such a
            method with it, so a reader sees which rows were not run by the user.
    """

    optimizer: str
    params: str
    shared_tasks: tuple[str, ...] = ()
    source: str = ""


@dataclass
class TaskEvaluations:
    """The evaluations of one task in one run, ordered by charge index.

    Attributes:
        index: ``(n,)`` int64, 0-based charge order (strictly increasing, below the budget).
        generation: ``(n,)`` int64 ask/tell round.
        fitness: ``(n,)`` float64, finite.
        valid: ``(n,)`` bool, False for designs that were not simulated.
        failed: ``(n,)`` bool, True when the evaluation recorded an error.
        seconds: ``(n,)`` float64 wall time of each evaluation.
        designs: ``(n, cells)`` uint8 material ids, row-major (the store's digits).
        env_steps: ``(n,)`` int64 environment steps the evaluation simulated (its
            ``info["env_steps"]``), -1 where the record does not say.
    """

    index: np.ndarray
    generation: np.ndarray
    fitness: np.ndarray
    valid: np.ndarray
    failed: np.ndarray
    seconds: np.ndarray
    designs: np.ndarray
    env_steps: np.ndarray

    def __len__(self) -> int:
        return int(self.index.shape[0])

    def same_records(self, other: TaskEvaluations, upto: int) -> bool:
        """True when the first ``upto`` evaluations of both agree (seconds aside: wall time varies)."""
        return bool(
            np.array_equal(self.index[:upto], other.index[:upto])
            and np.array_equal(self.generation[:upto], other.generation[:upto])
            and np.array_equal(self.fitness[:upto], other.fitness[:upto])
            and np.array_equal(self.valid[:upto], other.valid[:upto])
            and np.array_equal(self.failed[:upto], other.failed[:upto])
            and np.array_equal(self.designs[:upto], other.designs[:upto])
        )


@dataclass(frozen=True)
class DiagnosticSeries:
    """One diagnostic key of one run (and task) over generations.

    Attributes:
        generations: ``(n,)`` int64 generations that reported the key, increasing.
        values: ``(n,)`` float64 reported values (NaN where the report was ``null``).
    """

    generations: np.ndarray
    values: np.ndarray


@dataclass
class Run:
    """A run with its evaluations, as read from one store.

    Attributes:
        record: the run's row (spec, provenance, status).
        store: the file it was read from.
        tasks: evaluations per task name (tasks without any evaluation are absent).
        diagnostics: task name (``None``: the whole run) -> diagnostic key -> its series; the
            numeric keys its optimizer reported (empty when it reported none).
        notes: what reading the run's diagnostics skipped, one sentence per kind of problem.
        source: ``""`` for a run of the stores given, else where it comes from (its method's
            :attr:`Method.source`).
    """

    record: RunRecord
    store: Path
    tasks: dict[str, TaskEvaluations]
    diagnostics: dict[str | None, dict[str, DiagnosticSeries]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    source: str = ""

    @property
    def sim_version(self) -> str:
        """The simulator version the run recorded (:data:`UNKNOWN_VERSION` when it did not)."""
        return self.record.provenance.sim_version or UNKNOWN_VERSION

    def task_version(self, task: str) -> str:
        """The version of ``task`` the run recorded (:data:`UNKNOWN_VERSION` when it did not)."""
        return self.record.provenance.task_versions.get(task, UNKNOWN_VERSION)

    @property
    def surrogate_steps(self) -> int | None:
        """Environment steps the run's optimizer spent outside its evaluations (``None``: not recorded)."""
        return self.record.surrogate_steps

    @property
    def run_id(self) -> str:
        """The run id (hash of the spec)."""
        return self.record.run_id

    @property
    def key(self) -> ComparisonKey:
        """The run's comparison key."""
        return comparison_key(self.record)

    @property
    def method(self) -> Method:
        """The optimizer, its parameters, the tasks it shared and where the run comes from."""
        return run_method(self.record, self.source)

    @property
    def n_evaluations(self) -> int:
        """Recorded evaluations over all tasks."""
        return sum(len(e) for e in self.tasks.values())


@dataclass
class ExcludedRun:
    """A run read but left out of the rankings, with the reason."""

    record: RunRecord
    store: Path
    why: str


@dataclass
class Dataset:
    """The merged runs of one or more stores.

    Attributes:
        stores: the files read, in order.
        runs: runs that enter the leaderboard, one per run id: the complete ones
            (:meth:`RunStatus.is_complete <morphbench.store.RunStatus.is_complete>`: finished, or
            stalled, its optimizer having proposed nothing new, so its best is final).
        excluded: runs read but not ranked (still running or failed), one per run id.
        remarks: what whoever assembled the dataset wants every reader to know (e.g. which rows
            come from the shipped reference), shown first among the :attr:`notes`.
    """

    stores: list[Path]
    runs: list[Run] = field(default_factory=list)
    excluded: list[ExcludedRun] = field(default_factory=list)
    remarks: list[str] = field(default_factory=list)

    def keys(self) -> list[ComparisonKey]:
        """The comparison keys present, in a stable order."""
        return sorted({run.key for run in self.runs})

    def runs_of(self, key: ComparisonKey) -> list[Run]:
        """The runs with this comparison key."""
        return [run for run in self.runs if run.key == key]

    @property
    def notes(self) -> list[str]:
        """The remarks, then what reading the ranked runs skipped (malformed diagnostics), one sentence each."""
        return [*self.remarks, *(note for run in self.runs for note in run.notes)]


def load_stores(paths: Sequence[str | os.PathLike[str]]) -> Dataset:
    """Read, check and merge run stores.

    Args:
        paths: store files; at least one.

    Returns:
        The merged dataset.

    Raises:
        StoreError: a file is missing, not a morphbench store, or holds malformed records.
        MergeConflictError: two stores hold the same run with different records.
    """
    if not paths:
        raise StoreError("no store given")
    merged: dict[str, Run] = {}
    for path in paths:
        for run in read_store(path):
            known = merged.get(run.run_id)
            merged[run.run_id] = run if known is None else merge_copies(known, run)
    dataset = Dataset(stores=[Path(p) for p in paths])
    for run in merged.values():
        if run.record.status.is_complete():
            dataset.runs.append(run)
        else:
            why = f"status {run.record.status}" + (f": {run.record.reason}" if run.record.reason else "")
            dataset.excluded.append(ExcludedRun(run.record, run.store, why))
    return dataset


def read_store(path: str | os.PathLike[str]) -> list[Run]:
    """Read and check one store; every run with its evaluations.

    Raises:
        StoreError: the file is not a morphbench store or holds a malformed record; the message
            names the file, the run and the problem.
    """
    path = Path(path)
    with RunStore(path, readonly=True) as store:
        db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
        try:
            _check_run_texts(path, db)
            try:
                records = store.runs()
            except RecursionError as error:
                raise StoreError(f"{path}: malformed run (JSON nested too deeply)") from error
            for record in records:
                _check_run(path, record)
            by_id = {record.run_id: record for record in records}
            evaluations = _read_evaluations(path, db, by_id)
            diagnostics, notes = _read_diagnostics(path, db, by_id)
        except sqlite3.DatabaseError as error:
            raise StoreError(f"{path}: unreadable store ({error})") from error
        finally:
            db.close()
    return [Run(record, path, evaluations.get(record.run_id, {}), diagnostics.get(record.run_id, {}),
                notes.get(record.run_id, [])) for record in records]


def _check_run_texts(path: Path, db: sqlite3.Connection) -> None:
    """Refuse runs whose text fields are too long to be genuine, before they are parsed."""
    columns = ("run_id", "optimizer", "optimizer_params", "tasks", "protocol", "protocol_params", "design_shape",
               "optimizer_version", "morphbench_version", "git_revision", "machine", "status", "reason", "owner",
               "sim_version", "task_versions")
    for column in columns:
        row = db.execute(f"SELECT rowid FROM runs WHERE length({column}) > ? LIMIT 1", (MAX_TEXT_CHARS,)).fetchone()
        if row is not None:
            raise StoreError(f"{path}: a run has a {column} longer than {MAX_TEXT_CHARS} characters")
    numeric = ("seed", "budget", "generations", "rejected", "started_at", "updated_at")
    for column in numeric:
        row = db.execute(
            f"SELECT rowid FROM runs WHERE typeof({column}) NOT IN ('integer', 'real') LIMIT 1"
        ).fetchone()
        if row is not None:
            raise StoreError(f"{path}: a run has a {column} that is not a number")
    row = db.execute("SELECT rowid FROM runs WHERE typeof(surrogate_steps) != 'integer' OR surrogate_steps < 0 "
                     "LIMIT 1").fetchone()
    if row is not None:
        raise StoreError(f"{path}: a run has surrogate_steps that are not a non-negative integer")


def _check_name(path: Path, what: str, name: str, run_id: str) -> None:
    """Refuse a name that is empty, too long or holds control characters."""
    if not name or len(name) > MAX_NAME_CHARS or _CONTROL.search(name):
        shown = name[:40] + ("..." if len(name) > 40 else "")
        raise StoreError(
            f"{path}: run {run_id[:40]!r} has a malformed {what} name {shown!r} "
            f"(1 to {MAX_NAME_CHARS} printable characters)"
        )


def _check_run(path: Path, record: RunRecord) -> None:
    spec = record.spec
    if not _RUN_ID.match(record.run_id):
        raise StoreError(f"{path}: malformed run id {record.run_id[:40]!r} (16 hex digits expected)")
    if spec.run_id != record.run_id:
        raise StoreError(f"{path}: run {record.run_id} is not the hash of its spec (expected {spec.run_id})")
    _check_name(path, "optimizer", spec.optimizer, record.run_id)
    _check_name(path, "protocol", spec.protocol, record.run_id)
    if not spec.tasks:
        raise StoreError(f"{path}: run {record.run_id} has no task")
    for task in spec.tasks:
        _check_name(path, "task", task, record.run_id)
    if len(set(spec.tasks)) != len(spec.tasks):
        raise StoreError(f"{path}: run {record.run_id} names a task twice")
    rows_cols = spec.design_shape
    if len(rows_cols) != 2 or min(rows_cols) < 1 or rows_cols[0] * rows_cols[1] > MAX_CELLS:
        raise StoreError(f"{path}: run {record.run_id} has design shape {rows_cols}, expected two positive sizes "
                         f"of at most {MAX_CELLS} cells")
    if not 1 <= spec.budget <= MAX_BUDGET:
        raise StoreError(f"{path}: run {record.run_id} has budget {spec.budget}, expected 1..{MAX_BUDGET}")
    _check_version(path, record.run_id, "simulator", record.provenance.sim_version)
    for task, version_text in record.provenance.task_versions.items():
        if task not in spec.tasks:
            raise StoreError(f"{path}: run {record.run_id} task_versions names {task[:40]!r}, not a task of the run")
        _check_version(path, record.run_id, f"task {task!r}", version_text)


def _check_version(path: Path, run_id: str, what: str, text: str) -> None:
    """Refuse a version text that is empty, too long or holds control characters."""
    if not text or len(text) > MAX_NAME_CHARS or _CONTROL.search(text):
        raise StoreError(f"{path}: run {run_id} has a malformed {what} version {text[:40]!r} "
                         f"(1 to {MAX_NAME_CHARS} printable characters)")


_EVALUATION_PROBLEM = """
CASE
  WHEN typeof(run_id) != 'text' OR length(run_id) != 16 THEN 'its run id is not 16 characters of text'
  WHEN typeof(task) != 'text' OR length(task) > {name} THEN 'its task is not a name of at most {name} characters'
  WHEN typeof(idx) != 'integer' THEN 'its index is not an integer'
  WHEN typeof(generation) != 'integer' OR generation < 0 THEN 'its generation is not a non-negative integer'
  WHEN typeof(design) != 'text' OR length(design) > {cells} THEN 'its design is not text of at most {cells} digits'
  WHEN design GLOB '*[^0-4]*' THEN 'its design has characters other than the material digits 0-4'
  WHEN typeof(fitness) NOT IN ('integer', 'real') THEN 'its fitness is not a number'
  WHEN typeof(valid) != 'integer' OR valid NOT IN (0, 1) THEN 'its valid flag is not 0 or 1'
  WHEN typeof(seconds) NOT IN ('integer', 'real') THEN 'its seconds is not a number'
  WHEN typeof(info) != 'text' OR NOT json_valid(info) THEN 'its info is not JSON text'
  WHEN json_type(info) = 'object' AND json_type(info, '$.env_steps') IS NOT NULL
       AND (json_type(info, '$.env_steps') != 'integer' OR json_extract(info, '$.env_steps') < 0)
    THEN 'its info env_steps is not a non-negative integer'
END
""".format(name=MAX_NAME_CHARS, cells=MAX_CELLS)


def _read_evaluations(
    path: Path, db: sqlite3.Connection, runs: dict[str, RunRecord]
) -> dict[str, dict[str, TaskEvaluations]]:
    bad = db.execute(
        f"SELECT substr(CAST(run_id AS TEXT), 1, 40), substr(CAST(task AS TEXT), 1, 40), "
        f"substr(CAST(idx AS TEXT), 1, 20), {_EVALUATION_PROBLEM} AS problem FROM evaluations "
        f"WHERE problem IS NOT NULL LIMIT 1"
    ).fetchone()
    if bad is not None:
        raise StoreError(f"{path}: malformed evaluation {bad[1]!r}#{bad[2]} of run {bad[0]!r}: {bad[3]}")
    rows = db.execute(
        "SELECT run_id, task, idx, generation, design, fitness, valid, seconds, error IS NOT NULL, "
        "CASE WHEN json_type(info) = 'object' THEN json_extract(info, '$.env_steps') END "
        "FROM evaluations ORDER BY run_id, task, idx"
    ).fetchall()
    grouped: dict[tuple[str, str], list[tuple]] = {}
    for row in rows:
        grouped.setdefault((row[0], row[1]), []).append(row)
    result: dict[str, dict[str, TaskEvaluations]] = {}
    for (run_id, task), group in grouped.items():
        record = runs.get(run_id)
        if record is None:
            raise StoreError(f"{path}: evaluations of unknown run {run_id!r}")
        where = f"{path}: run {run_id} task {task!r}"
        if task not in record.spec.tasks:
            raise StoreError(f"{where}: the run's tasks are {', '.join(record.spec.tasks)}")
        result.setdefault(run_id, {})[task] = _task_evaluations(where, group, record)
    return result


def _task_evaluations(where: str, rows: list[tuple], record: RunRecord) -> TaskEvaluations:
    columns = list(zip(*rows))
    index = np.asarray(columns[2], dtype=np.int64)
    fitness = np.asarray(columns[5], dtype=np.float64)
    seconds = np.asarray(columns[7], dtype=np.float64)
    budget = record.spec.budget
    n_cells = record.spec.design_shape[0] * record.spec.design_shape[1]
    if index[0] < 0 or index[-1] >= budget or np.any(np.diff(index) <= 0):
        raise StoreError(f"{where}: evaluation indices must be distinct and in 0..{budget - 1}")
    if not np.isfinite(fitness).all():
        position = int(np.argmin(np.isfinite(fitness)))
        raise StoreError(f"{where}: evaluation #{index[position]} has fitness {fitness[position]}, not a finite number")
    if not (np.isfinite(seconds).all() and (seconds >= 0).all()):
        raise StoreError(f"{where}: an evaluation has seconds that are negative or not finite")
    designs: Iterable[str] = columns[4]
    lengths = np.fromiter((len(d) for d in designs), dtype=np.int64, count=len(rows))
    if (lengths != n_cells).any():
        position = int(np.argmax(lengths != n_cells))
        raise StoreError(
            f"{where}: evaluation #{index[position]} has a design of {lengths[position]} digits, "
            f"expected {n_cells} for shape {record.spec.design_shape}"
        )
    digits = np.frombuffer("".join(designs).encode("ascii"), dtype=np.uint8).reshape(len(rows), n_cells) - _DIGIT_ZERO
    if len(np.unique(digits, axis=0)) != len(rows):
        raise StoreError(f"{where}: a design is recorded twice")
    return TaskEvaluations(
        index=index,
        generation=np.asarray(columns[3], dtype=np.int64),
        fitness=fitness,
        valid=np.asarray(columns[6], dtype=bool),
        failed=np.asarray(columns[8], dtype=bool),
        seconds=seconds,
        designs=digits,
        env_steps=np.fromiter((-1 if steps is None else steps for steps in columns[9]), dtype=np.int64, count=len(rows)),
    )


def _read_diagnostics(
    path: Path, db: sqlite3.Connection, runs: dict[str, RunRecord]
) -> tuple[dict[str, dict[str | None, dict[str, DiagnosticSeries]]], dict[str, list[str]]]:
    """The numeric diagnostics of every run, and per run the notes on what was skipped."""
    if db.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'diagnostics'").fetchone() is None:
        return {}, {}
    problems: dict[str, dict[str, int]] = {}
    points: dict[str, dict[tuple[str | None, str], dict[int, float]]] = {}

    def skip(run_id: str, why: str, count: int = 1) -> None:
        counts = problems.setdefault(run_id, {})
        counts[why] = counts.get(why, 0) + count

    rows = db.execute(
        "SELECT run_id, generation, task, data FROM ("
        "  SELECT CAST(run_id AS TEXT) AS run_id, generation, task,"
        "    CASE WHEN typeof(data) = 'text' AND length(data) <= ? THEN data END AS data,"
        "    ROW_NUMBER() OVER (PARTITION BY run_id ORDER BY generation, task) AS number"
        "  FROM diagnostics WHERE length(CAST(run_id AS TEXT)) = 16)"
        " WHERE number <= ? ORDER BY run_id, generation, task",
        (MAX_DIAGNOSTIC_CHARS, MAX_DIAGNOSTIC_ROWS))
    for run_id, generation, task, data in rows:
        record = runs.get(run_id)
        if record is None:
            continue  # diagnostics of a run the store does not hold: nothing to show them with
        if not isinstance(generation, int) or generation < 0:
            skip(run_id, "a generation that is not a non-negative integer")
            continue
        if task != RUN_WIDE and task not in record.spec.tasks:
            skip(run_id, "a task that is not one of the run's")
            continue
        if data is None:
            skip(run_id, f"data that is not text of at most {MAX_DIAGNOSTIC_CHARS} characters")
            continue
        try:
            value = json.loads(data, parse_constant=_refuse_constant)
        except (ValueError, RecursionError):
            value = None
        if not isinstance(value, dict):
            skip(run_id, "data that is not a JSON object")
            continue
        run_points = points.setdefault(run_id, {})
        for name, item in value.items():
            number = _diagnostic_number(item)
            if not name or len(name) > MAX_NAME_CHARS or _CONTROL.search(name):
                skip(run_id, f"a key that is not a name of 1 to {MAX_NAME_CHARS} printable characters")
            elif number is None:
                skip(run_id, "a value that is not a finite number or null")
            else:
                series = (None if task == RUN_WIDE else task, name)
                if series not in run_points and len({key for _, key in run_points} | {name}) > MAX_DIAGNOSTIC_KEYS:
                    skip(run_id, f"a key beyond the first {MAX_DIAGNOSTIC_KEYS} of the run")
                    continue
                run_points.setdefault(series, {})[generation] = number
    for run_id, extra in db.execute(
            "SELECT CAST(run_id AS TEXT), COUNT(*) - ? FROM diagnostics GROUP BY run_id HAVING COUNT(*) > ?",
            (MAX_DIAGNOSTIC_ROWS, MAX_DIAGNOSTIC_ROWS)):
        if extra > 0 and run_id in runs:
            skip(run_id, f"a row beyond the first {MAX_DIAGNOSTIC_ROWS} of the run", extra)
    diagnostics: dict[str, dict[str | None, dict[str, DiagnosticSeries]]] = {}
    for run_id, run_points in points.items():
        by_task = diagnostics.setdefault(run_id, {})
        for (task, name), values in sorted(run_points.items(), key=lambda item: (item[0][0] or "", item[0][1])):
            generations = np.array(sorted(values), dtype=np.int64)
            by_task.setdefault(task, {})[name] = DiagnosticSeries(
                generations, np.array([values[g] for g in generations], dtype=np.float64))
    notes = {
        run_id: [f"{path.name}: run {run_id}: {count} diagnostic {'entry' if count == 1 else 'entries'} with {why} "
                 "skipped." for why, count in sorted(counts.items())]
        for run_id, counts in problems.items()
    }
    return diagnostics, notes


def _diagnostic_number(item: object) -> float | None:
    """A reported value as a plottable number: NaN for ``null``; ``None`` for anything not a finite number."""
    if item is None:
        return math.nan
    if isinstance(item, bool) or not isinstance(item, (int, float)):
        return None
    try:
        number = float(item)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


_STATUS_PREFERENCE = {status: rank for rank, status in
                      enumerate((RunStatus.RUNNING, RunStatus.FAILED, RunStatus.STALLED, RunStatus.FINISHED))}
"""Of two copies of a run holding the same records, the one whose status ranks higher is kept."""


def merge_copies(first: Run, second: Run) -> Run:
    """One of two copies of a run (the one holding the other), or :class:`MergeConflictError` when they disagree."""
    def conflict(detail: str) -> MergeConflictError:
        return MergeConflictError(
            f"run {first.run_id} ({first.record.spec.label()}) differs between {first.store} and {second.store}: {detail}"
        )

    for task in sorted(set(first.tasks) | set(second.tasks)):
        a, b = first.tasks.get(task), second.tasks.get(task)
        if a is None or b is None:
            continue
        common = min(len(a), len(b))
        if not a.same_records(b, common):
            raise conflict(f"the evaluations of {task} disagree")
    a_total, b_total = first.n_evaluations, second.n_evaluations
    a_has_all = all(t in first.tasks and len(first.tasks[t]) >= len(e) for t, e in second.tasks.items())
    b_has_all = all(t in second.tasks and len(second.tasks[t]) >= len(e) for t, e in first.tasks.items())
    if not (a_has_all or b_has_all):
        raise conflict("each copy holds evaluations the other lacks")
    if a_total != b_total:
        return first if a_has_all else second
    if first.record.status.is_final() and second.record.status.is_final() \
            and first.record.status != second.record.status:
        raise conflict(f"one copy ended {first.record.status}, the other {second.record.status}")
    return max((first, second), key=lambda run: _STATUS_PREFERENCE[run.record.status])


MAX_INFO_CHARS = 1_000_000
"""Longest ``info`` text the gallery parses (a recorded controller: a gait, training curves)."""
MAX_ARTIFACT_BYTES = 64 * 2**20
"""Largest artifact (e.g. policy weights) the gallery reads."""


@dataclass
class EvaluationDetail:
    """What a replay of one recorded evaluation needs: its info and artifacts, checked.

    Attributes:
        fitness: the recorded fitness.
        info: the ``info`` JSON object (no NaN or infinity constants, at most :data:`MAX_INFO_CHARS`).
        artifacts: name -> bytes (each at most :data:`MAX_ARTIFACT_BYTES`).
    """

    fitness: float
    info: dict
    artifacts: dict[str, bytes]


def _refuse_constant(name: str) -> float:
    raise ValueError(f"JSON constant {name} is not data")


def read_evaluation_detail(path: str | os.PathLike[str], run_id: str, task: str, design: str) -> EvaluationDetail:
    """The info and artifacts of one evaluation, read-only, for a replay.

    Raises:
        StoreError: no such evaluation, or its info or artifacts are malformed or too large.
    """
    path = Path(path)
    where = f"{path}: run {run_id} task {task!r} design {design}"
    db = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    try:
        row = db.execute(
            "SELECT fitness, CASE WHEN typeof(info) = 'text' AND length(info) <= ? THEN info END FROM evaluations "
            "WHERE run_id = ? AND task = ? AND design = ?", (MAX_INFO_CHARS, run_id, task, design)).fetchone()
        if row is None:
            raise StoreError(f"{where}: no such evaluation")
        if row[1] is None:
            raise StoreError(f"{where}: its info is not text of at most {MAX_INFO_CHARS} characters")
        try:
            info = json.loads(row[1], parse_constant=_refuse_constant)
        except (ValueError, RecursionError) as error:
            raise StoreError(f"{where}: its info is not JSON data ({type(error).__name__})") from error
        if not isinstance(info, dict):
            raise StoreError(f"{where}: its info is not a JSON object")
        artifacts: dict[str, bytes] = {}
        rows = db.execute(
            "SELECT name, CASE WHEN typeof(data) = 'blob' AND length(data) <= ? THEN data END FROM artifacts "
            "WHERE run_id = ? AND task = ? AND design = ? ORDER BY name", (MAX_ARTIFACT_BYTES, run_id, task, design))
        for name, data in rows:
            if not isinstance(name, str) or data is None:
                raise StoreError(f"{where}: an artifact is not a named blob of at most {MAX_ARTIFACT_BYTES} bytes")
            artifacts[name] = bytes(data)
    except sqlite3.DatabaseError as error:
        raise StoreError(f"{path}: unreadable store ({error})") from error
    finally:
        db.close()
    return EvaluationDetail(float(row[0]), info, artifacts)
