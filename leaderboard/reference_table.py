"""The shipped reference as a table: its shape, what may be shipped, a user's runs placed into it,
and the headline table of the README.

The reference (:mod:`morphbench.reference`) is a run store, read like any other
(:func:`morphbench.leaderboard.loading.load_stores`). Runs are compared only within one
comparison key (:class:`~morphbench.leaderboard.loading.ComparisonKey`: protocol and its
parameters, budget, design shape, simulator version) and, within it, per task version (as
:func:`~morphbench.leaderboard.metrics.task_columns` keeps them apart). So:

* :func:`key_shapes` measures each key of a dataset against the reference's plan
  (:data:`morphbench.reference.REFERENCE_PLAN`, or the methods, tasks and seeds it holds):
  methods x tasks x seeds x evaluations per run, the rows recorded against that product, and
  the (method, task, seed) cells without a complete run;
* :func:`shipping_problems` names what keeps a store from being shipped: runs not finished, runs
  outside the plan, a protocol with runs of several keys, a task with several versions in a
  key, a partial key (unless partial tables are allowed: they are labelled as such);
* :func:`place_in_reference` puts the user's runs beside the reference's runs of the same key,
  refusing, in one line naming what differs and the fix, runs of a key or task version the
  reference does not hold; the reference's methods are labelled with their source
  (``ga [reference 0.2.0]``);
* :func:`headline_markdown` renders the headline table (method x task, interquartile mean of
  the final best fitness with its bootstrap interval:
  :func:`~morphbench.leaderboard.summaries.final_best_iqm_table`) of each key.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path

from morphbench.leaderboard.defaults import CONFIDENCE
from morphbench.leaderboard.loading import (
    ComparisonKey,
    Dataset,
    MergeConflictError,
    Run,
    comparison_key,
    load_stores,
    merge_copies,
    run_method,
)
from morphbench.leaderboard.metrics import analyse, method_labels
from morphbench.leaderboard.summaries import final_best_iqm_table
from morphbench.reference import KeyShape, Manifest, PlannedMethod, ReferencePlan, reference_store
from morphbench.store import RunRecord, RunStatus, RunStore, StoreError

KEY_FIELDS: dict[str, tuple[str, str]] = {
    "protocol": ("protocol", "run with --protocol {theirs}"),
    "protocol_params": ("protocol parameters", "run with --protocol {protocol_with_params}"),
    "budget": ("budget", "run with --budget {theirs}"),
    "design_shape": ("design shape", "run with --shape {theirs_shape}"),
    "sim_version": ("simulator version", "install the morphbench the reference was made with ({version})"),
}
"""For each field of ComparisonKey: how a difference in it is named, and how to fix it."""


class ReferenceMismatchError(StoreError):
    """The user's runs cannot be placed into the reference: it holds no runs of their key or task version."""


PARTIAL_MARK = "PARTIAL table"
"""Added to the label of every method of a reference table that misses some method, task or seed."""


def load_reference(labelled: bool) -> tuple[Dataset, Manifest]:
    """The shipped reference as a dataset, and its manifest.

    Args:
        labelled: label the reference's methods with their source (``[reference 0.2.0]``), as
            when they stand beside a user's methods. The methods of a partial table carry
            :data:`PARTIAL_MARK` in their label either way (``[reference 0.2.0, PARTIAL table]``),
            so every table, figure and file that names them says so.

    Raises:
        NoReferenceError: no reference ships with this install.
        StoreError: the reference is damaged.
    """
    path, manifest = reference_store()
    dataset = load_stores([path])
    partial = {shape.key for shape in manifest.keys if not shape.complete}
    for run in dataset.runs:
        marks = [manifest.source] if labelled else []
        if run.key.label() in partial:
            marks.append(PARTIAL_MARK)
        if marks:
            run.source = ", ".join(marks)
    return dataset, manifest


RunCounts = tuple[RunRecord, Mapping[str, int]]
"""A ranked run's record and its recorded evaluations per task."""


def dataset_counts(dataset: Dataset) -> list[RunCounts]:
    """The ranked runs of a loaded dataset with their evaluations per task."""
    return [(run.record, {task: len(evaluations) for task, evaluations in run.tasks.items()}) for run in dataset.runs]


def store_counts(path: Path) -> list[RunCounts]:
    """The ranked runs of the store at ``path`` with their evaluations per task, counted by SQLite
    (without reading the records: fast on the full reference)."""
    with RunStore(path, readonly=True) as store:
        return [(record, store.count_evaluations(record.run_id)) for record in store.runs()
                if record.status.is_complete()]


def key_shapes(runs: Sequence[RunCounts], plan: ReferencePlan | None) -> tuple[KeyShape, ...]:
    """The shape and row counts of each comparison key of ranked runs, in key order.

    Measured against ``plan`` (its methods x tasks x seeds, each cell needing a run of the key's
    budget; runs outside it are not counted), or, for ``None``, against the methods, tasks and
    seeds the runs hold.
    """
    shapes = []
    for key in sorted({comparison_key(record) for record, _ in runs}):
        of_key = [(record, counts) for record, counts in runs if comparison_key(record) == key]
        labels = method_labels([run_method(record) for record, _ in of_key])
        if plan is None:
            cell_of = {record.run_id: labels[run_method(record)] for record, _ in of_key}
            methods = list(labels.values())
            tasks = sorted({task for record, _ in of_key for task in record.spec.tasks})
            seeds = sorted({record.spec.seed for record, _ in of_key})
        else:
            planned = {record.run_id: plan.method_of(record.spec.optimizer, record.spec.tasks, record.spec.seed)
                       for record, _ in of_key}
            named = {method: labels[run_method(record)] for record, _ in of_key
                     if (method := planned[record.run_id]) is not None}
            cell_of = {record.run_id: named[method] for record, _ in of_key if (method := planned[record.run_id]) is not None}
            methods = [named.get(method, plan.describe(method)) for method in plan.methods]
            tasks, seeds = list(plan.tasks), list(plan.seeds)
        counted = [(record, counts) for record, counts in of_key if record.run_id in cell_of]
        complete = {(cell_of[record.run_id], task, record.spec.seed)
                    for record, counts in counted for task, n in counts.items() if n == key.budget}
        missing = tuple(f"{label} on {task} seed {seed}" for label in methods for task in tasks
                        for seed in seeds if (label, task, seed) not in complete)
        shapes.append(KeyShape(key.label(), tuple(methods), tuple(tasks), tuple(seeds), key.budget,
                               sum(sum(counts.values()) for _, counts in counted),
                               len(methods) * len(tasks) * len(seeds) * key.budget, missing))
    return tuple(shapes)


def outside_plan(dataset: Dataset, plan: ReferencePlan) -> list[str]:
    """The ranked runs a reference of ``plan`` cannot ship, one sentence each: runs outside the plan,
    and a second variant (other parameters) of a planned method under one comparison key."""
    problems = []
    variants: dict[tuple[ComparisonKey, PlannedMethod], set[str]] = {}
    for run in dataset.runs:
        spec = run.record.spec
        method = plan.method_of(spec.optimizer, spec.tasks, spec.seed)
        if method is None:
            problems.append(f"run {run.run_id} ({spec.label()}, {spec.protocol}) is outside the reference's plan "
                            f"({len(plan.methods)} methods on {', '.join(plan.tasks)}, seeds "
                            f"{', '.join(map(str, plan.seeds))}): remove it, or pack with --plan present")
            continue
        params = variants.setdefault((run.key, method), set())
        params.add(run.method.params)
        if len(params) == 2:
            problems.append(f"{plan.describe(method)} has runs of two parameter settings under {run.key.label()}: "
                            "the reference holds one per planned method; keep the runs at its defaults")
    return problems


def unfinished_runs(dataset: Dataset) -> dict[str, str]:
    """The runs of the dataset that are not finished (running, failed, stalled before their budget):
    run id -> a sentence naming the run and its state. A reference ships only finished runs."""
    found = {e.record.run_id: f"run {e.record.run_id} ({e.record.spec.label()}, {e.record.spec.protocol}) is {e.why}"
             for e in dataset.excluded}
    found |= {run.run_id: f"run {run.run_id} ({run.record.spec.label()}, {run.record.spec.protocol}) stalled before "
              "its budget" for run in dataset.runs if run.record.status != RunStatus.FINISHED}
    return found


def shipping_problems(dataset: Dataset, plan: ReferencePlan | None, allow_partial: bool = False) -> list[str]:
    """What keeps the dataset from being shipped as the reference, one sentence each (empty: nothing).

    Args:
        dataset: the store to ship, loaded.
        plan: the table it is measured against (its runs must lie inside it), or ``None`` for the
            methods, tasks and seeds it holds.
        allow_partial: accept keys whose table is partial (some method, task or seed missing);
            the :func:`unfinished_runs` are then left out of the shipped copy, not refused.
    """
    problems = [] if allow_partial else [
        f"{why}: only finished runs are shipped; finish it (rerun its bench run command), or pack with --partial "
        "to leave it out" for why in unfinished_runs(dataset).values()]
    by_protocol: dict[str, list[ComparisonKey]] = {}
    for key in dataset.keys():
        by_protocol.setdefault(key.protocol, []).append(key)
    for protocol, keys in by_protocol.items():
        if len(keys) > 1:
            differ = ", ".join(name for name, _ in _differences(keys[0], keys[1]))
            problems.append(f"protocol {protocol} has runs of {len(keys)} comparison keys ({'; '.join(k.label() for k in keys)}), "
                            f"differing in {differ}: a protocol's table has one key; keep the runs of one")
    for key in dataset.keys():
        for task, versions in _task_versions(dataset.runs_of(key)).items():
            if len(versions) > 1:
                problems.append(f"task {task} has runs of versions {', '.join(sorted(versions))} under {key.label()}: "
                                "keep the runs of one version")
    if plan is not None:
        problems += outside_plan(dataset, plan)
    if not allow_partial:
        problems += [f"the table of {shape.key} is partial ({shape.describe().split(' (', 1)[1].rstrip(')')}): "
                     "finish it, or pack with --partial to ship it labelled partial"
                     for shape in key_shapes(dataset_counts(dataset), plan) if not shape.complete]
    if not dataset.runs and not dataset.excluded:
        problems.append("the store holds no run")
    return problems


def _task_versions(runs: list[Run]) -> dict[str, set[str]]:
    versions: dict[str, set[str]] = {}
    for run in runs:
        for task in run.record.spec.tasks:
            versions.setdefault(task, set()).add(run.task_version(task))
    return versions


def _differences(mine: ComparisonKey, theirs: ComparisonKey) -> list[tuple[str, str]]:
    """``(what differs, yours vs theirs)`` for each field of the two keys that differs."""
    found = []
    for item in fields(ComparisonKey):
        a, b = getattr(mine, item.name), getattr(theirs, item.name)
        if a != b:
            noun = KEY_FIELDS.get(item.name, (item.name.replace("_", " "), ""))[0]
            found.append((noun, f"yours {_shown(a)}, the reference's {_shown(b)}"))
    return found


def _shown(value: object) -> str:
    if isinstance(value, tuple):
        return "x".join(str(v) for v in value)
    return str(value)


def _fix(mine: ComparisonKey, theirs: ComparisonKey, manifest: Manifest) -> str:
    """How to make runs of ``theirs``: the bench run options that differ (or what to install)."""
    steps = []
    for item in fields(ComparisonKey):
        if getattr(mine, item.name) != getattr(theirs, item.name) and item.name in KEY_FIELDS:
            params = ",".join(f"{k}={v}" for k, v in json.loads(theirs.protocol_params).items())
            steps.append(KEY_FIELDS[item.name][1].format(
                theirs=getattr(theirs, item.name), protocol_with_params=f"{theirs.protocol}:{params}" if params
                else f"{theirs.protocol} (its defaults)", theirs_shape=_shown(theirs.design_shape),
                version=manifest.version))
    return "; ".join(dict.fromkeys(steps))


def _nearest(key: ComparisonKey, keys: list[ComparisonKey]) -> ComparisonKey:
    """The reference key that differs from ``key`` in the fewest fields (the same protocol first)."""
    return min(keys, key=lambda k: (k.protocol != key.protocol, len(_differences(key, k)), k.label()))


def place_in_reference(mine: Dataset, reference: Dataset, manifest: Manifest) -> Dataset:
    """The user's runs beside the reference's runs of the same comparison keys.

    A user's run that is one of the reference's (same run id and records) is shown once, as the
    reference's. The reference's keys the user has no runs of are left out.

    Raises:
        ReferenceMismatchError: the user has no ranked run, or runs of a key the reference does not
            hold, or of a task version the reference's runs of that key did not record; the message
            is one line naming what differs, the fix, and the keys the reference holds.
        MergeConflictError: a user's run has a reference run's id but different records.
    """
    where = f"the shipped reference (morphbench {manifest.version})"
    holds = "; ".join(k.label() for k in reference.keys()) or "no runs"
    if not mine.runs:
        raise ReferenceMismatchError(f"your stores hold no finished run to place into {where}")
    for key in mine.keys():
        if key in reference.keys():
            continue
        if not reference.keys():
            raise ReferenceMismatchError(f"{where} holds no runs")
        nearest = _nearest(key, reference.keys())
        differ = "; ".join(f"{noun} differs ({values})" for noun, values in _differences(key, nearest))
        raise ReferenceMismatchError(
            f"{where} has no runs of your comparison key {key.label()}: against its {nearest.label()}, {differ}; "
            f"to compare, {_fix(key, nearest, manifest)}, or leave out --reference; the reference holds: {holds}")
    alone = []
    for key in mine.keys():
        theirs = _task_versions(reference.runs_of(key))
        for task, versions in _task_versions(mine.runs_of(key)).items():
            if task not in theirs:
                alone.append(f"The reference has no runs of {task} under {key.label()}: its column holds your runs only.")
                continue
            extra = versions - theirs[task]
            if extra:
                raise ReferenceMismatchError(
                    f"your runs recorded {task} version {', '.join(sorted(extra))}, {where} version "
                    f"{', '.join(sorted(theirs[task]))} (under {key.label()}): runs of different task versions are "
                    f"never compared; install morphbench {manifest.version} to run the reference's version, or "
                    "leave out --reference")
    keys = set(mine.keys())
    placed = {run.run_id: run for run in reference.runs if run.key in keys}
    own, repeated = [], 0
    for run in mine.runs:
        if run.run_id in placed:
            try:
                merge_copies(placed[run.run_id], run)
            except MergeConflictError as error:
                raise MergeConflictError(f"{error}; your run has the spec of a reference run but other records: "
                                         "rename it (other parameters or seed) or leave out --reference") from error
            repeated += 1
        else:
            own.append(run)
    remarks = [f"Rows labelled [{manifest.source}] are runs of {where}, packed {manifest.packed_at} "
               f"(git {', '.join(manifest.git_revisions)}); the other rows are runs of your stores."]
    if repeated:
        remarks.append(f"{repeated} of your runs are the reference's own (same spec and records): shown once, as "
                       "reference rows.")
    remarks += [*alone, *_partial_remarks(manifest, {key.label() for key in keys})]
    return Dataset(stores=[*mine.stores, *reference.stores], runs=[*own, *placed.values()], excluded=mine.excluded,
                   remarks=[*remarks, *mine.remarks])


def load_with_reference(paths: list[Path]) -> Dataset:
    """The runs of the stores at ``paths`` placed into the shipped reference; without stores, the reference alone.

    Raises:
        NoReferenceError: no reference ships with this install.
        ReferenceMismatchError: see :func:`place_in_reference`.
        StoreError: a store or the reference cannot be read.
    """
    if not paths:
        reference, manifest = load_reference(labelled=False)
        reference.remarks += _partial_remarks(manifest, {key.label() for key in reference.keys()})
        return reference
    reference, manifest = load_reference(labelled=True)
    return place_in_reference(load_stores(paths), reference, manifest)


def _partial_remarks(manifest: Manifest, keys: set[str]) -> list[str]:
    """One remark per partial table of the reference among ``keys`` (key labels)."""
    return [f"The reference's table of {shape.key} is PARTIAL: {shape.describe()}."
            for shape in manifest.keys if shape.key in keys and not shape.complete]


def headline_markdown(reference: Dataset, manifest: Manifest, site: str, confidence: float = CONFIDENCE) -> str:
    """The README's headline: per comparison key, method x task, the IQM of the final best fitness with
    intervals, and under each task the protocol's agreement with the paper preset (the shipped study).

    Args:
        reference: the reference, loaded (unlabelled).
        manifest: its manifest (version, packing, partial keys).
        site: where the full site is published (a link).
        confidence: level of the intervals.
    """
    from morphbench.leaderboard.agreement import annotate, task_agreements
    from morphbench.leaderboard.protocol_fidelity import load_study

    study = load_study()
    shapes = {shape.key: shape for shape in manifest.keys}
    lines = [f"Reference results of morphbench {manifest.version} (packed {manifest.packed_at}): the interquartile "
             f"mean over seeds of each run's final best fitness, with {confidence:.0%} stratified-bootstrap "
             f"intervals. Full tables, curves and designs: [the leaderboard site]({site}).", ""]
    for result in analyse(reference, confidence=confidence):
        shape = shapes.get(result.key.label())
        state = "" if shape is None or shape.complete else " (PARTIAL table)"
        table = final_best_iqm_table(result, confidence)
        annotate(table, result, task_agreements(result, study), study)
        lines += [f"### {result.key.label()}{state}", "", table.to_markdown()]
    return "\n".join(lines)
