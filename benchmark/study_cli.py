"""The `bench study` command: the protocol-fidelity study (see :mod:`morphbench.study`).

    bench study run [--store PATH] [--protocol LABEL ...] [--task NAME ...]
                    [--reference-designs N] [--workers N] [--executor process | ray[:ADDRESS]]
    bench study report [--store PATH ...] --out DIR
    bench study sample --out FILE

``run`` scores the shipped design sample under the study's protocols through the ordinary
harness into a run store; re-running it resumes, and finished runs are not repeated. ``report``
writes the table (Markdown, JSON) and the figure; each JSON row names the protocol, its parameters,
the task version and the simulator version the study's runs recorded, so the leaderboard can state
each task's agreement for exactly the protocol its runs used (the package ships a copy as
``morphbench/leaderboard/protocol_fidelity.json``: regenerate it with ``bench study report --store
studies/protocol-study.sqlite --out DIR`` and copy ``DIR/protocol-fidelity.json`` there). ``sample`` draws a new sample (the shipped one
was drawn with its defaults); it is only needed to change the study itself.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path
from typing import Any

from morphbench.study import (
    REFERENCE_DESIGNS,
    SAMPLE_FILE,
    SAMPLE_OPTIMIZER,
    STUDY_PROTOCOLS,
    load_sample,
    make_sample,
    reference_protocol,
    study_protocol,
    write_sample,
)

DEFAULT_STUDY_STORE = Path("results") / "protocol-study.sqlite"
EXIT_OK, EXIT_FAILED_RUNS, EXIT_USAGE = 0, 1, 2


def _run(args: argparse.Namespace) -> int:
    from morphbench.cli import _console, execute_specs
    from morphbench.harness import PlanError, plan_runs

    labels = [p.label for p in STUDY_PROTOCOLS]
    chosen = args.protocol or labels
    unknown = [label for label in chosen if label not in labels]
    if unknown:
        print(f"bench study run: unknown protocol {unknown[0]!r}; the study's protocols are {', '.join(labels)}", file=sys.stderr)
        return EXIT_USAGE
    if args.reference_designs < 3:
        print(f"bench study run: --reference-designs must be at least 3, got {args.reference_designs}", file=sys.stderr)
        return EXIT_USAGE
    sample = load_sample()
    tasks = args.task or list(sample)
    unknown = [task for task in tasks if task not in sample]
    if unknown:
        print(f"bench study run: {unknown[0]!r} is not a task of the study; its tasks are {', '.join(sample)}", file=sys.stderr)
        return EXIT_USAGE
    specs = []
    try:
        for protocol in STUDY_PROTOCOLS:
            if protocol.label not in chosen:
                continue
            for task in tasks:
                designs = sample[task]
                budget = min(len(designs), args.reference_designs) if protocol.reference else len(designs)
                specs += plan_runs(
                    [SAMPLE_OPTIMIZER], [task], seeds=[0], budget=budget,
                    protocol=protocol.name, protocol_params=protocol.params,
                )
    except PlanError as error:
        print(f"bench study run: {error}", file=sys.stderr)
        return EXIT_USAGE
    return execute_specs(
        specs, _console(stderr=True), "bench study run", args.store, args.executor, args.workers,
        "bench " + shlex.join(args.argv),
    )


def _label(name: str, params: Any) -> str | None:
    protocol = study_protocol(name, params)
    return None if protocol is None else protocol.label


def _result_free(name: str) -> frozenset[str]:
    from morphbench.registry import PROTOCOLS

    return PROTOCOLS.get(name).result_free


def _report(args: argparse.Namespace) -> int:
    from morphbench.leaderboard.protocol_fidelity import write_report
    from morphbench.store import StoreError

    try:
        written = write_report(
            args.store, args.out, _label, [p.label for p in STUDY_PROTOCOLS], reference_protocol().label,
            _result_free,
        )
    except (StoreError, ValueError) as error:
        print(f"bench study report: {error}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as error:
        print(f"bench study report: cannot write into {args.out} ({error.strerror}); choose another --out", file=sys.stderr)
        return EXIT_USAGE
    for path in written:
        print(path)
    return EXIT_OK


def _sample(args: argparse.Namespace) -> int:
    sample = make_sample()
    try:
        write_sample(sample, args.out)
    except OSError as error:
        print(f"bench study sample: cannot write {args.out} ({error.strerror}); choose another --out", file=sys.stderr)
        return EXIT_USAGE
    print(f"{args.out}: {sum(len(d) for d in sample.values())} designs over {len(sample)} tasks")
    return EXIT_OK


def register_commands(commands: Any) -> None:
    """Add ``study`` (``run``, ``report``, ``sample``) to the `bench` subparsers ``commands``."""
    study = commands.add_parser("study", help="the protocol-fidelity study: cheap protocols against the paper's PPO")
    actions = study.add_subparsers(dest="study_command", required=True)

    run = actions.add_parser("run", help="score the shipped design sample under the study's protocols (resumes)")
    run.add_argument("--store", type=Path, default=DEFAULT_STUDY_STORE, metavar="PATH")
    run.add_argument(
        "--protocol", nargs="+", metavar="LABEL",
        help=f"only these of the study's protocols ({', '.join(p.label for p in STUDY_PROTOCOLS)}; default all)",
    )
    run.add_argument(
        "--task", nargs="+", metavar="NAME",
        help="only these of the study's tasks, scored in this order (default all six, alphabetically)",
    )
    run.add_argument(
        "--reference-designs", type=int, default=REFERENCE_DESIGNS, metavar="N",
        help=f"designs per task that the reference protocol scores (default {REFERENCE_DESIGNS})",
    )
    run.add_argument("--workers", type=int, default=None, metavar="N", help="worker processes (default: all cores)")
    run.add_argument("--executor", default="process", metavar="process|inline|ray[:ADDRESS]")
    run.set_defaults(func=_run)

    report = actions.add_parser("report", help="write the study's table and figure from its stores")
    report.add_argument("--store", type=Path, nargs="+", default=[DEFAULT_STUDY_STORE], metavar="PATH")
    report.add_argument("--out", type=Path, required=True, metavar="DIR")
    report.set_defaults(func=_report)

    sample = actions.add_parser("sample", help=f"draw the study's design sample anew (shipped: {SAMPLE_FILE.name})")
    sample.add_argument("--out", type=Path, required=True, metavar="FILE")
    sample.set_defaults(func=_sample)
