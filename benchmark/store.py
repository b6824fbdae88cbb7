"""The run store: one SQLite file holding runs and their evaluations, written as results arrive.

Tables (schema version :data:`SCHEMA_VERSION`):

``runs``
    one row per run: its identity (:class:`RunSpec`: optimizer, parameters, tasks, seed,
    protocol, protocol parameters, budget, design shape), its provenance (package version, git
    revision, optimizer version, machine, simulator version, task versions), its status
    (:class:`RunStatus`: ``running``, ``finished``, ``stalled``, ``failed``) with the reason,
    counters (generations, rejected candidates, surrogate environment steps) and the lease of the
    process running it.
``evaluations``
    one row per charged (task, design) of a run: per-task index in charge order, generation,
    design digits, fitness, valid, seconds (wall time), error, info (JSON), cpu_seconds (the
    worker's CPU time; NULL where not measured: invalid designs, evaluations recorded before
    schema 3). ``(run_id, task, idx)`` and ``(run_id, task, design)`` are both unique.
``artifacts``
    named binary blobs of an evaluation (e.g. policy weights in ``.npz`` form), committed in the
    same transaction as their evaluation.
``diagnostics``
    per generation (and per task, or for the whole run), the JSON data an optimizer reported
    through :meth:`morphbench.api.Optimizer.record`.
``surrogate_rollouts``
    per generation, the rollouts and environment steps an optimizer spent outside its design
    evaluations (surrogate screening); ``runs.surrogate_steps`` holds their sum.

The database runs in WAL mode and every evaluation is committed as it is added, so a process
killed at any moment loses nothing already recorded, and several processes may share one
store. Everything is plain data (JSON text, numbers, bytes): nothing is ever pickled.

Schema versions: a store of an older version is refused with the command that upgrades it
(``bench store upgrade PATH``, :func:`upgrade_store`); each step of :data:`MIGRATIONS` brings a
store from one version to the next in one transaction, keeping every record.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import sqlite3
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from morphbench.states import TextEnum

SCHEMA_VERSION = 3
BUSY_TIMEOUT_S = 60.0
"""How long a writer waits for another process's write lock before giving up."""
LEASE_STALE_S = 120.0
"""A run whose owner has not sent a heartbeat for this long may be taken over by another process."""


class RunStatus(TextEnum):
    """The status of a stored run (``runs.status``), stored and printed as its value.

    Attributes:
        RUNNING: the run has not ended. A new run is inserted so; one being run keeps it, and
            one that was interrupted keeps it too and resumes when the same ``bench run`` is
            given again.
        FINISHED: the run spent its budget on every task.
        STALLED: the optimizer proposed nothing new for the stall limit's consecutive
            generations (:data:`morphbench.harness.STALL_LIMIT`), so the run stopped before its
            budget; its best is final.
        FAILED: the optimizer or the harness raised, or a resumed run's replay diverged from its
            records; the reason says which. ``bench run --retry-failed`` sets it back to running.

    Every status but running is final (:meth:`is_final`): ``bench run`` does not run the run
    again. Finished and stalled runs are complete (:meth:`is_complete`): the leaderboard ranks
    them, ``bench verify`` replays their optimizer; running and failed runs are listed as
    excluded.
    """

    RUNNING = "running"
    FINISHED = "finished"
    STALLED = "stalled"
    FAILED = "failed"

    def is_final(self) -> bool:
        """True when the run has ended: finished, stalled or failed."""
        return self is not RunStatus.RUNNING

    def is_complete(self) -> bool:
        """True when the run's ask/tell loop ran to its end (finished or stalled), so its records are complete."""
        return self in (RunStatus.FINISHED, RunStatus.STALLED)


_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY,
    optimizer TEXT NOT NULL,
    optimizer_params TEXT NOT NULL,
    tasks TEXT NOT NULL,
    seed INTEGER NOT NULL,
    protocol TEXT NOT NULL,
    protocol_params TEXT NOT NULL,
    budget INTEGER NOT NULL,
    design_shape TEXT NOT NULL,
    optimizer_version TEXT NOT NULL,
    morphbench_version TEXT NOT NULL,
    git_revision TEXT NOT NULL,
    machine TEXT NOT NULL,
    status TEXT NOT NULL,
    reason TEXT,
    generations INTEGER NOT NULL DEFAULT 0,
    rejected INTEGER NOT NULL DEFAULT 0,
    started_at REAL NOT NULL,
    updated_at REAL NOT NULL,
    finished_at REAL,
    owner TEXT,
    heartbeat REAL,
    sim_version TEXT NOT NULL DEFAULT 'unknown',
    task_versions TEXT NOT NULL DEFAULT '{}',
    surrogate_steps INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE IF NOT EXISTS evaluations (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    task TEXT NOT NULL,
    idx INTEGER NOT NULL,
    generation INTEGER NOT NULL,
    design TEXT NOT NULL,
    fitness REAL NOT NULL,
    valid INTEGER NOT NULL,
    seconds REAL NOT NULL,
    error TEXT,
    info TEXT NOT NULL,
    cpu_seconds REAL,
    PRIMARY KEY (run_id, task, idx),
    UNIQUE (run_id, task, design)
);
CREATE TABLE IF NOT EXISTS artifacts (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    task TEXT NOT NULL,
    design TEXT NOT NULL,
    name TEXT NOT NULL,
    data BLOB NOT NULL,
    PRIMARY KEY (run_id, task, design, name)
);
CREATE TABLE IF NOT EXISTS diagnostics (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    generation INTEGER NOT NULL,
    task TEXT NOT NULL,
    data TEXT NOT NULL,
    PRIMARY KEY (run_id, generation, task)
);
CREATE TABLE IF NOT EXISTS surrogate_rollouts (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    generation INTEGER NOT NULL,
    rollouts INTEGER NOT NULL,
    steps INTEGER NOT NULL,
    PRIMARY KEY (run_id, generation)
);
"""

RUN_WIDE = ""
"""The ``diagnostics.task`` of data that concerns the whole run rather than one task."""


def _migrate_1_to_2(db: sqlite3.Connection) -> None:
    """Schema 1 -> 2: versions and surrogate steps on runs; the diagnostics and rollout tables.

    Runs recorded under schema 1 predate versioning, so they ran simulator version 1 and
    version 1 of each of their tasks: that is what they are given.
    """
    db.execute("ALTER TABLE runs ADD COLUMN sim_version TEXT NOT NULL DEFAULT 'unknown'")
    db.execute("ALTER TABLE runs ADD COLUMN task_versions TEXT NOT NULL DEFAULT '{}'")
    db.execute("ALTER TABLE runs ADD COLUMN surrogate_steps INTEGER NOT NULL DEFAULT 0")
    for run_id, tasks in db.execute("SELECT run_id, tasks FROM runs").fetchall():
        try:
            names = [str(name) for name in json.loads(tasks)]
        except (TypeError, ValueError):
            names = []
        db.execute(
            "UPDATE runs SET sim_version='1', task_versions=? WHERE run_id=?",
            (canonical_json({name: "1" for name in names}), run_id),
        )


def _migrate_2_to_3(db: sqlite3.Connection) -> None:
    """Schema 2 -> 3: the CPU time of each evaluation (unknown, NULL, for those recorded before)."""
    db.execute("ALTER TABLE evaluations ADD COLUMN cpu_seconds REAL")


MIGRATIONS: dict[int, Callable[[sqlite3.Connection], None]] = {1: _migrate_1_to_2, 2: _migrate_2_to_3}
"""``MIGRATIONS[v]`` brings a store of schema ``v`` to ``v + 1``; tables it adds come from the schema."""

EXPECTED_COLUMNS: dict[str, tuple[str, ...]] = {
    "meta": ("key", "value"),
    "runs": (
        "run_id", "optimizer", "optimizer_params", "tasks", "seed", "protocol", "protocol_params",
        "budget", "design_shape", "optimizer_version", "morphbench_version", "git_revision",
        "machine", "status", "reason", "generations", "rejected", "started_at", "updated_at",
        "finished_at", "owner", "heartbeat", "sim_version", "task_versions", "surrogate_steps",
    ),
    "evaluations": (
        "run_id", "task", "idx", "generation", "design", "fitness", "valid", "seconds", "error", "info",
        "cpu_seconds",
    ),
    "artifacts": ("run_id", "task", "design", "name", "data"),
    "diagnostics": ("run_id", "generation", "task", "data"),
    "surrogate_rollouts": ("run_id", "generation", "rollouts", "steps"),
}
_EVALUATION_COLUMNS = ", ".join(EXPECTED_COLUMNS["evaluations"])
"""The ``evaluations`` columns in the order :class:`EvaluationRecord` holds them."""
LEASE_COLUMNS = ("updated_at", "owner", "heartbeat")
"""The ``runs`` columns of the lease, which a running process rewrites without recording anything."""


def _digest_bytes(value: Any) -> bytes:
    """A stored value as bytes that tell its type and its exact value (floats to the bit)."""
    if value is None:
        return b"N;"
    if isinstance(value, float):
        return b"F" + value.hex().encode() + b";"
    if isinstance(value, int):
        return b"I" + str(value).encode() + b";"
    data = value.encode() if isinstance(value, str) else bytes(value)
    return (b"S" if isinstance(value, str) else b"B") + str(len(data)).encode() + b":" + data


class StoreError(RuntimeError):
    """The file is not a readable morphbench store, or a write would contradict its records."""


class OutdatedStoreError(StoreError):
    """The store has an older schema version that :func:`upgrade_store` can bring up to date."""


def canonical_json(value: Any) -> str:
    """JSON with sorted keys and no spaces: the same value always gives the same text."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True)
class RunSpec:
    """The identity of a run: two runs with equal specs are the same run.

    Attributes:
        optimizer: optimizer registry name.
        tasks: task registry names, sorted (one for a single-task optimizer).
        seed: the run seed.
        protocol: protocol registry name, or ``"none"`` when no task of the run uses one.
        protocol_params: the protocol's resolved parameters.
        optimizer_params: the optimizer's resolved parameters.
        budget: distinct evaluations per task.
        design_shape: ``(rows, cols)`` of the design space.
    """

    optimizer: str
    tasks: tuple[str, ...]
    seed: int
    protocol: str
    protocol_params: dict[str, Any]
    optimizer_params: dict[str, Any]
    budget: int
    design_shape: tuple[int, int]

    @property
    def run_id(self) -> str:
        """A 16-hex-digit hash of the spec, equal on every machine for the same spec."""
        text = canonical_json(
            {
                "optimizer": self.optimizer,
                "tasks": sorted(self.tasks),
                "seed": self.seed,
                "protocol": self.protocol,
                "protocol_params": self.protocol_params,
                "optimizer_params": self.optimizer_params,
                "budget": self.budget,
                "design_shape": list(self.design_shape),
            }
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def label(self) -> str:
        """Short human label, e.g. ``ga on Walker-v0 seed 0``."""
        return f"{self.optimizer} on {'+'.join(self.tasks)} seed {self.seed}"


@dataclass(frozen=True)
class Provenance:
    """What, besides the spec, is needed to trust and redo a run.

    Attributes:
        optimizer_version: the optimizer's declared version, else its distribution's.
        morphbench_version: the installed morphbench.
        git_revision: the source tree's commit (``+dirty`` with local changes), or ``unknown``.
        machine: host, platform, Python, cores and key package versions.
        sim_version: :data:`morphbench.sim.SIM_VERSION` of the run's simulator.
        task_versions: each task's :attr:`~morphbench.tasks.spec.TaskSpec.version`.
    """

    optimizer_version: str
    morphbench_version: str
    git_revision: str
    machine: dict[str, Any]
    sim_version: str = "unknown"
    task_versions: dict[str, str] = field(default_factory=dict)


@dataclass
class RunRecord:
    """A row of ``runs``."""

    run_id: str
    spec: RunSpec
    provenance: Provenance
    status: RunStatus
    reason: str | None
    generations: int
    rejected: int
    started_at: float
    updated_at: float
    finished_at: float | None
    owner: str | None
    heartbeat: float | None
    surrogate_steps: int = 0


@dataclass(frozen=True)
class Diagnostic:
    """A row of ``diagnostics``: what an optimizer reported in one generation.

    Attributes:
        generation: the 0-based ask/tell round.
        task: the task the data concerns, or ``None`` for the whole run.
        data: the reported JSON object (later reports of the same generation and task merged in).
    """

    generation: int
    task: str | None
    data: dict[str, Any]


@dataclass
class EvaluationRecord:
    """A row of ``evaluations``: one charged (task, design) of a run.

    Attributes:
        run_id: the run.
        task: the task name.
        index: 0-based position of this evaluation in the task's charge order.
        generation: the 0-based ask/tell round in which the design was first charged.
        design: design digits (:meth:`DesignSpace.encode`).
        fitness: fitness, or the task's penalty when invalid or failed.
        valid: False when the design was invalid (not simulated).
        seconds: wall time of the evaluation in its worker.
        error: why the evaluation failed, else ``None``.
        info: JSON data from the evaluation.
        cpu_seconds: CPU time of the evaluation in its worker, or ``None`` when not measured.
    """

    run_id: str
    task: str
    index: int
    generation: int
    design: str
    fitness: float
    valid: bool
    seconds: float
    error: str | None = None
    info: dict[str, Any] = field(default_factory=dict)
    cpu_seconds: float | None = None


class RunStore:
    """A SQLite run store.

    Args:
        path: the database file; created (with its folder) unless ``readonly``.
        readonly: open without writing; the file must exist and have morphbench's schema.

    Raises:
        StoreError: the file is missing (read-only), not SQLite, or not a morphbench store.
    """

    def __init__(self, path: str | os.PathLike[str], readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        try:
            if readonly:
                if not self.path.is_file():
                    raise StoreError(f"{self.path}: no such store")
                self._db = sqlite3.connect(
                    f"{self.path.resolve().as_uri()}?mode=ro", uri=True, timeout=BUSY_TIMEOUT_S, isolation_level=None
                )
            else:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._db = sqlite3.connect(self.path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
                self._refuse_foreign_database()
                self._refuse_outdated_schema()
                self._db.execute("PRAGMA journal_mode=WAL")
                self._db.execute("PRAGMA synchronous=NORMAL")
                self._db.execute("PRAGMA foreign_keys=ON")
                self._db.executescript(_SCHEMA)
                with self._write():
                    self._db.execute(
                        "INSERT OR IGNORE INTO meta (key, value) VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),)
                    )
            self._check_schema()
        except sqlite3.DatabaseError as error:
            raise StoreError(f"{self.path}: not a morphbench store ({error})") from error

    def close(self) -> None:
        """Close the connection."""
        self._db.close()

    def __enter__(self) -> RunStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _refuse_foreign_database(self) -> None:
        """Leave a database that holds tables but is not a morphbench store untouched."""
        tables = {row[0] for row in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if tables and "meta" not in tables:
            self._db.close()
            raise StoreError(f"{self.path}: not a morphbench store (it holds other tables: {', '.join(sorted(tables)[:5])})")

    def _schema_version(self) -> str | None:
        """The recorded schema version, or ``None`` when the file has no ``meta`` entry for it."""
        tables = {row[0] for row in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" not in tables:
            return None
        row = self._db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone()
        return None if row is None else str(row[0])

    def _refuse_outdated_schema(self) -> None:
        """Refuse, before writing anything, a store that :func:`upgrade_store` must bring up to date."""
        found = self._schema_version()
        if found is not None and found.isdigit() and int(found) in MIGRATIONS:
            self._db.close()
            raise OutdatedStoreError(
                f"{self.path}: schema version {found}, this morphbench reads {SCHEMA_VERSION}; "
                f"upgrade it with `bench store upgrade {self.path}` (every record is kept)"
            )

    def _check_schema(self) -> None:
        self._refuse_outdated_schema()
        found = self._schema_version()
        tables = {row[0] for row in self._db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        for table, columns in EXPECTED_COLUMNS.items():
            if table not in tables:
                raise StoreError(f"{self.path}: not a morphbench store (no table {table!r})")
            present = {row[1] for row in self._db.execute(f"PRAGMA table_info({table})")}
            missing = [c for c in columns if c not in present]
            if missing:
                raise StoreError(f"{self.path}: table {table!r} lacks columns {', '.join(missing)}")
        if found != str(SCHEMA_VERSION):
            shown = "none" if found is None else repr(found)
            raise StoreError(f"{self.path}: schema version {shown}, this morphbench reads {SCHEMA_VERSION}")

    @contextmanager
    def _write(self) -> Iterator[None]:
        """One write transaction. Whatever stops it (an error, or a Ctrl-C landing anywhere, even
        between ``BEGIN`` and the body) rolls back what it began, so the connection stays usable
        for the writes that keep a stopped command's records (releasing its leases)."""
        if self.readonly:
            raise StoreError(f"{self.path}: opened read-only")
        try:
            self._db.execute("BEGIN IMMEDIATE")
            yield
            self._db.execute("COMMIT")
        except BaseException:
            if self._db.in_transaction:
                self._db.execute("ROLLBACK")
            raise

    # runs -------------------------------------------------------------------------------------

    def ensure_run(self, spec: RunSpec, provenance: Provenance) -> RunRecord:
        """Insert the run if it is new (status ``running``) and return its record."""
        now = time.time()
        with self._write():
            self._db.execute(
                """INSERT OR IGNORE INTO runs (run_id, optimizer, optimizer_params, tasks, seed, protocol,
                   protocol_params, budget, design_shape, optimizer_version, morphbench_version,
                   git_revision, machine, status, started_at, updated_at, sim_version, task_versions)
                   VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)""",
                (
                    spec.run_id, spec.optimizer, canonical_json(spec.optimizer_params),
                    canonical_json(list(spec.tasks)), spec.seed, spec.protocol,
                    canonical_json(spec.protocol_params), spec.budget, canonical_json(list(spec.design_shape)),
                    provenance.optimizer_version, provenance.morphbench_version, provenance.git_revision,
                    canonical_json(provenance.machine), RunStatus.RUNNING.value, now, now, provenance.sim_version,
                    canonical_json(provenance.task_versions),
                ),
            )
        record = self.run(spec.run_id)
        assert record is not None
        return record

    def run(self, run_id: str) -> RunRecord | None:
        """The run's record, or ``None``."""
        row = self._db.execute(f"SELECT {', '.join(EXPECTED_COLUMNS['runs'])} FROM runs WHERE run_id=?", (run_id,)).fetchone()
        return None if row is None else self._run_from_row(row)

    def runs(self) -> list[RunRecord]:
        """Every run, oldest first."""
        rows = self._db.execute(f"SELECT {', '.join(EXPECTED_COLUMNS['runs'])} FROM runs ORDER BY started_at, run_id")
        return [self._run_from_row(row) for row in rows]

    def _run_from_row(self, row: Sequence[Any]) -> RunRecord:
        values = dict(zip(EXPECTED_COLUMNS["runs"], row))
        try:
            spec = RunSpec(
                optimizer=str(values["optimizer"]),
                tasks=tuple(str(t) for t in json.loads(values["tasks"])),
                seed=int(values["seed"]),
                protocol=str(values["protocol"]),
                protocol_params=dict(json.loads(values["protocol_params"])),
                optimizer_params=dict(json.loads(values["optimizer_params"])),
                budget=int(values["budget"]),
                design_shape=tuple(int(s) for s in json.loads(values["design_shape"])),  # type: ignore[arg-type]
            )
            provenance = Provenance(
                optimizer_version=str(values["optimizer_version"]),
                morphbench_version=str(values["morphbench_version"]),
                git_revision=str(values["git_revision"]),
                machine=dict(json.loads(values["machine"])),
                sim_version=str(values["sim_version"]),
                task_versions={str(k): str(v) for k, v in dict(json.loads(values["task_versions"])).items()},
            )
        except (TypeError, ValueError) as error:
            raise StoreError(f"{self.path}: malformed run {values.get('run_id')!r}: {error}") from error
        status = RunStatus.parse(values["status"])
        if status is None:
            raise StoreError(f"{self.path}: run {values['run_id']!r} has unknown status {values['status']!r}")
        return RunRecord(
            run_id=str(values["run_id"]),
            spec=spec,
            provenance=provenance,
            status=status,
            reason=values["reason"],
            generations=int(values["generations"]),
            rejected=int(values["rejected"]),
            started_at=float(values["started_at"]),
            updated_at=float(values["updated_at"]),
            finished_at=None if values["finished_at"] is None else float(values["finished_at"]),
            owner=values["owner"],
            heartbeat=None if values["heartbeat"] is None else float(values["heartbeat"]),
            surrogate_steps=int(values["surrogate_steps"]),
        )

    def claim(self, run_id: str, owner: str, stale_after: float = LEASE_STALE_S) -> bool:
        """Take the lease of a run unless another live process holds it; True when taken."""
        now = time.time()
        with self._write():
            cursor = self._db.execute(
                """UPDATE runs SET owner=?, heartbeat=? WHERE run_id=?
                   AND (owner IS NULL OR owner=? OR heartbeat IS NULL OR heartbeat < ?)""",
                (owner, now, run_id, owner, now - stale_after),
            )
        return cursor.rowcount == 1

    def heartbeat(self, run_id: str, owner: str, generations: int, rejected: int) -> None:
        """Refresh the lease and the run's counters."""
        now = time.time()
        with self._write():
            self._db.execute(
                "UPDATE runs SET heartbeat=?, updated_at=?, generations=?, rejected=? WHERE run_id=? AND owner=?",
                (now, now, generations, rejected, run_id, owner),
            )

    def finish(self, run_id: str, owner: str, status: RunStatus, reason: str | None, generations: int, rejected: int) -> None:
        """Record the run's final status (finished, stalled or failed) and release its lease."""
        final = RunStatus.parse(status)
        if final is None or not final.is_final():
            allowed = tuple(member.value for member in RunStatus if member.is_final())
            raise ValueError(f"final status must be one of {allowed}, got {status!r}")
        now = time.time()
        with self._write():
            self._db.execute(
                """UPDATE runs SET status=?, reason=?, generations=?, rejected=?, finished_at=?, updated_at=?,
                   owner=NULL, heartbeat=NULL WHERE run_id=? AND (owner=? OR owner IS NULL)""",
                (final.value, reason, generations, rejected, now, now, run_id, owner),
            )

    def reopen(self, run_id: str) -> None:
        """Set a failed run back to ``running`` so it can be resumed (its records are kept)."""
        with self._write():
            self._db.execute(
                "UPDATE runs SET status=?, reason=NULL, finished_at=NULL WHERE run_id=? AND status=?",
                (RunStatus.RUNNING.value, run_id, RunStatus.FAILED.value),
            )

    def release(self, run_id: str, owner: str) -> None:
        """Give up the lease of an unfinished run (it stays ``running`` and can be resumed)."""
        with self._write():
            self._db.execute("UPDATE runs SET owner=NULL, heartbeat=NULL WHERE run_id=? AND owner=?", (run_id, owner))

    def run_digest(self, run_id: str) -> str:
        """SHA-256 (hex) of everything recorded for the run: its row (without the lease columns
        :data:`LEASE_COLUMNS`, which change while nothing is recorded) and its rows in every other
        table, artifacts byte for byte. Two stores hold the same run exactly when the digests are
        equal; a record added, changed or compacted changes it."""
        digest = hashlib.sha256()
        for table, columns in EXPECTED_COLUMNS.items():
            if "run_id" not in columns:
                continue
            kept = ", ".join(c for c in columns if c not in LEASE_COLUMNS)
            digest.update(f"\0table {table}\0".encode())
            for row in self._db.execute(f"SELECT {kept} FROM {table} WHERE run_id=? ORDER BY {kept}", (run_id,)):
                for value in row:
                    digest.update(_digest_bytes(value))
        return digest.hexdigest()

    def remove_runs(self, run_ids: Iterable[str]) -> None:
        """Delete the runs and everything recorded for them, in one transaction.

        Only for a copy made to be trimmed (``bench reference pack --partial`` leaves unfinished
        runs out of the copy it ships); no command removes runs from a user's store.
        """
        ids = [(run_id,) for run_id in run_ids]
        with self._write():
            for table, columns in EXPECTED_COLUMNS.items():
                if "run_id" in columns and table != "runs":
                    self._db.executemany(f"DELETE FROM {table} WHERE run_id=?", ids)
            self._db.executemany("DELETE FROM runs WHERE run_id=?", ids)

    # evaluations ------------------------------------------------------------------------------

    def add_evaluation(self, record: EvaluationRecord, artifacts: Mapping[str, bytes] | None = None) -> None:
        """Commit one evaluation and its artifacts in one transaction. Adding the identical record again is a no-op.

        Args:
            record: the evaluation.
            artifacts: named blobs kept with it (e.g. policy weights); a kill can never leave the
                evaluation recorded without them.

        Raises:
            StoreError: a different record already holds its (run, task, index) or (run, task, design).
        """
        row = (
            record.run_id, record.task, record.index, record.generation, record.design,
            float(record.fitness), int(bool(record.valid)), float(record.seconds), record.error,
            canonical_json(record.info), None if record.cpu_seconds is None else float(record.cpu_seconds),
        )
        with self._write():
            existing = self._db.execute(
                """SELECT run_id, task, idx, generation, design, fitness, valid, seconds, error, info
                   FROM evaluations WHERE run_id=? AND task=? AND (idx=? OR design=?)""",
                (record.run_id, record.task, record.index, record.design),
            ).fetchall()
            if not existing:
                self._db.execute(f"INSERT INTO evaluations ({_EVALUATION_COLUMNS}) VALUES ({', '.join('?' * len(row))})", row)
                for name, data in (artifacts or {}).items():
                    self._db.execute(
                        "INSERT OR REPLACE INTO artifacts VALUES (?, ?, ?, ?, ?)",
                        (record.run_id, record.task, record.design, name, sqlite3.Binary(data)),
                    )
                return
        same = [r for r in existing if tuple(r[:5]) == row[:5] and r[5] == row[5] and r[6] == row[6]]
        if not same:
            raise StoreError(
                f"run {record.run_id}: evaluation {record.task}#{record.index} ({record.design}) "
                f"conflicts with the recorded {existing[0][1]}#{existing[0][2]} ({existing[0][4]})"
            )

    def evaluations(self, run_id: str, task: str | None = None) -> list[EvaluationRecord]:
        """The run's evaluations (of one task, or all), ordered by task then index."""
        query = f"SELECT {_EVALUATION_COLUMNS} FROM evaluations WHERE run_id=?"
        args: tuple[Any, ...] = (run_id,)
        if task is not None:
            query += " AND task=?"
            args += (task,)
        rows = self._db.execute(query + " ORDER BY task, idx", args)
        return [self._evaluation_from_row(row) for row in rows]

    def _evaluation_from_row(self, row: Sequence[Any]) -> EvaluationRecord:
        try:
            info = json.loads(row[9])
            if not isinstance(info, dict):
                raise ValueError("info is not a JSON object")
            return EvaluationRecord(
                run_id=str(row[0]), task=str(row[1]), index=int(row[2]), generation=int(row[3]),
                design=str(row[4]), fitness=float(row[5]), valid=bool(row[6]), seconds=float(row[7]),
                error=None if row[8] is None else str(row[8]), info=info,
                cpu_seconds=None if row[10] is None else float(row[10]),
            )
        except (TypeError, ValueError) as error:
            raise StoreError(f"{self.path}: malformed evaluation {row[1]!r}#{row[2]!r} of run {row[0]!r}: {error}") from error

    def count_evaluations(self, run_id: str) -> dict[str, int]:
        """Number of recorded evaluations per task of the run."""
        rows = self._db.execute("SELECT task, COUNT(*) FROM evaluations WHERE run_id=? GROUP BY task", (run_id,))
        return {str(task): int(n) for task, n in rows}

    # artifacts --------------------------------------------------------------------------------

    def add_artifact(self, run_id: str, task: str, design: str, name: str, data: bytes) -> None:
        """Keep a named blob with an evaluation (replaces an earlier one of that name)."""
        with self._write():
            self._db.execute(
                "INSERT OR REPLACE INTO artifacts VALUES (?, ?, ?, ?, ?)", (run_id, task, design, name, sqlite3.Binary(data))
            )

    def artifact(self, run_id: str, task: str, design: str, name: str) -> bytes | None:
        """The named blob of an evaluation, or ``None``."""
        row = self._db.execute(
            "SELECT data FROM artifacts WHERE run_id=? AND task=? AND design=? AND name=?", (run_id, task, design, name)
        ).fetchone()
        return None if row is None else bytes(row[0])

    def artifact_names(self, run_id: str, task: str, design: str) -> list[str]:
        """Names of the blobs kept with an evaluation."""
        rows = self._db.execute(
            "SELECT name FROM artifacts WHERE run_id=? AND task=? AND design=? ORDER BY name", (run_id, task, design)
        )
        return [str(r[0]) for r in rows]


    # diagnostics and surrogate rollouts -------------------------------------------------------

    def add_diagnostics(self, run_id: str, generation: int, task: str | None, data: Mapping[str, Any]) -> None:
        """Merge ``data`` into what the run's optimizer reported for ``generation`` (and ``task``).

        Reporting the same data again (a resumed run replaying its generations) is harmless.

        Raises:
            ValueError: ``data`` is not JSON (e.g. NaN or a numpy array).
        """
        key = RUN_WIDE if task is None else task
        with self._write():
            row = self._db.execute(
                "SELECT data FROM diagnostics WHERE run_id=? AND generation=? AND task=?", (run_id, generation, key)
            ).fetchone()
            merged = (json.loads(row[0]) if row is not None else {}) | dict(data)
            self._db.execute(
                "INSERT OR REPLACE INTO diagnostics VALUES (?, ?, ?, ?)", (run_id, generation, key, canonical_json(merged))
            )

    def diagnostics(self, run_id: str) -> list[Diagnostic]:
        """What the run's optimizer reported, by generation then task (run-wide data first)."""
        rows = self._db.execute(
            "SELECT generation, task, data FROM diagnostics WHERE run_id=? ORDER BY generation, task", (run_id,)
        )
        found = []
        for generation, task, data in rows:
            try:
                value = json.loads(data)
                if not isinstance(value, dict):
                    raise ValueError("data is not a JSON object")
            except (TypeError, ValueError) as error:
                raise StoreError(f"{self.path}: malformed diagnostics of run {run_id!r} generation {generation!r}: {error}") from error
            found.append(Diagnostic(int(generation), None if task == RUN_WIDE else str(task), value))
        return found

    def record_surrogate_rollouts(self, run_id: str, generation: int, rollouts: int, steps: int) -> None:
        """Set what ``generation`` spent on surrogate rollouts and update the run's total steps.

        Setting (not adding) makes a resumed run that replays the generation count it once.
        """
        with self._write():
            self._db.execute(
                "INSERT OR REPLACE INTO surrogate_rollouts VALUES (?, ?, ?, ?)", (run_id, generation, int(rollouts), int(steps))
            )
            self._db.execute(
                """UPDATE runs SET surrogate_steps=(SELECT COALESCE(SUM(steps), 0) FROM surrogate_rollouts
                   WHERE run_id=?) WHERE run_id=?""",
                (run_id, run_id),
            )

    def surrogate_rollouts(self, run_id: str) -> list[tuple[int, int, int]]:
        """``(generation, rollouts, steps)`` of each generation that ran surrogate rollouts."""
        rows = self._db.execute(
            "SELECT generation, rollouts, steps FROM surrogate_rollouts WHERE run_id=? ORDER BY generation", (run_id,)
        )
        return [(int(g), int(r), int(n)) for g, r, n in rows]


def compact_store(path: str | os.PathLike[str]) -> tuple[int, int]:
    """Rewrite the store at ``path`` in less space, keeping every record and every array.

    Each ``.npz`` artifact is stored again compressed when that is smaller (its arrays, which
    is what ``bench verify`` compares and what optimizers read, stay equal; an artifact that is
    not a readable ``.npz`` is left as it is), then the file is vacuumed. Run it on a store no
    command is writing to.

    Returns:
        ``(bytes before, bytes after)`` of the file.

    Raises:
        StoreError: the file is missing, not a morphbench store of this schema, or in use.
    """
    path = Path(path)
    RunStore(path, readonly=True).close()
    before = path.stat().st_size
    db = sqlite3.connect(path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
    try:
        keys = db.execute("SELECT rowid, name FROM artifacts").fetchall()
        db.execute("BEGIN IMMEDIATE")
        for rowid, name in keys:
            if not str(name).endswith(".npz"):
                continue
            (data,) = db.execute("SELECT data FROM artifacts WHERE rowid=?", (rowid,)).fetchone()
            smaller = _compressed_npz(bytes(data))
            if smaller is not None and len(smaller) < len(data):
                db.execute("UPDATE artifacts SET data=? WHERE rowid=?", (smaller, rowid))
        db.execute("COMMIT")
        db.execute("PRAGMA journal_mode=DELETE")
        db.execute("VACUUM")
    except sqlite3.OperationalError as error:
        raise StoreError(f"{path}: cannot be compacted ({error}); stop the commands using it") from error
    finally:
        db.close()
    return before, path.stat().st_size


def _compressed_npz(data: bytes) -> bytes | None:
    """The arrays of the ``.npz`` ``data`` saved compressed, or ``None`` when it is not one."""
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError, EOFError):
        return None
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def upgrade_store(path: str | os.PathLike[str]) -> tuple[int, int]:
    """Bring the store at ``path`` to :data:`SCHEMA_VERSION` in place, keeping every record.

    Each migration runs in one transaction, so an interrupted upgrade leaves the store at the
    version of the last completed step.

    Returns:
        ``(version before, version after)``; equal when the store was already current.

    Raises:
        StoreError: the file is missing, not a morphbench store, or of an unknown version.
    """
    path = Path(path)
    if not path.is_file():
        raise StoreError(f"{path}: no such store")
    db = sqlite3.connect(path, timeout=BUSY_TIMEOUT_S, isolation_level=None)
    try:
        tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        row = db.execute("SELECT value FROM meta WHERE key='schema_version'").fetchone() if "meta" in tables else None
        if row is None or not str(row[0]).isdigit():
            raise StoreError(f"{path}: not a morphbench store (no schema version)")
        before = version = int(row[0])
        if version > SCHEMA_VERSION:
            raise StoreError(f"{path}: schema version {version} is newer than this morphbench ({SCHEMA_VERSION}); upgrade morphbench")
        while version < SCHEMA_VERSION:
            if version not in MIGRATIONS:
                raise StoreError(f"{path}: schema version {version} has no upgrade path")
            db.execute("BEGIN IMMEDIATE")
            try:
                MIGRATIONS[version](db)
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        db.execute(statement)
                version += 1
                db.execute("UPDATE meta SET value=? WHERE key='schema_version'", (str(version),))
            except BaseException:
                db.execute("ROLLBACK")
                raise
            db.execute("COMMIT")
    except sqlite3.DatabaseError as error:
        raise StoreError(f"{path}: not a morphbench store ({error})") from error
    finally:
        db.close()
    return before, version


def record_as_dict(record: EvaluationRecord | RunRecord) -> dict[str, Any]:
    """A record as plain JSON-ready data."""
    return asdict(record)
