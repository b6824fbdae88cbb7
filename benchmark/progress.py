"""Progress of `bench run`: live bars on a terminal, plain lines in a log, and the closing summary.

On a terminal :class:`RichReporter` shows one live bar per run. Anywhere else (a file, a pipe,
a CI log) :class:`LogReporter` writes whole lines, never cut: one when a run starts (or
"resumed at k of n"), one every :data:`LOG_EVERY_PERCENT` % of its evaluations, and one when it
ends; a run found already ended in the store is one line, "already finished, skipped".
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TextIO

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeRemainingColumn
from rich.table import Table

from morphbench.harness import RunSummary, Skipped, Utilisation
from morphbench.store import RunSpec

LOG_EVERY_PERCENT = 10
"""A run's progress is logged each time it passes another multiple of this share of its budget."""


def start_note(total: int, done: int) -> str:
    """How a run begins: ``"started, 0 of n"`` or ``"resumed at k of n"``."""
    return f"resumed at {done} of {total}" if done else f"started, 0 of {total}"


def ended_note(summary: RunSummary) -> str:
    """One line for a run that ends, or that was found already ended and skipped."""
    done = sum(summary.evaluations.values())
    total = summary.spec.budget * len(summary.spec.tasks)
    best = [b for b in summary.best.values() if b is not None]
    tail = f"{done} of {total}" + (f", best {max(best):.4g}" if best else "")
    if summary.status == Skipped.SKIPPED:
        return f"skipped: {short_reason(summary.reason)}"
    if summary.already_ended:
        return f"already {summary.status}, skipped ({tail})"
    return f"{summary.status}, {tail}, {summary.seconds:.1f} s"


def short_reason(reason: str | None) -> str:
    """A stored reason in one line: its first line, and its last when it is a traceback."""
    lines = [line.strip() for line in (reason or "").strip().splitlines() if line.strip()]
    if not lines:
        return ""
    if len(lines) == 1:
        return lines[0]
    return f"{lines[0].rstrip(':')}: {lines[-1]}"


class LogReporter:
    """Whole lines for logs: start, every :data:`LOG_EVERY_PERCENT` %, end (see the module doc).

    Args:
        stream: where the lines go (the CLI passes stderr).
    """

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.runs: dict[str, tuple[str, int, float, int, int]] = {}

    def __enter__(self) -> LogReporter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stream.flush()

    def _line(self, text: str) -> None:
        print(text, file=self.stream, flush=True)

    def run_started(self, spec: RunSpec, run_id: str, total: int, done: int) -> None:
        """Log the run's start, or where it resumes."""
        self.runs[run_id] = (spec.label(), total, time.perf_counter(), done, done * 100 // max(total, 1) // LOG_EVERY_PERCENT)
        self._line(f"{spec.label()}: {start_note(total, done)}")

    def progress(self, run_id: str, done: int, best: float | None) -> None:
        """Log a line when the run passes another :data:`LOG_EVERY_PERCENT` % of its evaluations."""
        label, total, start, first, step = self.runs[run_id]
        now_step = done * 100 // max(total, 1) // LOG_EVERY_PERCENT
        if now_step <= step or done >= total:
            return
        self.runs[run_id] = (label, total, start, first, now_step)
        rate = (done - first) / max(time.perf_counter() - start, 1e-9)
        best_text = "-" if best is None else f"{best:.4g}"
        self._line(f"{label}: {done} of {total} ({done * 100 // max(total, 1)} %), best {best_text}, {rate:.1f} eval/s")

    def run_ended(self, summary: RunSummary) -> None:
        """Log how the run ended (or that it was skipped)."""
        self._line(f"{summary.spec.label()}: {ended_note(summary)}")


class RichReporter:
    """One progress bar per run: evaluations done of budget, best fitness, evaluations/s, ETA."""

    def __init__(self, console: Console | None = None) -> None:
        self.console = console or Console(stderr=True)
        self.display = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("best {task.fields[best]}"),
            TextColumn("{task.fields[rate]} eval/s"),
            TimeRemainingColumn(),
            console=self.console,
            transient=False,
        )
        self.bars: dict[str, TaskID] = {}
        self.started: dict[str, tuple[float, int]] = {}

    def __enter__(self) -> RichReporter:
        self.display.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.display.stop()

    def run_started(self, spec: RunSpec, run_id: str, total: int, done: int) -> None:
        """Add the run's bar, starting at the evaluations already recorded."""
        label = escape(spec.label() + (f" ({start_note(total, done)})" if done else ""))
        self.bars[run_id] = self.display.add_task(label, total=total, completed=done, best="-", rate="-")
        self.started[run_id] = (time.perf_counter(), done)

    def progress(self, run_id: str, done: int, best: float | None) -> None:
        """Advance the run's bar."""
        start, first = self.started[run_id]
        elapsed = max(time.perf_counter() - start, 1e-9)
        rate = (done - first) / elapsed
        self.display.update(
            self.bars[run_id], completed=done, best="-" if best is None else f"{best:.4g}", rate=f"{rate:.1f}"
        )

    def run_ended(self, summary: RunSummary) -> None:
        """Finish the run's bar, or note a run that was not run."""
        if summary.run_id in self.bars:
            self.display.update(self.bars[summary.run_id], description=escape(f"{summary.spec.label()} [{summary.status}]"))
        else:
            self.console.print(f"{summary.spec.label()}: {ended_note(summary)}", markup=False, highlight=False, soft_wrap=True)


def utilisation_line(utilisation: Utilisation) -> str:
    """The closing line of `bench run`: how busy its workers were."""
    return (
        f"utilisation {utilisation.share * 100:.0f} %: {utilisation.cpu_seconds:.1f} s of evaluation CPU time "
        f"on {utilisation.workers} worker(s) in {utilisation.wall_seconds:.1f} s"
    )


def summary_table(summaries: Sequence[RunSummary]) -> Table:
    """The closing table: one row per (run, task)."""
    table = Table(title="bench run summary")
    for column in ("optimizer", "task", "seed", "status", "evaluations", "best", "invalid", "failed", "rejected", "seconds"):
        table.add_column(column, justify="right" if column in ("seed", "evaluations", "best", "invalid", "failed", "rejected", "seconds") else "left")
    for summary in summaries:
        for task in summary.spec.tasks:
            best = summary.best.get(task)
            table.add_row(
                escape(summary.spec.optimizer), escape(task), str(summary.spec.seed), summary.status,
                f"{summary.evaluations.get(task, 0)}/{summary.spec.budget}",
                "-" if best is None else f"{best:.4g}",
                str(summary.invalid), str(summary.failed), str(summary.rejected), f"{summary.seconds:.1f}",
            )
    return table
