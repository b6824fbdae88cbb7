"""The `bench` command: list plugins, run benchmarks, report and publish results, show designs.

    bench list [tasks|optimizers|protocols]
    bench run --task NAME [NAME ...] | all  --optimizer NAME [NAME ...]  [--budget 1000]
              [--seed S [S ...]] [--protocol NAME[:key=value,...]] [--param key=value]
              [--workers N] [--executor process | ray[:ADDRESS]] [--store PATH]
              [--concurrent-runs N] [--optimizer-processes N] [--drain-after DURATION]
    bench report --store PATH [PATH ...] --out DIR [--reference]
    bench leaderboard --store PATH [PATH ...] --out DIR [--reference]
    bench show --task NAME --design DIGITS [--png FILE | --gif FILE]
    bench show --store PATH --run ID --rank K [--png FILE | --gif FILE]
    bench verify --store PATH [PATH ...] | --reference [--sample N | --all]
    bench store upgrade PATH [PATH ...]
    bench reference pack STORE | shape | headline
    bench study run|report|sample ...
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import sqlite3
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

from morphbench import __version__
from morphbench.core import DEFAULT_SHAPE, parse_shape
from morphbench.executors import WORKER_MEMORY_BYTES, ExecutorError, make_executor, parse_executor, worker_limit
from morphbench.leaderboard.cli import register_commands as register_report_commands
from morphbench.reference_cli import register_commands as register_reference_commands
from morphbench.store_cli import register_commands as register_store_commands
from morphbench.study_cli import register_commands as register_study_commands
from morphbench.show import register_commands as register_show_command
from morphbench.verify import register_command as register_verify_command
from morphbench.harness import DEFAULT_PROTOCOL, STALL_LIMIT, PlanError, Skipped, execute, plan_runs
from morphbench.params import ParameterError, parse_assignments, parse_spec
from morphbench.registry import REGISTRIES
from morphbench.stopping import EXIT_INTERRUPTED, exit_status, ignore_further_stops, stopped_how, stops_raise
from morphbench.store import RunSpec, RunStatus, RunStore, StoreError

DEFAULT_STORE = Path("results") / "morphbench.sqlite"
EXIT_OK, EXIT_FAILED_RUNS, EXIT_USAGE = 0, 1, 2
OPTIMIZER_PROCESSES_HELP = ("run the open runs' optimizers in N local processes, so that N runs' optimizer work (GP fits, "
                            "VAE training, surrogate rollouts) proceeds at once; default 0: in this process")
DRAIN_AFTER_HELP = ("open no run after DURATION (5400, 90m, 1h30m): the open runs go on to their end and the "
                    "command ends with them, so a session with a time limit stops without interrupting runs")
LOG_WIDTH = 10_000
"""Line width of output that is not a terminal (logs, CI): wide enough that nothing is cut."""


def shape_argument(text: str) -> tuple[int, int]:
    """``--shape``'s type: :func:`morphbench.core.parse_shape`; the size limit is checked when the runs are planned."""
    try:
        return parse_shape(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


DURATION_UNITS = {"h": 3600.0, "m": 60.0, "s": 1.0}
"""The units of a ``--drain-after`` duration."""


def duration_argument(text: str) -> float:
    """``--drain-after``'s type: seconds from ``5400``, ``90m``, ``1h30m`` or ``45s``."""
    match = re.fullmatch(r"(?:(\d+(?:\.\d+)?)h)?(?:(\d+(?:\.\d+)?)m)?(?:(\d+(?:\.\d+)?)s?)?", text.strip())
    if not text.strip() or match is None:
        raise argparse.ArgumentTypeError(f"--drain-after must be a duration such as 5400, 90m or 1h30m, got {text!r}")
    return sum(float(value) * DURATION_UNITS[unit] for value, unit in zip(match.groups(), "hms") if value)


def at_least(flag: str, minimum: int = 1) -> Callable[[str], int]:
    """An argparse ``type`` for ``flag``: a whole number of at least ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} must be a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{flag} must be at least {minimum}, got {value}")
        return value

    return parse


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line naming the problem and where help is."""

    def error(self, message: str) -> Any:
        """Print ``PROG: MESSAGE (see PROG --help)`` and exit with code 2."""
        self.exit(EXIT_USAGE, f"{self.prog}: {message} (see {self.prog} --help)\n")


def writable_problem(path: Path) -> str | None:
    """Why a file cannot be written at ``path`` (its folder is created if missing), or ``None``."""
    try:
        if path.exists():
            if not path.is_file() or not os.access(path, os.W_OK):
                return f"{path} is not a file you may write"
            return None
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path.parent):
            return None
    except OSError as error:
        return f"cannot write in {path.parent} ({error.strerror or error})"


def _error(console: Console, message: str) -> None:
    console.print(message, style="red", markup=False, highlight=False, soft_wrap=True)


def _console(stderr: bool) -> Console:
    """A console whose lines are never cut: terminal width on a terminal, unlimited elsewhere."""
    stream = sys.stderr if stderr else sys.stdout
    return Console(stderr=stderr, soft_wrap=True, width=None if stream.isatty() else LOG_WIDTH)


def _capped_workers(console: Console, executor: str, workers: int | None) -> int | None:
    """``--workers``, capped at what this machine runs usefully (one line says so)."""
    if workers is None or executor.partition(":")[2]:
        return workers  # the default is every core; a joined Ray cluster has its own size
    limit = worker_limit()
    if workers > limit:
        console.print(
            f"bench run: --workers {workers} is more than this machine's {limit} usable worker(s) "
            f"(cores, and memory at {WORKER_MEMORY_BYTES // 2**20} MB each); using {limit}", style="yellow", markup=False, highlight=False,
        )
        return limit
    return workers


def _resume_command(args: argparse.Namespace) -> str:
    return "bench " + shlex.join(args.argv)


def _report_failures(console: Console, summaries: Sequence[Any], verbose: bool) -> None:
    from morphbench.progress import short_reason

    failed = 0
    for summary in summaries:
        if summary.status not in (RunStatus.FAILED, RunStatus.STALLED, Skipped.SKIPPED) or not summary.reason:
            continue
        failed += summary.status == RunStatus.FAILED
        reason = summary.reason if verbose else short_reason(summary.reason)
        console.print(f"{summary.spec.label()} {summary.status}: {reason}", style="yellow", markup=False, highlight=False)
    if failed:
        console.print(
            f"{failed} run(s) failed" + ("" if verbose else " (full reasons: add -v, or see excluded-runs.csv of bench report)")
            + "; add --retry-failed to resume them", style="yellow", markup=False, highlight=False,
        )


def _list(args: argparse.Namespace) -> int:
    console = Console()
    kinds = [args.kind] if args.kind else list(REGISTRIES)
    for kind in kinds:
        table = Table(title=kind)
        for column in ("name", "distribution", "version", "description"):
            table.add_column(column, overflow="fold")
        for entry in REGISTRIES[kind].entries():
            style = "red" if entry.error else None
            table.add_row(entry.name, entry.distribution, entry.version, entry.description, style=style)
        console.print(table)
    return EXIT_OK


def _run(args: argparse.Namespace) -> int:
    console = _console(stderr=True)
    try:
        protocol, protocol_params = parse_spec(args.protocol)
        optimizer_params = parse_assignments(args.param, "--param")
        specs = plan_runs(
            optimizers=args.optimizer, tasks=args.task, seeds=args.seed, budget=args.budget,
            protocol=protocol, protocol_params=protocol_params, optimizer_params=optimizer_params,
            shape=args.shape,
        )
    except (PlanError, ParameterError) as error:
        _error(console, f"bench run: {error}")
        return EXIT_USAGE
    return execute_specs(
        specs, console, "bench run", args.store, args.executor, args.workers, _resume_command(args),
        stall_limit=args.stall_limit, retry_failed=args.retry_failed, verbose=args.verbose,
        concurrent_runs=args.concurrent_runs, optimizer_processes=args.optimizer_processes,
        drain_after=args.drain_after,
    )


def _ended_runs(store: RunStore, specs: Sequence[RunSpec]) -> int:
    """How many of ``specs`` the store holds as ended (finished or stalled): what a resumed
    command will only report."""
    status = {run.run_id: run.status for run in store.runs()}
    return sum(1 for spec in specs if spec.run_id in status and status[spec.run_id].is_complete())


def execute_specs(
    specs: Sequence[Any],
    console: Console,
    command: str,
    store_path: Path,
    executor_kind: str,
    workers: int | None,
    resume_command: str,
    stall_limit: int = STALL_LIMIT,
    retry_failed: bool = False,
    verbose: bool = False,
    concurrent_runs: int | None = None,
    optimizer_processes: int = 0,
    drain_after: float | None = None,
) -> int:
    """Run (or resume) planned ``specs`` into the store at ``store_path``, as `bench run` does.

    Opens the store and the executor (one line and exit 2 when either cannot be had), shows
    progress, prints the summary, the utilisation line and each failed run, and turns Ctrl-C
    (exit 130) or SIGTERM (exit 143) into one line naming what was kept and ``resume_command``.
    Returns the command's exit status.
    """
    from morphbench.progress import LogReporter, RichReporter, summary_table, utilisation_line

    problem = writable_problem(store_path)
    if problem:
        _error(console, f"{command}: --store {store_path}: {problem}; choose a writable --store PATH")
        return EXIT_USAGE
    try:
        parse_executor(executor_kind)
    except ValueError as error:
        _error(console, f"{command}: {error}")
        return EXIT_USAGE
    try:
        store = RunStore(store_path)
    except StoreError as error:
        _error(console, f"{command}: {error}")
        return EXIT_USAGE
    except (OSError, sqlite3.Error) as error:
        _error(console, f"{command}: cannot write the store {store_path} ({error}); choose a writable --store PATH")
        return EXIT_USAGE
    try:
        executor = make_executor(executor_kind, _capped_workers(console, executor_kind, workers))
    except (ValueError, ImportError, ExecutorError) as error:
        store.close()
        _error(console, f"{command}: {error}")
        return EXIT_USAGE
    ended = _ended_runs(store, specs)
    console.print(f"morphbench {__version__}: {len(specs)} run(s) into {store_path} on {executor.workers} worker(s)"
                  + (f"; {ended} of them already ended" if ended else ""), markup=False, highlight=False)
    reporter = RichReporter(console) if console.is_terminal else LogReporter(sys.stderr)
    try:
        with stops_raise(), store, executor, reporter:
            summaries = execute(
                specs, store, executor, reporter, stall_limit=stall_limit, retry_failed=retry_failed,
                concurrent_runs=concurrent_runs, optimizer_processes=optimizer_processes, drain_after=drain_after,
            )
    except KeyboardInterrupt as stop:  # Ctrl-C, or SIGTERM (Terminated): every open run's lease is released
        ignore_further_stops()
        with RunStore(store_path, readonly=True) as kept:
            evaluations = sum(len(kept.evaluations(spec.run_id)) for spec in specs)
        _error(console, f"{command}: {stopped_how(stop)}; {evaluations} evaluation(s) of these runs are kept in "
                        f"{store_path}; resume with: {resume_command}")
        return exit_status(stop)
    except ExecutorError as error:
        _error(console, f"{command}: {error}; the runs' records are kept, rerun the same command to resume")
        return EXIT_FAILED_RUNS
    _console(stderr=False).print(summary_table(summaries))
    console.print(utilisation_line(summaries.utilisation), markup=False, highlight=False)
    _report_failures(console, summaries, verbose)
    return EXIT_FAILED_RUNS if any(s.status == RunStatus.FAILED for s in summaries) else EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """The `bench` argument parser with every subcommand."""
    parser = _Parser(prog="bench", description="morphbench: benchmark soft-robot morphology optimizers")
    parser.add_argument("--version", action="version", version=f"morphbench {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)

    listing = commands.add_parser("list", help="list registered tasks, optimizers and protocols")
    listing.add_argument("kind", nargs="?", choices=list(REGISTRIES))
    listing.set_defaults(func=_list)

    run = commands.add_parser("run", help="run (or resume) benchmarks into a run store")
    run.add_argument("--task", nargs="+", required=True, metavar="NAME", help="task names, or all (every robot task)")
    run.add_argument("--optimizer", nargs="+", required=True, metavar="NAME")
    run.add_argument("--budget", type=int, default=1000, help="distinct evaluations per task (default 1000)")
    run.add_argument("--seed", type=int, nargs="+", default=[0], metavar="S", help="run seeds (default 0)")
    run.add_argument(
        "--protocol", default=DEFAULT_PROTOCOL, metavar="NAME[:key=value,...]",
        help=f"evaluation protocol of robot tasks (default {DEFAULT_PROTOCOL})",
    )
    run.add_argument(
        "--param", action="append", default=[], metavar="key=value",
        help="optimizer parameter, repeatable; optimizer.key=value applies to one optimizer only",
    )
    run.add_argument(
        "--workers", type=at_least("--workers"), default=None, metavar="N",
        help="worker processes (default: all cores; more than the cores are capped)",
    )
    run.add_argument("--executor", default="process", metavar="process|inline|ray[:ADDRESS]")
    run.add_argument("--store", type=Path, default=DEFAULT_STORE, metavar="PATH", help=f"run store (default {DEFAULT_STORE})")
    run.add_argument("--shape", type=shape_argument, default=DEFAULT_SHAPE, metavar="ROWSxCOLS", help="design shape (default 5x5)")
    run.add_argument(
        "--stall-limit", type=at_least("--stall-limit"), default=STALL_LIMIT, metavar="N",
        help=f"stop a run after N generations without a new design (default {STALL_LIMIT})",
    )
    run.add_argument("--retry-failed", action="store_true", help="resume runs recorded as failed")
    run.add_argument(
        "--concurrent-runs", type=at_least("--concurrent-runs"), default=None, metavar="N",
        help="keep N runs open at once (1: one after another); default: open another run whenever a worker would idle",
    )
    run.add_argument("--optimizer-processes", type=at_least("--optimizer-processes", 0), default=0, metavar="N",
                     help=OPTIMIZER_PROCESSES_HELP)
    run.add_argument("--drain-after", type=duration_argument, default=None, metavar="DURATION", help=DRAIN_AFTER_HELP)
    run.add_argument("-v", "--verbose", action="store_true", help="show failed runs' full reasons (tracebacks)")
    run.set_defaults(func=_run)

    register_report_commands(commands)
    register_show_command(commands)
    register_verify_command(commands)
    register_store_commands(commands)
    register_reference_commands(commands)
    register_study_commands(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `bench` console script and `python -m morphbench`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        print(f"bench {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except ExecutorError as error:
        print(f"bench {args.command}: {error}", file=sys.stderr)
        return EXIT_FAILED_RUNS
    except OSError as error:
        where = f" {error.filename}" if error.filename else ""
        print(f"bench {args.command}: cannot use{where}: {error.strerror or error}; "
              "check that the path exists and that you may write there", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
