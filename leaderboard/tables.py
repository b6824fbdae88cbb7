"""Result tables and their Markdown, CSV, LaTeX (booktabs), HTML and JSON forms.

A :class:`Table` holds rows of :class:`Cell` (the shown text, the number behind it and its
marks: the best entry of each column, and entries significantly worse than that best one), and
below the methods, footer rows that describe the columns themselves (the protocol's agreement
with the paper preset on each task, where a task it does not discriminate is marked).
Every table carries notes naming the protocol, budget, design shape, seeds and morphbench
version of the runs it comes from. Texts from the stores (method and task names) are escaped
for every format: HTML-escaped in HTML and Markdown, LaTeX-escaped in LaTeX, and guarded
against spreadsheet formulas in CSV.
"""

from __future__ import annotations

import csv
import html
import io
import itertools
import json
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from morphbench.leaderboard.defaults import ALPHA, POOL_RUNS, POOL_SEEDS
from morphbench.leaderboard.inference import MIN_RUNS_FOR_INTERVALS, Interval
from morphbench.leaderboard.loading import parameters_text
from morphbench.leaderboard.metrics import FINAL_BEST, MEDIAN_FITNESS, KeyResult, diversity_metric, reach_metric
from morphbench.leaderboard.naming import file_stem
from morphbench.leaderboard.statistics import KeyStatistics, significantly_worse, smallest_p
from morphbench.states import VerificationStatus

TABLE_FORMATS: tuple[str, ...] = ("md", "csv", "tex", "html", "json")
"""Every format a table is written in."""
WORSE_MARK = "†"
"""Marks an entry worse than its column's best with a Holm-corrected rank-sum p below ALPHA."""
THIN_MARK = "‡"
"""Marks an entry resting on fewer than MIN_RUNS_FOR_INTERVALS runs: its interval understates the uncertainty."""
UNDISCRIMINATING_MARK = "§"
"""Marks a task column whose protocol does not discriminate designs there (see
:data:`morphbench.leaderboard.protocol_fidelity.AGREEMENT_THRESHOLD`)."""
THIN_LEGEND = (f"{THIN_MARK}: fewer than {MIN_RUNS_FOR_INTERVALS} runs; a bootstrap over so few runs cannot show "
               "variation they did not see, so the interval is too narrow: run more seeds.")
AVERAGE_RANK = "avg. rank"
SIGNIFICANT_DIGITS = 4
SPREAD_DIGITS = 2
"""Significant digits of a standard deviation: more would claim a precision three runs do not have."""
INTERVAL_DIGITS = 3
"""Significant digits of an interval's ends."""
ROUNDING_NOISE = 1e-9
"""A standard deviation below this fraction of the mean is floating-point noise of equal values: shown as 0."""
_LATEX_SPECIAL = {
    "\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_",
    "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}",
}
_MARKDOWN_SPECIAL = "\\`*_[]|"
_MARKDOWN_TAG_START = re.compile(r"<(?=[A-Za-z/!?])")
_SPREADSHEET_FORMULA = ("=", "+", "-", "@", "\t", "\r")


@dataclass(frozen=True)
class Cell:
    """One entry of a table.

    Attributes:
        text: what is shown.
        value: the number behind it (``None`` when not available).
        best: the best entry of its column.
        worse: significantly worse than the best entry of its column.
        thin: rests on fewer runs than an interval needs (:data:`MIN_RUNS_FOR_INTERVALS`).
        undiscriminating: a footer cell of a task whose protocol does not discriminate designs
            there (:data:`UNDISCRIMINATING_MARK`).
    """

    text: str
    value: float | None = None
    best: bool = False
    worse: bool = False
    thin: bool = False
    undiscriminating: bool = False

    def marks(self) -> str:
        """The cell's marks as words: ``best``, ``worse``, ``thin``, ``undiscriminating``, space-separated."""
        return " ".join(name for name, on in (("best", self.best), ("worse", self.worse), ("thin", self.thin),
                                              ("undiscriminating", self.undiscriminating)) if on)


@dataclass
class Table:
    """A table of methods (rows) against columns (tasks or metrics).

    Attributes:
        name: file stem, e.g. ``final-best-fitness``.
        title: caption title.
        header: the row-label column's name followed by the column names.
        rows: ``(row label, cells)``, one cell per column.
        notes: provenance and legend, one sentence each.
        footer: ``(row label, cells)`` shown after the methods: rows about the columns, not methods.
    """

    name: str
    title: str
    header: list[str]
    rows: list[tuple[str, list[Cell]]]
    notes: list[str] = field(default_factory=list)
    footer: list[tuple[str, list[Cell]]] = field(default_factory=list)

    def to_markdown(self) -> str:
        """A GitHub-flavoured Markdown table with a bold best entry per column and the notes below."""
        def row(items: Sequence[str]) -> str:
            return "| " + " | ".join(items) + " |"

        def cell(c: Cell) -> str:
            text = escape_markdown(c.text)
            text = f"**{text}**" if c.best else text
            return (text + (WORSE_MARK if c.worse else "") + (THIN_MARK if c.thin else "")
                    + (UNDISCRIMINATING_MARK if c.undiscriminating else ""))

        lines = [f"**{escape_markdown(self.title)}**", "", row([escape_markdown(h) for h in self.header]),
                 row(["---"] + ["---:"] * (len(self.header) - 1))]
        lines += [row([escape_markdown(label)] + [cell(c) for c in cells]) for label, cells in self.rows]
        lines += [row([f"*{escape_markdown(label)}*"] + [cell(c) for c in cells]) for label, cells in self.footer]
        for note in self.notes:
            lines += ["", escape_markdown(note)]
        return "\n".join(lines) + "\n"

    def to_csv(self) -> str:
        """CSV: the row label, then per column its number and its marks (``best``, ``worse``, ``thin``,
        ``undiscriminating``).

        The footer rows follow the methods' rows; the notes follow as ``# ``-prefixed lines after the data.
        """
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow([safe_csv_text(self.header[0])]
                        + [safe_csv_text(f"{h}{suffix}") for h in self.header[1:] for suffix in ("", " mark")])
        for label, cells in [*self.rows, *self.footer]:
            values: list[str] = [safe_csv_text(label)]
            for c in cells:
                values.append("" if c.value is None else repr(float(c.value)))
                values.append(c.marks())
            writer.writerow(values)
        for note in self.notes:
            writer.writerow([safe_csv_text(f"# {note}")])
        return out.getvalue()

    def to_latex(self) -> str:
        """A booktabs ``table`` with the best entry per column in bold and a caption with the notes."""
        columns = "l" + "r" * (len(self.header) - 1)

        def cell(c: Cell) -> str:
            text = escape_latex(c.text)
            text = rf"\textbf{{{text}}}" if c.best else text
            return (text + (r"$^{\dagger}$" if c.worse else "") + (r"$^{\ddagger}$" if c.thin else "")
                    + (r"$^{\S}$" if c.undiscriminating else ""))

        lines = [
            r"\begin{table}[t]", r"\centering",
            rf"\caption{{{escape_latex(self.title)}. {' '.join(escape_latex(n) for n in self.notes)}}}",
            rf"\begin{{tabular}}{{{columns}}}", r"\toprule",
            " & ".join(escape_latex(h) for h in self.header) + r" \\", r"\midrule",
        ]
        lines += [" & ".join([escape_latex(label)] + [cell(c) for c in cells]) + r" \\" for label, cells in self.rows]
        if self.footer:
            lines.append(r"\midrule")
            lines += [" & ".join([rf"\textit{{{escape_latex(label)}}}"] + [cell(c) for c in cells]) + r" \\"
                      for label, cells in self.footer]
        lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
        return "\n".join(lines) + "\n"

    def to_html(self, table_id: str | None = None, css_class: str = "results") -> str:
        """An HTML ``<table>`` (every text escaped) with a caption and the notes in a footer."""
        attributes = f' class="{html.escape(css_class)}"'
        if table_id:
            attributes += f' id="{html.escape(table_id)}"'

        def cell(c: Cell) -> str:
            text = html.escape(c.text)
            classes = [name for name, on in (("best", c.best), ("worse", c.worse)) if on]
            if c.best:
                text = f"<strong>{text}</strong>"
            if c.worse:
                text += f'<sup title="worse than the best (p &lt; {ALPHA:g})">{WORSE_MARK}</sup>'
            if c.thin:
                text += f'<sup title="fewer than {MIN_RUNS_FOR_INTERVALS} runs">{THIN_MARK}</sup>'
            if c.undiscriminating:
                text += f'<sup title="the protocol does not discriminate designs here">{UNDISCRIMINATING_MARK}</sup>'
            class_attribute = f' class="{" ".join(classes)}"' if classes else ""
            return f"<td{class_attribute}>{text}</td>"

        lines = [f"<table{attributes}>", f"<caption>{html.escape(self.title)}</caption>",
                 "<thead><tr>" + "".join(f'<th scope="col">{html.escape(h)}</th>' for h in self.header) + "</tr></thead>",
                 "<tbody>"]
        for label, cells in self.rows:
            lines.append(f'<tr><th scope="row">{html.escape(label)}</th>' + "".join(cell(c) for c in cells) + "</tr>")
        for label, cells in self.footer:
            lines.append(f'<tr class="about-columns"><th scope="row"><em>{html.escape(label)}</em></th>'
                         + "".join(cell(c) for c in cells) + "</tr>")
        lines.append("</tbody>")
        if self.notes:
            notes = "<br>".join(html.escape(n) for n in self.notes)
            lines.append(f'<tfoot><tr><td colspan="{len(self.header)}">{notes}</td></tr></tfoot>')
        lines.append("</table>")
        return "\n".join(lines) + "\n"

    def to_json(self) -> dict[str, Any]:
        """Plain data: title, header, rows and footer rows (label and cells with text, value and marks), notes."""
        def rows(items: list[tuple[str, list[Cell]]]) -> list[dict[str, Any]]:
            return [
                {"label": label, "cells": [
                    {"text": c.text, "value": None if c.value is None or not math.isfinite(c.value) else c.value,
                     "best": c.best, "worse": c.worse, "thin": c.thin, "undiscriminating": c.undiscriminating}
                    for c in cells]}
                for label, cells in items
            ]

        return {
            "name": self.name,
            "title": self.title,
            "header": list(self.header),
            "rows": rows(self.rows),
            "footer": rows(self.footer),
            "notes": list(self.notes),
        }

    def write(self, folder: str | os.PathLike[str], formats: Sequence[str] = TABLE_FORMATS) -> list[str]:
        """Write the table as ``<folder>/<name>.<format>`` for each format; returns the file names."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        render = {"md": self.to_markdown, "csv": self.to_csv, "tex": self.to_latex, "html": self.to_html,
                  "json": lambda: json.dumps(self.to_json(), indent=1, ensure_ascii=False) + "\n"}
        names = []
        for extension in formats:
            name = f"{self.name}.{extension}"
            (folder / name).write_text(render[extension](), encoding="utf-8")
            names.append(name)
        return names


def escape_markdown(text: str) -> str:
    """Text safe in a Markdown table cell, on one line: ``&`` and ``>`` HTML-escaped, ``<`` escaped
    where it could open an HTML tag or comment (before a letter, ``/``, ``!`` or ``?``; so
    ``p < 0.05`` stays readable in the source), Markdown punctuation backslashed."""
    text = " ".join(text.split()).replace("&", "&amp;").replace(">", "&gt;")
    text = _MARKDOWN_TAG_START.sub("&lt;", text)
    return "".join(f"\\{ch}" if ch in _MARKDOWN_SPECIAL else ch for ch in text)


def escape_latex(text: str) -> str:
    """Text safe in LaTeX: every special character replaced by its command."""
    return "".join(_LATEX_SPECIAL.get(ch, ch) for ch in " ".join(text.split()))


def safe_csv_text(text: str) -> str:
    """A text cell that a spreadsheet will not run as a formula."""
    return f"'{text}" if text.startswith(_SPREADSHEET_FORMULA) else text


def format_number(value: float | None) -> str:
    """Four significant digits, ``n/a`` for a missing value."""
    if value is None or math.isnan(value):
        return "n/a"
    return f"{value:.{SIGNIFICANT_DIGITS}g}"


def plural(count: int, noun: str) -> str:
    """``1 run``, ``3 runs``."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


def interval_text(interval: Interval | None) -> str:
    """``1.234 [1.1, 1.4]``: the estimate and its interval; ``n/a`` without one."""
    if interval is None or math.isnan(interval.value):
        return "n/a"
    return (f"{format_number(interval.value)} [{interval.low:.{INTERVAL_DIGITS}g}, "
            f"{interval.high:.{INTERVAL_DIGITS}g}]")


def steps_text(steps: int | None) -> str:
    """Simulator steps in a table: the count, or ``n/a`` when the records do not hold it (never 0)."""
    return "n/a" if steps is None else f"{steps:,}".replace(",", " ")


def provenance_notes(result: KeyResult) -> list[str]:
    """The sentence naming where a table's numbers come from."""
    seeds = ", ".join(str(s) for s in result.seeds)
    return [f"Runs with {result.key.label()} per task; seeds {seeds}; {plural(len(result.runs), 'run')}; "
            f"morphbench {'; '.join(result.versions)}."]


def mark_best(cells: list[Cell], higher_is_better: bool) -> list[Cell]:
    """The cells with the best value (highest or lowest) marked best."""
    values = [c.value for c in cells if c.value is not None and math.isfinite(c.value)]
    if not values:
        return cells
    best = max(values) if higher_is_better else min(values)
    return [Cell(c.text, c.value, best=c.value is not None and c.value == best, worse=c.worse, thin=c.thin)
            for c in cells]


def column_major(columns: list[list[Cell]]) -> list[list[Cell]]:
    """Rows of cells from columns of cells."""
    return [list(row) for row in zip(*columns)] if columns else []


def metric_table(result: KeyResult, statistics: KeyStatistics, metric: str, alpha: float = ALPHA) -> Table:
    """Methods against tasks for one metric, with each method's average rank over tasks.

    Final best fitness shows mean ± standard deviation over runs; median fitness the median of
    all evaluations; both carry the rank-sum marks. Diversity shows the mean pairwise Hamming
    distance with the number of the method's designs in the pooled top; evaluations-to-reach
    the median over runs with how many runs reached the threshold.
    """
    higher = result.metrics[metric]
    labels = list(result.methods)
    columns: list[list[Cell]] = []
    for task, task_result in result.tasks.items():
        values = {m: (task_result.methods[m].value(metric) if m in task_result.methods else None) for m in labels}
        worse = {m: False for m in labels}
        if metric in statistics.pairwise.get(task, {}):
            worse.update(significantly_worse(statistics.pairwise[task][metric],
                                             {m: v for m, v in values.items() if m in task_result.methods},
                                             higher, alpha))
        column = []
        for m in labels:
            if m not in task_result.methods:
                column.append(Cell("—"))
                continue
            column.append(Cell(_metric_text(task_result.methods[m], metric), values[m], worse=worse[m]))
        columns.append(mark_best(column, higher))
    ranks = [Cell(format_number(result.average_ranks[metric].get(m)), result.average_ranks[metric].get(m)) for m in labels]
    columns.append(mark_best(ranks, higher_is_better=False))
    rows = list(zip(labels, column_major(columns)))
    notes = provenance_notes(result) + [_legend(metric, result, alpha)]
    return Table(_slug(metric), metric.capitalize(), ["method", *result.tasks, AVERAGE_RANK], rows, notes)


def _metric_text(method: Any, metric: str) -> str:
    if metric == FINAL_BEST:
        best = method.final_best
        std = float(np.std(best, ddof=1)) if len(best) > 1 else 0.0
        if std <= ROUNDING_NOISE * max(1.0, abs(float(np.mean(best)))):
            std = 0.0
        spread = f" ± {std:.{SPREAD_DIGITS}g}" if len(best) > 1 else ""
        return f"{format_number(float(np.mean(best)))}{spread}"
    if metric == MEDIAN_FITNESS:
        return format_number(float(np.median(method.fitness)))
    for percent, value in method.diversity.items():
        if metric == diversity_metric(percent):
            return "n/a" if value is None else f"{value:.2f} ({method.n_in_top[percent]})"
    for fraction, counts in method.reach.items():
        if metric == reach_metric(fraction):
            reached = int(np.isfinite(counts).sum())
            median = float(np.median(counts))
            shown = "never" if math.isinf(median) else f"{median:g}"
            return f"{shown} ({reached}/{len(counts)})"
    raise KeyError(f"unknown metric {metric!r}")


def _legend(metric: str, result: KeyResult, alpha: float) -> str:
    best = "highest" if result.metrics[metric] else "lowest"
    text = f"Bold: the {best} entry of each column (lowest average rank)."
    if metric == FINAL_BEST:
        text += " Entries are mean ± standard deviation over runs."
    elif metric == MEDIAN_FITNESS:
        text += " Entries are the median fitness of every evaluation, invalid designs included."
    elif metric.startswith("diversity"):
        text += " " + diversity_legend(result)
    else:
        text += (" Entries are the median number of evaluations over runs to reach the threshold "
                 "(worst valid fitness + fraction x (best known - worst)), with the runs that reached it.")
    if metric == FINAL_BEST:
        text += (f" {WORSE_MARK}: worse than the column's best, Wilcoxon rank-sum test over runs with Holm "
                 f"correction, p < {alpha:g}. Interval estimates over runs: tables final-best-mean, final-best-iqm.")
    if metric == MEDIAN_FITNESS:
        text += (f" {WORSE_MARK}: the paper's test, a Wilcoxon rank-sum test on every evaluation with Holm "
                 f"correction, p < {alpha:g}; it treats the evaluations as independent samples, which they are not "
                 "(a run's evaluations depend on each other), so it finds differences far too readily.")
    if metric == FINAL_BEST:
        sizes = [len(m.final_best) for t in result.tasks.values() for m in t.methods.values()]
        if sizes and smallest_p(max(sizes), max(sizes)) >= alpha:
            text += (f" With at most {max(sizes)} runs per method no difference of final best fitness can reach "
                     f"p < {alpha:g} (smallest possible p {smallest_p(max(sizes), max(sizes)):.2g}): run more seeds.")
    return text


def diversity_legend(result: KeyResult) -> str:
    """How the diversity entries were computed, and why two top-k % entries may be equal."""
    pooling = next(iter(result.tasks.values())).pooling if result.tasks else POOL_RUNS
    if pooling == POOL_SEEDS:
        text = ("Entries are the mean pairwise Hamming distance (cells) among the method's designs in the top k % "
                "of every run of every method pooled (seeds pooled), with their number; n/a: fewer than two.")
    else:
        text = ("Entries are the mean over runs of the mean pairwise Hamming distance (cells) among the designs in "
                "the run's own top k % of valid evaluations, with the designs in those tops over all runs; runs "
                "with fewer than two top designs are left out (n/a: every run).")
    ties = tie_notes(result)
    return text + (" " + " ".join(ties) if ties else "")


def tie_notes(result: KeyResult) -> list[str]:
    """Sentences saying where two top-k % pools hold the same designs because of ties at the cut-off."""
    notes = []
    for task, task_result in result.tasks.items():
        percents = sorted({p for m in task_result.methods.values() for p in m.pool_sizes}, reverse=True)
        for wide, narrow in itertools.pairwise(percents):
            same = sum(int((m.pool_sizes[wide] == m.pool_sizes[narrow]).sum()) for m in task_result.methods.values())
            pools = sum(len(m.pool_sizes[wide]) for m in task_result.methods.values())
            if same:
                notes.append(f"On {task} the top {wide:g} % and top {narrow:g} % pools are the same designs in "
                             f"{same} of {plural(pools, 'pool')}: evaluations tie at the cut-off fitness and every "
                             "evaluation tied with the last one kept is kept, so those entries are equal.")
    return notes


def rank_table(result: KeyResult, metric: str) -> Table:
    """Each method's rank on every task for one metric (1 = best), with the average over tasks."""
    labels = list(result.methods)
    columns = []
    for task_result in result.tasks.values():
        ranks = [task_result.ranks[metric].get(m) for m in labels]
        columns.append(mark_best([Cell("—") if r is None else Cell(format_number(r), r) for r in ranks],
                                  higher_is_better=False))
    averages = [result.average_ranks[metric].get(m) for m in labels]
    columns.append(mark_best([Cell(format_number(r), r) for r in averages], higher_is_better=False))
    rows = list(zip(labels, column_major(columns)))
    notes = provenance_notes(result) + [
        f"Rank of each method on each task by {metric} (1 = best; ties share the mean rank; n/a ranks last; "
        "—: the method did not run the task). Bold: the best rank of each column."]
    return Table(f"ranks-{_slug(metric)}", f"Ranks per task: {metric}", ["method", *result.tasks, AVERAGE_RANK],
                 rows, notes)


def ranking_table(result: KeyResult) -> Table:
    """The overall ranking: each method's average rank over tasks for every metric, best first."""
    labels = sorted(result.methods, key=lambda m: (result.average_ranks[FINAL_BEST].get(m, math.inf), m))
    columns = []
    for metric in result.metrics:
        ranks = [result.average_ranks[metric].get(m) for m in labels]
        columns.append(mark_best([Cell(format_number(r), r) for r in ranks], higher_is_better=False))
    tasks_run = [Cell(str(sum(m in t.methods for t in result.tasks.values())),
                      float(sum(m in t.methods for t in result.tasks.values()))) for m in labels]
    columns.append(tasks_run)
    columns += cost_columns(result, labels)
    rows = list(zip(labels, column_major(columns)))
    notes = provenance_notes(result) + [
        "Average rank over tasks (1 = best; ties share the mean rank; n/a ranks last); methods sorted by "
        "final best fitness. Bold: the best average rank of each column. " + COST_LEGEND]
    return Table("ranking", "Overall ranking", ["method", *result.metrics, "tasks", *COST_HEADER], rows, notes)


COST_HEADER: tuple[str, ...] = ("evaluations", "simulator steps", "CPU s")
COST_LEGEND = ("Cost: evaluations charged; simulator steps of the evaluations (their recorded env_steps) plus the "
               "runs' surrogate steps (optimizer rollouts outside evaluations), n/a where the records do not hold "
               "them; CPU s: the evaluations' seconds.")


def method_cost(result: KeyResult, label: str) -> tuple[int, int | None, float]:
    """A method's evaluations, simulator steps (``None``: not recorded) and CPU seconds over the key."""
    methods = [t.methods[label] for t in result.tasks.values() if label in t.methods]
    evaluations = sum(m.n_evaluations for m in methods)
    seconds = sum(m.seconds for m in methods)
    steps: int | None = None
    if all(m.env_steps is not None for m in methods):
        surrogate = [run.surrogate_steps for run in result.runs if result.methods[label] == run.method]
        steps = None if any(s is None for s in surrogate) else sum(m.env_steps for m in methods) + sum(surrogate)
    return evaluations, steps, seconds


def cost_columns(result: KeyResult, labels: Sequence[str]) -> list[list[Cell]]:
    """The cost columns (:data:`COST_HEADER`) of ``labels`` over the whole key."""
    costs = [method_cost(result, label) for label in labels]
    return [
        [Cell(str(e), float(e)) for e, _, _ in costs],
        [Cell(steps_text(s), None if s is None else float(s)) for _, s, _ in costs],
        [Cell(f"{c:.4g}", c) for _, _, c in costs],
    ]


def critical_difference_table(result: KeyResult, statistics: KeyStatistics) -> Table | None:
    """The Friedman/Nemenyi analysis as a table, or ``None`` when it was not possible."""
    cd = statistics.critical_difference
    if cd is None:
        return None
    order = np.argsort(cd.average_ranks, kind="stable")
    ranks = [Cell(format_number(float(cd.average_ranks[i])), float(cd.average_ranks[i])) for i in order]
    rows = list(zip([cd.labels[i] for i in order], [[c] for c in mark_best(ranks, higher_is_better=False)]))
    notes = provenance_notes(result) + [
        f"Friedman test over {cd.n_blocks} tasks on the mean final best fitness: chi-square {cd.statistic:.3g}, "
        f"p = {cd.p_value:.3g}. Nemenyi critical difference at alpha {cd.alpha:g}: {cd.cd:.3g}."
    ] + ([statistics.critical_difference_note] if statistics.critical_difference_note else [])
    return Table("critical-difference", "Average rank of final best fitness (Friedman/Nemenyi)",
                 ["method", AVERAGE_RANK], rows, notes)


NOT_CHECKED = "not checked"
"""The verification entry of a run no verification looked at."""


def check_verification(verification: Mapping[str, str] | None) -> dict[str, VerificationStatus]:
    """The verification statuses by run id (each a :class:`~morphbench.states.VerificationStatus`
    or its value), checked; ``ValueError`` naming a bad status."""
    if verification is None:
        return {}
    checked: dict[str, VerificationStatus] = {}
    for run_id, status in verification.items():
        member = VerificationStatus.parse(status)
        if member is None:
            raise ValueError(f"verification of run {str(run_id)[:40]!r} is {str(status)[:40]!r}, "
                             f"expected one of {', '.join(VerificationStatus)}")
        checked[run_id] = member
    return checked


def runs_table(result: KeyResult, verification: Mapping[str, str] | None = None) -> Table:
    """Every run of the key with what is needed to trust and redo it, and its verification status."""
    statuses = check_verification(verification)
    header = ["run", "optimizer", "parameters", "tasks", "seed", "status", "verification", "evaluations",
              "surrogate steps", "simulator", "task versions", "optimizer version", "morphbench", "git revision",
              "store"]
    rows = []
    for run in result.runs:
        spec, provenance = run.record.spec, run.record.provenance
        versions = " ".join(f"{task} {run.task_version(task)}" for task in spec.tasks)
        cells = [spec.optimizer, parameters_text(run.method.params) or "defaults", " ".join(spec.tasks),
                 str(spec.seed), run.record.status, statuses.get(run.run_id, NOT_CHECKED), str(run.n_evaluations),
                 steps_text(run.surrogate_steps), run.sim_version, versions, provenance.optimizer_version,
                 provenance.morphbench_version, provenance.git_revision, run.store.name]
        rows.append((run.run_id, [Cell(text) for text in cells]))
    notes = provenance_notes(result) + [(
        "Verification (docs/verify.md): verified (every check passed and every re-evaluated record reproduced), "
        "failed (a record differed or a check found a problem), unverified (the records could not be "
        f"re-evaluated here, e.g. the task or protocol is not installed), {NOT_CHECKED} (no verification was asked for). "
        "Simulator and task versions as each run recorded them (unknown: not recorded).")]
    return Table("runs", "Runs", header, rows, notes)


def task_table(result: KeyResult, statistics: KeyStatistics, task: str, alpha: float = ALPHA) -> Table:
    """Every metric for one task: methods against metrics, with the rank-sum marks."""
    task_result = result.tasks[task]
    labels = list(task_result.methods)
    columns = []
    for metric, higher in result.metrics.items():
        values = {m: task_result.methods[m].value(metric) for m in labels}
        worse = {m: False for m in labels}
        if metric in statistics.pairwise.get(task, {}):
            worse.update(significantly_worse(statistics.pairwise[task][metric], values, higher, alpha))
        column = [Cell(_metric_text(task_result.methods[m], metric), values[m], worse=worse[m]) for m in labels]
        columns.append(mark_best(column, higher))
    methods = [task_result.methods[m] for m in labels]
    for name, interval in (("mean [95 % CI]", "final_mean"), ("IQM [95 % CI]", "final_iqm"),
                           ("QD-score", "qd_score"), ("coverage", "coverage")):
        column = [Cell(interval_text(getattr(m, interval)), getattr(m, interval).value,
                       thin=m.n_runs < MIN_RUNS_FOR_INTERVALS) for m in methods]
        columns.append(mark_best(column, higher_is_better=True))
    columns.append([Cell(str(m.n_runs), float(m.n_runs)) for m in methods])
    for count in ("n_invalid", "n_failed", "n_evaluations"):
        values = [getattr(m, count) for m in methods]
        columns.append([Cell(str(v), float(v)) for v in values])
    columns.append([Cell(steps_text(m.env_steps), None if m.env_steps is None else float(m.env_steps)) for m in methods])
    columns.append([Cell(f"{m.seconds:.4g}", m.seconds) for m in methods])
    rows = list(zip(labels, column_major(columns)))
    notes = provenance_notes(result) + [
        f"Task {task_result.name}, version {task_result.version}. Best known fitness "
        f"{format_number(task_result.best_known)}; worst valid fitness {format_number(task_result.low)} (the "
        f"QD-score offset). Bold: the best entry of each column. {WORSE_MARK}: worse than the column's best, "
        f"Wilcoxon rank-sum test with Holm correction, p < {alpha:g} (on median fitness: the paper's test, which "
        "treats evaluations as independent). Diversity in cells; evaluations-to-reach as median over runs (runs "
        "that reached it). Mean and IQM of the runs' final best fitness with 95 % percentile bootstrap intervals "
        "over runs; QD-score and coverage: mean over runs with the same intervals. " + THIN_LEGEND + " Invalid: "
        "evaluations of invalid designs (charged, at the penalty fitness); failed: evaluations that recorded an "
        "error; simulator steps: the evaluations' env_steps (n/a: not recorded); CPU s: the evaluations' seconds."]
    header = ["method", *result.metrics, "mean [95 % CI]", "IQM [95 % CI]", "QD-score", "coverage", "runs",
              "invalid", "failed", "evaluations", "simulator steps", "CPU s"]
    return Table(f"task-{file_stem(task)}", task, header, rows, notes)


def pvalue_table(result: KeyResult, statistics: KeyStatistics, task: str, metric: str) -> Table:
    """Holm-corrected pairwise rank-sum p-values of one task and metric (methods against methods)."""
    tests = statistics.pairwise[task][metric]
    rows = []
    for i, label in enumerate(tests.labels):
        cells = [Cell("—") if i == j else Cell(f"{tests.p_adjusted[i, j]:.3g}", float(tests.p_adjusted[i, j]))
                 for j in range(len(tests.labels))]
        rows.append((label, cells))
    sample = "the runs' final best fitness" if metric == FINAL_BEST else "the fitness of every evaluation"
    notes = provenance_notes(result) + [
        f"Two-sided Wilcoxon rank-sum tests on {sample}, Holm-corrected over the {len(tests.labels)} methods' pairs."]
    return Table(f"pvalues-{_slug(metric)}-{file_stem(task)}", f"{task}: p-values, {metric}",
                 ["method", *tests.labels], rows, notes)


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in text.lower()).strip("-")
