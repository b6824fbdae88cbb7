"""The reference results shipped with morphbench: where they are, what they hold, how they unpack.

The shipped form is a morphbench run store itself (the schema of :mod:`morphbench.store`, every
table and record kept), made compact and read-only by :func:`pack_store`:

``reference.sqlite.xz``
    the store, copied with SQLite's backup API, ``VACUUM``-ed, switched to the rollback journal
    (so that it opens read-only without a ``-wal`` file) and compressed with xz (LZMA2, preset
    9 extreme).
``manifest.json``
    what the file is: :data:`FORMAT` and its version, the SHA-256 and size of the uncompressed
    store, the morphbench version and git revisions that made the runs, when and from which
    store it was packed, and the shape of each comparison key (methods x tasks x seeds x
    evaluations per run, the row counts, complete or partial) as
    :mod:`morphbench.leaderboard.reference_table` measured it when packing.

Both live in this package's folder (package data: they install with ``pip install .``), or in
the folder named by the environment variable :data:`FOLDER_VARIABLE`. On first use
:func:`reference_store` decompresses the store into the cache folder (:data:`CACHE_VARIABLE`,
else ``$XDG_CACHE_HOME/morphbench``, else ``~/.cache/morphbench``) under a name holding its
hash, checks the hash and makes the file read-only; later uses open that file. Every reader of
stores (``bench report``, ``bench leaderboard``, ``bench verify``) therefore reads the
reference exactly as it reads a user's store, with the same checks. See docs/reference.md.
"""

from __future__ import annotations

import hashlib
import json
import lzma
import os
import sqlite3
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from morphbench.store import RunSpec, RunStore, StoreError
from morphbench.tasks.robot_tasks import ROBOT_TASKS

REFERENCE_BUDGET = 1000
"""Evaluations per run and task of the reference's tables (the paper's budget)."""
FORMAT = "morphbench-reference"
"""The ``format`` field of every manifest."""
FORMAT_VERSION = 1
"""The version of the shipped form this morphbench reads and writes."""
STORE_FILE = "reference.sqlite.xz"
"""The compressed store inside the reference folder."""
MANIFEST_FILE = "manifest.json"
"""The manifest inside the reference folder."""
FOLDER_VARIABLE = "MORPHBENCH_REFERENCE"
"""Environment variable naming another reference folder than the one installed with the package."""
CACHE_VARIABLE = "MORPHBENCH_CACHE"
"""Environment variable naming the folder the reference is unpacked into."""
XZ_PRESET = 9 | lzma.PRESET_EXTREME
"""xz compression level of the shipped store (the smallest file; unpacking stays fast)."""
PACKAGE_FOLDER = Path(__file__).parent
"""Where the reference is installed with the package."""
_CHUNK = 1 << 20


@dataclass(frozen=True)
class PlannedMethod:
    """One method of the reference's plan: an optimizer at its defaults, over all the plan's tasks.

    Attributes:
        optimizer: the optimizer's registry name.
        shared: one run serves every task (a multitask optimizer run with ``--task all``); False
            for one run per task (a single-task optimizer, or a multitask one run on each task
            alone: the paper's single-task ablation).
    """

    optimizer: str
    shared: bool = False


@dataclass(frozen=True)
class ReferencePlan:
    """The table a reference is meant to hold under each of its protocols: what "complete" means.

    Every (method, task, seed) cell of the plan needs a finished run of the reference's budget;
    a reference missing some is partial, and a run outside the plan is not shipped.

    Attributes:
        methods: the planned methods.
        tasks: the tasks.
        seeds: the seeds.
    """

    methods: tuple[PlannedMethod, ...]
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]

    def method_of(self, optimizer: str, tasks: Sequence[str], seed: int) -> PlannedMethod | None:
        """The planned method a run of ``optimizer`` over ``tasks`` with ``seed`` is, or ``None``
        when the run is outside the plan (another optimizer, task sharing, task or seed)."""
        method = PlannedMethod(optimizer, len(tasks) > 1)
        inside = method in self.methods and set(tasks) <= set(self.tasks) and seed in self.seeds
        return method if inside else None

    def describe(self, method: PlannedMethod) -> str:
        """A planned method as the tables label a method without runs: ``morphvae-h (1 task)`` for the ablation."""
        siblings = [m for m in self.methods if m.optimizer == method.optimizer]
        if len(siblings) == 1:
            return method.optimizer
        return method.optimizer + (f" ({len(self.tasks)} tasks)" if method.shared else " (1 task)")

    def to_data(self) -> dict[str, object]:
        """The plan as JSON data (in the manifest)."""
        return {"methods": [asdict(m) for m in self.methods], "tasks": list(self.tasks), "seeds": list(self.seeds)}

    @classmethod
    def from_data(cls, data: Any) -> ReferencePlan:
        """Read :meth:`to_data`'s form.

        Raises:
            KeyError, TypeError, ValueError: it is malformed.
        """
        methods = tuple(PlannedMethod(str(m["optimizer"]), bool(m["shared"])) for m in data["methods"])
        return cls(methods, tuple(str(task) for task in data["tasks"]), tuple(int(seed) for seed in data["seeds"]))


REFERENCE_PLAN = ReferencePlan(
    methods=(
        PlannedMethod("morphvae-h", shared=True), PlannedMethod("morphvae-b", shared=True), PlannedMethod("random"),
        PlannedMethod("ga"), PlannedMethod("bo"), PlannedMethod("cppn-neat"), PlannedMethod("se"),
        PlannedMethod("robogan", shared=True), PlannedMethod("aiea"), PlannedMethod("rfea"),
        PlannedMethod("morphvae-h", shared=False),
    ),
    tasks=tuple(sorted(ROBOT_TASKS)),
    seeds=(0, 1, 2, 3, 4),
)
"""The reference's table under each protocol: every built-in optimizer at its defaults (the
multitask ones, MorphVAE-H and -B and roboGAN, in one run over the six tasks) and the
single-task ablation of MorphVAE-H, on the six robot tasks, seeds 0-4, :data:`REFERENCE_BUDGET`
evaluations per run and task (``bench reference run`` runs it; tests/reference/test_plan.py
checks it against the registry)."""


def plan_specs(plan: ReferencePlan, protocol: str, protocol_params: dict[str, Any]) -> list[RunSpec]:
    """The runs of ``plan`` under ``protocol`` at :data:`REFERENCE_BUDGET`, as ``bench run`` plans them
    (the same specs, so the same run ids: a store begun with ``bench run`` resumes), seed by
    seed so that a partial table holds every method's first seeds first.

    Raises:
        morphbench.harness.PlanError: an optimizer or task of the plan is not registered, or the
            protocol or its parameters are unknown.
    """
    from morphbench.harness import plan_runs

    specs = []
    for seed in plan.seeds:
        for method in plan.methods:
            groups = [list(plan.tasks)] if method.shared else [[task] for task in plan.tasks]
            for tasks in groups:
                specs += plan_runs([method.optimizer], tasks, seeds=[seed], budget=REFERENCE_BUDGET,
                                   protocol=protocol, protocol_params=protocol_params)
    return specs


class NoReferenceError(StoreError):
    """No reference ships with this install (or the folder given holds none)."""


@dataclass(frozen=True)
class KeyShape:
    """The shape of one comparison key of the reference, as measured when it was packed.

    Attributes:
        key: the key's label (:meth:`morphbench.leaderboard.loading.ComparisonKey.label`).
        methods: the method labels.
        tasks: the task names.
        seeds: the seeds.
        evaluations: evaluations per run and task (the key's budget).
        rows: the evaluations recorded under the key.
        expected: methods x tasks x seeds x evaluations.
        missing: the (method, task, seed) cells without a complete run, as text.
    """

    key: str
    methods: tuple[str, ...]
    tasks: tuple[str, ...]
    seeds: tuple[int, ...]
    evaluations: int
    rows: int
    expected: int
    missing: tuple[str, ...] = ()

    @property
    def complete(self) -> bool:
        """Every (method, task, seed) holds a complete run: the row counts match the table."""
        return self.rows == self.expected and not self.missing

    def describe(self) -> str:
        """One line: ``sine, budget 1000, ...: 11 methods x 6 tasks x 5 seeds x 1000 = 330000 rows (complete)``."""
        counts = (f"{len(self.methods)} methods x {len(self.tasks)} tasks x {len(self.seeds)} seeds x "
                  f"{self.evaluations} evaluations = {self.expected} rows expected, {self.rows} recorded")
        state = "complete" if self.complete else (
            f"PARTIAL: {len(self.missing)} cell(s) without a complete run, e.g. {self.missing[0]}" if self.missing
            else "PARTIAL: the row counts differ")
        return f"{self.key}: {counts} ({state})"


@dataclass(frozen=True)
class Manifest:
    """What ``manifest.json`` records about the shipped reference.

    Attributes:
        sha256: hex digest of the uncompressed store.
        store_bytes: size of the uncompressed store.
        packed_bytes: size of :data:`STORE_FILE`.
        morphbench_versions: the morphbench versions that made the runs.
        git_revisions: the source revisions that made the runs.
        packed_at: when it was packed (UTC, ISO 8601).
        packed_from: the file name of the store it was packed from.
        keys: the shape of each comparison key.
        plan: the table the keys' shapes were measured against (:data:`REFERENCE_PLAN` by
            default), or ``None`` when they were measured against the methods, tasks and seeds
            the store holds (``bench reference pack --plan present``).
        format: :data:`FORMAT`.
        format_version: :data:`FORMAT_VERSION`.
    """

    sha256: str
    store_bytes: int
    packed_bytes: int
    morphbench_versions: tuple[str, ...]
    git_revisions: tuple[str, ...]
    packed_at: str
    packed_from: str
    keys: tuple[KeyShape, ...] = field(default_factory=tuple)
    plan: ReferencePlan | None = None
    format: str = FORMAT
    format_version: int = FORMAT_VERSION

    @property
    def version(self) -> str:
        """The morphbench version(s) of the reference, for labels: ``0.2.0``."""
        return "+".join(self.morphbench_versions) or "unknown"

    @property
    def source(self) -> str:
        """How tables label the reference's methods: ``reference 0.2.0``."""
        return f"reference {self.version}"

    def to_json(self) -> str:
        """The manifest as indented JSON text."""
        data = asdict(self) | {"plan": None if self.plan is None else self.plan.to_data()}
        return json.dumps(data, indent=2, sort_keys=True) + "\n"

    @classmethod
    def from_json(cls, text: str, where: str) -> Manifest:
        """Read a manifest, refusing one of another format or with malformed fields.

        Raises:
            StoreError: naming ``where`` and the problem.
        """
        try:
            data = json.loads(text)
            if not isinstance(data, dict) or data.get("format") != FORMAT:
                raise ValueError(f"not a {FORMAT} manifest")
            if data.get("format_version") != FORMAT_VERSION:
                raise ValueError(f"format version {data.get('format_version')!r}, this morphbench reads "
                                 f"{FORMAT_VERSION}; install the morphbench the reference was packed for")
            keys = tuple(KeyShape(key=str(k["key"]), methods=tuple(map(str, k["methods"])),
                                  tasks=tuple(map(str, k["tasks"])), seeds=tuple(int(s) for s in k["seeds"]),
                                  evaluations=int(k["evaluations"]), rows=int(k["rows"]),
                                  expected=int(k["expected"]), missing=tuple(map(str, k.get("missing", ()))))
                         for k in data["keys"])
            plan = None if data.get("plan") is None else ReferencePlan.from_data(data["plan"])
            sha256 = str(data["sha256"])
            if len(sha256) != 64 or any(c not in "0123456789abcdef" for c in sha256):
                raise ValueError("sha256 is not 64 hex digits")
            return cls(sha256=sha256, store_bytes=int(data["store_bytes"]), packed_bytes=int(data["packed_bytes"]),
                       morphbench_versions=tuple(map(str, data["morphbench_versions"])),
                       git_revisions=tuple(map(str, data["git_revisions"])), packed_at=str(data["packed_at"]),
                       packed_from=str(data["packed_from"]), keys=keys, plan=plan)
        except (ValueError, KeyError, TypeError) as error:
            raise StoreError(f"{where}: malformed reference manifest ({error})") from error


def reference_folder() -> Path:
    """The folder the reference is read from: :data:`FOLDER_VARIABLE` if set, else the package's."""
    named = os.environ.get(FOLDER_VARIABLE)
    return Path(named) if named else PACKAGE_FOLDER


def cache_folder() -> Path:
    """Where the reference is unpacked: :data:`CACHE_VARIABLE`, ``$XDG_CACHE_HOME/morphbench`` or ``~/.cache/morphbench``."""
    named = os.environ.get(CACHE_VARIABLE)
    if named:
        return Path(named)
    base = os.environ.get("XDG_CACHE_HOME")
    return (Path(base) if base else Path.home() / ".cache") / "morphbench"


def _absent(folder: Path, what: str) -> NoReferenceError:
    hint = (f"unset {FOLDER_VARIABLE} or point it at a folder packed by `bench reference pack`"
            if os.environ.get(FOLDER_VARIABLE) else
            "pack one from a finished store with `bench reference pack STORE` (docs/reference.md), "
            "or compare your stores without --reference")
    return NoReferenceError(f"no reference ships with this install ({what} {folder}); {hint}")


def load_manifest(folder: Path | None = None) -> Manifest:
    """The manifest of the reference in ``folder`` (default :func:`reference_folder`).

    Raises:
        NoReferenceError: no reference there.
        StoreError: the manifest is malformed.
    """
    folder = reference_folder() if folder is None else folder
    path = folder / MANIFEST_FILE
    if not path.is_file() or not (folder / STORE_FILE).is_file():
        raise _absent(folder, f"no {MANIFEST_FILE} and {STORE_FILE} in")
    return Manifest.from_json(path.read_text(encoding="utf-8"), str(path))


def reference_store(folder: Path | None = None) -> tuple[Path, Manifest]:
    """The reference unpacked into the cache (done on first use), and its manifest.

    Raises:
        NoReferenceError: no reference ships with this install.
        StoreError: the manifest is malformed, the compressed store is damaged or its content does
            not match the manifest's hash, or the cache folder cannot be written.
    """
    folder = reference_folder() if folder is None else folder
    manifest = load_manifest(folder)
    target = cache_folder() / f"reference-{manifest.sha256[:16]}.sqlite"
    if target.is_file() and target.stat().st_size == manifest.store_bytes:
        return target, manifest
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        handle, partial = tempfile.mkstemp(dir=target.parent, prefix=".reference-", suffix=".part")
    except OSError as error:
        raise StoreError(f"cannot unpack the reference into {target.parent} ({error.strerror or error}); "
                         f"set {CACHE_VARIABLE} to a folder you may write") from error
    try:
        digest = hashlib.sha256()
        with os.fdopen(handle, "wb") as out, lzma.open(folder / STORE_FILE, "rb") as packed:
            while chunk := packed.read(_CHUNK):
                digest.update(chunk)
                out.write(chunk)
        if digest.hexdigest() != manifest.sha256:
            raise StoreError(f"{folder / STORE_FILE}: its content does not match the manifest's SHA-256; "
                             "the reference is damaged: reinstall morphbench")
        os.chmod(partial, 0o444)
        os.replace(partial, target)
    except (lzma.LZMAError, EOFError) as error:
        raise StoreError(f"{folder / STORE_FILE}: not an xz file ({error}); the reference is damaged: "
                         "reinstall morphbench") from error
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    return target, manifest


def compact_copy(source: Path, target: Path, leave_out: Sequence[str] = ()) -> int:
    """Copy the store at ``source`` to ``target`` compactly: backup, ``VACUUM``, rollback journal.

    The copy keeps every table and record but those of the runs ``leave_out`` names (run ids);
    its size in bytes is returned. ``source`` is only read.

    Raises:
        StoreError: ``source`` is not a readable morphbench store.
    """
    RunStore(source, readonly=True).close()
    reader = sqlite3.connect(f"{source.resolve().as_uri()}?mode=ro", uri=True)
    writer = sqlite3.connect(target, isolation_level=None)
    try:
        reader.backup(writer)
    except sqlite3.DatabaseError as error:
        raise StoreError(f"{source}: cannot be copied ({error})") from error
    finally:
        reader.close()
        writer.close()
    if leave_out:
        with RunStore(target) as copy:
            copy.remove_runs(leave_out)
    compactor = sqlite3.connect(target, isolation_level=None)
    try:
        compactor.execute("PRAGMA journal_mode=DELETE")
        compactor.execute("VACUUM")
    finally:
        compactor.close()
    return target.stat().st_size


def pack_store(source: Path, folder: Path, keys: tuple[KeyShape, ...], plan: ReferencePlan | None,
               leave_out: Sequence[str] = ()) -> Manifest:
    """Write the compact, compressed copy of the store at ``source`` and its manifest into ``folder``.

    The caller has checked the store (:func:`morphbench.leaderboard.reference_table.shipping_problems`),
    chosen the runs to ``leave_out`` of the copy (run ids: the unfinished runs of a partial
    table) and measured ``keys`` without them, against ``plan``. An earlier reference in ``folder`` is replaced
    only once the new one is complete.

    Raises:
        StoreError: ``source`` is not a readable morphbench store.
    """
    folder.mkdir(parents=True, exist_ok=True)
    with RunStore(source, readonly=True) as store:
        runs = [run for run in store.runs() if run.run_id not in leave_out]
    with tempfile.TemporaryDirectory(dir=folder, prefix=".pack-") as scratch:
        plain = Path(scratch) / "reference.sqlite"
        size = compact_copy(source, plain, leave_out)
        digest = hashlib.sha256()
        packed = Path(scratch) / STORE_FILE
        with plain.open("rb") as data, lzma.open(packed, "wb", preset=XZ_PRESET) as out:
            while chunk := data.read(_CHUNK):
                digest.update(chunk)
                out.write(chunk)
        manifest = Manifest(
            sha256=digest.hexdigest(), store_bytes=size, packed_bytes=packed.stat().st_size,
            morphbench_versions=tuple(sorted({r.provenance.morphbench_version for r in runs})),
            git_revisions=tuple(sorted({r.provenance.git_revision for r in runs})),
            packed_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), packed_from=source.name, keys=keys,
            plan=plan)
        (Path(scratch) / MANIFEST_FILE).write_text(manifest.to_json(), encoding="utf-8")
        for name in (STORE_FILE, MANIFEST_FILE):
            os.replace(Path(scratch) / name, folder / name)
    return manifest


def manifest_summary(manifest: Manifest) -> list[str]:
    """Lines describing the reference: versions, sizes, then one line per comparison key."""
    lines = [f"reference of morphbench {manifest.version} (git {', '.join(manifest.git_revisions)}), packed "
             f"{manifest.packed_at} from {manifest.packed_from}: {manifest.packed_bytes / 1e6:.1f} MB compressed, "
             f"{manifest.store_bytes / 1e6:.1f} MB unpacked"]
    lines += [shape.describe() for shape in manifest.keys]
    return lines

