"""The `bench reference` command: pack, check and summarise the reference shipped with morphbench.

    bench reference run --store STORE [--protocol NAME[:key=value,...]] [--executor ...] [--workers N]
    bench reference pack STORE [--out DIR] [--plan reference|present] [--partial]
    bench reference shape [--evaluations N]
    bench reference headline [--out FILE] [--site URL]
    bench reference claims [--store STORE] [--out FILE]

``run`` runs (or resumes) the reference's plan (:data:`REFERENCE_PLAN`) under one protocol into
a store, every run in one scheduler so that workers stay busy: the one command that computes
or completes a table, here or on a Ray cluster. ``pack`` checks a finished store (only
finished runs, inside the reference's plan unless ``--plan present``, one comparison key per protocol, one version per task, complete tables;
with ``--partial`` a table may miss cells and unfinished runs are left out of the shipped copy,
the store itself untouched), measures each key's shape against the plan and writes the
compressed store and its manifest into the package's reference folder (or ``--out``): the
files to commit. ``shape`` prints the shipped reference's shape, measured from its records, and
exits 1 unless every key is complete with N evaluations per run and matches the manifest.
``headline`` writes the README's headline table (Markdown). ``claims`` checks the MorphVAE paper's
claims on the shipped reference, or on a store of reference runs being computed (Markdown, the
table of docs/reference.md). ``bench leaderboard --reference --out DIR`` builds the reference's
site; see docs/reference.md.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

from morphbench.harness import DEFAULT_PROTOCOL
from morphbench.reference import (
    PACKAGE_FOLDER,
    REFERENCE_BUDGET,
    REFERENCE_PLAN,
    STORE_FILE,
    manifest_summary,
    pack_store,
    plan_specs,
    reference_store,
)
from morphbench.store import StoreError

EXIT_OK, EXIT_MISMATCH, EXIT_REFUSED = 0, 1, 2
SIZE_LIMIT_BYTES = 30_000_000
"""The compressed reference should stay below this (it ships inside the package)."""
PLANS = ("reference", "present")
"""``--plan``: the reference's table (:data:`REFERENCE_PLAN`), or the methods, tasks and seeds the store holds."""
PRESENT_PLAN = PLANS[1]
DEFAULT_SITE = "docs/site/index.html"
"""Where the headline links to the reference's site (built by ``bench leaderboard --reference --out docs/site``)."""


def _refuse(command: str, message: str) -> int:
    print(f"bench reference {command}: {message}", file=sys.stderr)
    return EXIT_REFUSED


def _run(args: argparse.Namespace) -> int:
    from morphbench.cli import _console, execute_specs
    from morphbench.harness import PlanError
    from morphbench.params import ParameterError, parse_spec

    console = _console(stderr=True)
    try:
        protocol, params = parse_spec(args.protocol)
        specs = plan_specs(REFERENCE_PLAN, protocol, params)
    except (PlanError, ParameterError) as error:
        print(f"bench reference run: {error}", file=sys.stderr)
        return EXIT_REFUSED
    return execute_specs(
        specs, console, "bench reference run", args.store, args.executor, args.workers,
        "bench " + shlex.join(args.argv), concurrent_runs=args.concurrent_runs,
        optimizer_processes=args.optimizer_processes, drain_after=args.drain_after,
    )


def _pack(args: argparse.Namespace) -> int:
    from morphbench.leaderboard.loading import load_stores
    from morphbench.leaderboard.reference_table import dataset_counts, key_shapes, shipping_problems, unfinished_runs

    try:
        dataset = load_stores([args.store])
        plan = None if args.plan == PRESENT_PLAN else REFERENCE_PLAN
        problems = shipping_problems(dataset, plan, args.partial)
        if problems:
            for problem in problems:
                print(f"bench reference pack: {args.store}: {problem}", file=sys.stderr)
            return EXIT_REFUSED
        left_out = unfinished_runs(dataset) if args.partial else {}
        for why in left_out.values():
            print(f"left out: {why}")
        shipped = [(record, counts) for record, counts in dataset_counts(dataset) if record.run_id not in left_out]
        manifest = pack_store(args.store, args.out, key_shapes(shipped, plan), plan, tuple(left_out))
        reference_store(args.out)  # unpacks what was written and checks its hash
    except StoreError as error:
        return _refuse("pack", str(error))
    for line in manifest_summary(manifest):
        print(line)
    print(f"written: {args.out / STORE_FILE} and its manifest.json; commit both")
    if manifest.packed_bytes > SIZE_LIMIT_BYTES:
        print(f"bench reference pack: the reference is {manifest.packed_bytes / 1e6:.1f} MB, above the "
              f"{SIZE_LIMIT_BYTES / 1e6:.0f} MB a package should carry", file=sys.stderr)
    return EXIT_OK


def _shape(args: argparse.Namespace) -> int:
    from morphbench.leaderboard.reference_table import key_shapes, store_counts

    try:
        path, manifest = reference_store()
        measured = key_shapes(store_counts(path), manifest.plan)
    except StoreError as error:
        return _refuse("shape", str(error))
    for shape in measured:
        print(shape.describe())
    problems = [f"{shape.key}: {shape.evaluations} evaluations per run, expected {args.evaluations}"
                for shape in measured if shape.evaluations != args.evaluations]
    problems += [f"{shape.key}: the table is partial" for shape in measured if not shape.complete]
    if measured != manifest.keys:
        problems.append("the records' shape differs from the one the manifest recorded when packing")
    for problem in problems:
        print(f"bench reference shape: {problem}", file=sys.stderr)
    return EXIT_MISMATCH if problems else EXIT_OK


def _headline(args: argparse.Namespace) -> int:
    from morphbench.leaderboard.reference_table import headline_markdown, load_reference

    try:
        reference, manifest = load_reference(labelled=False)
    except StoreError as error:
        return _refuse("headline", str(error))
    text = headline_markdown(reference, manifest, args.site)
    if args.out is None:
        print(text)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text, encoding="utf-8")
        print(f"headline table written to {args.out}")
    return EXIT_OK


def _claims(args: argparse.Namespace) -> int:
    from morphbench.leaderboard.claims import ClaimTable, claims_markdown
    from morphbench.leaderboard.loading import load_stores
    from morphbench.leaderboard.reference_table import dataset_counts, key_shapes, load_reference

    try:
        if args.store is None:
            dataset, manifest = load_reference(labelled=False)
            shapes = manifest.keys
        else:
            dataset = load_stores([args.store])
            shapes = key_shapes(dataset_counts(dataset), REFERENCE_PLAN)
    except StoreError as error:
        return _refuse("claims", str(error))
    if not dataset.runs:
        return _refuse("claims", f"{args.store} holds no finished run to check the claims on; run the reference's "
                                 "plan into it with `bench reference run`")
    by_key = {shape.key: shape for shape in shapes}
    try:
        tables = [(ClaimTable(key, dataset.runs_of(key)), by_key.get(key.label())) for key in dataset.keys()]
    except ValueError as error:
        return _refuse("claims", f"{args.store}: {error}")
    text = claims_markdown(tables)
    if args.out is None:
        print(text, end="")
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text, encoding="utf-8")
        print(f"claims written to {args.out}")
    return EXIT_OK


def register_commands(commands: Any) -> None:
    """Add ``reference`` (with ``run``, ``pack``, ``shape``, ``headline`` and ``claims``) to the `bench` subparsers
    ``commands``."""
    from morphbench.cli import DRAIN_AFTER_HELP, OPTIMIZER_PROCESSES_HELP, at_least, duration_argument

    reference = commands.add_parser("reference", help="pack, check and summarise the reference shipped with morphbench")
    actions = reference.add_subparsers(dest="reference_command", required=True)
    run = actions.add_parser(
        "run", help="run (or resume) the reference's table under one protocol into a store",
        description="Every run of the reference's plan (the built-in optimizers and the MorphVAE-H ablation, the six "
                    f"robot tasks, seeds 0-4, {REFERENCE_BUDGET} evaluations per run and task) under one protocol, "
                    "seed by seed; rerun it to resume. Pack the finished store with `bench reference pack`.")
    run.add_argument("--store", type=Path, required=True, metavar="PATH", help="the run store to fill")
    run.add_argument("--protocol", default=DEFAULT_PROTOCOL, metavar="NAME[:key=value,...]",
                     help=f"the table's protocol (default {DEFAULT_PROTOCOL})")
    run.add_argument("--executor", default="process", metavar="process|inline|ray[:ADDRESS]")
    run.add_argument("--workers", type=at_least("--workers"), default=None, metavar="N",
                     help="worker processes (default: all cores)")
    run.add_argument("--concurrent-runs", type=at_least("--concurrent-runs"), default=None, metavar="N",
                     help="keep N runs open at once (default: another whenever a worker would idle)")
    run.add_argument("--optimizer-processes", type=at_least("--optimizer-processes", 0), default=0, metavar="N",
                     help=OPTIMIZER_PROCESSES_HELP)
    run.add_argument("--drain-after", type=duration_argument, default=None, metavar="DURATION", help=DRAIN_AFTER_HELP)
    run.set_defaults(func=_run)
    pack = actions.add_parser(
        "pack", help="pack a finished store as the shipped reference",
        description="Check a store (finished runs, one comparison key per protocol, one version per task, complete "
                    "tables) and write it compressed, with its manifest, into the reference folder.")
    pack.add_argument("store", type=Path, metavar="STORE", help="the run store to ship")
    pack.add_argument("--out", type=Path, default=PACKAGE_FOLDER, metavar="DIR",
                      help=f"the reference folder (default: the package's, {PACKAGE_FOLDER})")
    pack.add_argument("--plan", choices=PLANS, default=PLANS[0],
                      help="what a complete table is: the reference's (every built-in optimizer and the MorphVAE-H "
                           "ablation, the six robot tasks, seeds 0-4; the default), or the methods, tasks and seeds "
                           "the store holds (a reference of your own)")
    pack.add_argument("--partial", action="store_true",
                      help="ship tables that miss some method, task or seed, labelled partial in every output; "
                           "unfinished runs are left out of the shipped copy")
    pack.set_defaults(func=_pack)
    shape = actions.add_parser("shape", help="the reference's methods x tasks x seeds x evaluations, and its row counts")
    shape.add_argument("--evaluations", type=at_least("--evaluations"), default=REFERENCE_BUDGET, metavar="N",
                       help=f"evaluations per run and task every table must have (default {REFERENCE_BUDGET})")
    shape.set_defaults(func=_shape)
    headline = actions.add_parser("headline", help="the README's headline table (Markdown) from the reference")
    headline.add_argument("--out", type=Path, default=None, metavar="FILE", help="write it here (default: print it)")
    headline.add_argument("--site", default=DEFAULT_SITE, metavar="URL",
                          help=f"the link to the reference's full site (default {DEFAULT_SITE})")
    headline.set_defaults(func=_headline)
    claims = actions.add_parser(
        "claims", help="the MorphVAE paper's claims checked on the reference (Markdown)",
        description="Each qualitative claim of the MorphVAE paper, the statistic that decides it and what the "
                    "reference's runs show, per comparison key and task (docs/reference.md).")
    claims.add_argument("--store", type=Path, default=None, metavar="PATH",
                        help="check a store of reference runs instead of the shipped reference (e.g. one that "
                             "`bench reference run` is filling; its finished runs are used)")
    claims.add_argument("--out", type=Path, default=None, metavar="FILE", help="write it here (default: print it)")
    claims.set_defaults(func=_claims)
