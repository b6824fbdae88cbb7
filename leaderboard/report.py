"""``bench report``: metrics, statistics, tables and paper figures from run stores, written to a folder.

Layout of the output folder (one sub-folder per comparison key, named by :func:`key_folder`)::

    report.md                      every table in Markdown with links to the figures
    excluded-runs.csv              runs read but not ranked (running or failed), with the reason
    <key>/tables/<name>.{md,csv,tex,html,json}
    <key>/figures/{curves,boxplots,diversity,critical-difference}.{png,svg}
    <key>/figures/task-<task>.png, designs-<task>.png     (per task, for the site)
    <key>/figures/pilot-tsne.{png,svg}                      (with --tsne)
    <key>/data/curves.csv          the curves behind the figures: task, method, evaluations, mean, band
    <key>/data/run-results.csv     one row per run and task: final best, counts, evaluations to reach
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from morphbench.leaderboard import plots
from morphbench.leaderboard.defaults import (
    ALPHA,
    CONFIDENCE,
    DIVERSITY_TOP_PERCENTS,
    FIGURE_FORMATS,
    REACH_FRACTIONS,
    SUPPORTED_FIGURE_FORMATS,
)
from morphbench.leaderboard.loading import ComparisonKey, Dataset
from morphbench.leaderboard.metrics import KeyResult, analyse, check_metric_options
from morphbench.leaderboard.naming import file_stem
from morphbench.leaderboard.pilot import PilotError, overlap_table, pilot_analysis, pilot_figure
from morphbench.leaderboard.statistics import TESTED_METRICS, KeyStatistics, key_statistics
from morphbench.leaderboard.tables import (
    TABLE_FORMATS,
    Table,
    critical_difference_table,
    escape_markdown,
    metric_table,
    pvalue_table,
    rank_table,
    ranking_table,
    runs_table,
    safe_csv_text,
    task_table,
)

TASK_FIGURE_FORMATS: tuple[str, ...] = ("png",)
"""Per-task figures (one task's panels, its best designs) are drawn for pages, in PNG only."""


@dataclass
class ReportOptions:
    """What to compute and draw (checked on creation: a bad value raises ``ValueError`` naming it).

    Attributes:
        fractions: fractions of the best known fitness for the evaluations-to-reach metric.
        top_percents: the k of the top-k % diversity pools.
        alpha: significance level of the tests.
        confidence: level of the curves' confidence bands.
        figure_formats: file formats of the paper figures.
        tsne_methods: methods (labels or optimizer names) for the pilot t-SNE; empty: no pilot.
    """

    fractions: Sequence[float] = REACH_FRACTIONS
    top_percents: Sequence[float] = DIVERSITY_TOP_PERCENTS
    alpha: float = ALPHA
    confidence: float = CONFIDENCE
    figure_formats: Sequence[str] = FIGURE_FORMATS
    tsne_methods: Sequence[str] = ()

    def __post_init__(self) -> None:
        check_metric_options(self.fractions, self.top_percents)
        if not 0.0 < self.alpha < 1.0:
            raise ValueError(f"the significance level must be in (0, 1), got {self.alpha}")
        if not 0.0 < self.confidence < 1.0:
            raise ValueError(f"the confidence level must be in (0, 1), got {self.confidence}")
        unknown = [f for f in self.figure_formats if f not in SUPPORTED_FIGURE_FORMATS]
        if unknown or not self.figure_formats:
            raise ValueError(f"figure formats must be some of {', '.join(SUPPORTED_FIGURE_FORMATS)}, "
                             f"got {', '.join(self.figure_formats) or 'none'}")


@dataclass
class KeyReport:
    """Everything written for one comparison key.

    Attributes:
        result: the metrics.
        statistics: the tests.
        folder: the key's sub-folder name.
        tables: the key's tables in display order (ranking first; then the critical difference, one
            table per metric, the ranks per task of each metric, the runs, the pilot overlap).
        task_tables: task -> its table.
        pvalue_tables: task -> the pairwise p-value tables.
        figures: figure role -> file names (relative to the key folder), e.g. ``curves``.
        task_figures: task -> (figure file, designs figure file).
        pilot_note: why the pilot analysis is absent, if it was asked for.
    """

    result: KeyResult
    statistics: KeyStatistics
    folder: str
    tables: list[Table] = field(default_factory=list)
    task_tables: dict[str, Table] = field(default_factory=dict)
    pvalue_tables: dict[str, list[Table]] = field(default_factory=dict)
    figures: dict[str, list[str]] = field(default_factory=dict)
    task_figures: dict[str, tuple[str, str]] = field(default_factory=dict)
    pilot_note: str = ""


def key_folder(key: ComparisonKey) -> str:
    """The sub-folder name of a comparison key: readable, and distinct for distinct keys."""
    rows, cols = key.design_shape
    digest = hashlib.sha256(repr((key.protocol, key.protocol_params, key.budget, key.design_shape)).encode())
    return f"{file_stem(key.protocol)[:40]}-{key.budget}-{rows}x{cols}-{digest.hexdigest()[:8]}"


def build_report(dataset: Dataset, out: str | os.PathLike[str], options: ReportOptions | None = None) -> list[KeyReport]:
    """Analyse the dataset and write tables, figures and ``report.md`` into ``out``.

    Returns:
        One :class:`KeyReport` per comparison key.
    """
    options = options or ReportOptions()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    reports = []
    for result in analyse(dataset, options.fractions, options.top_percents, options.confidence):
        reports.append(_write_key(result, out, options))
    _write_excluded(dataset, out)
    (out / "report.md").write_text(_markdown_report(dataset, reports), encoding="utf-8")
    return reports


def _write_key(result: KeyResult, out: Path, options: ReportOptions) -> KeyReport:
    statistics = key_statistics(result, options.alpha)
    report = KeyReport(result, statistics, key_folder(result.key))
    folder = out / report.folder
    tables_dir, figures_dir = folder / "tables", folder / "figures"
    report.tables.append(ranking_table(result))
    cd_table = critical_difference_table(result, statistics)
    if cd_table is not None:
        report.tables.append(cd_table)
    report.tables += [metric_table(result, statistics, metric, options.alpha) for metric in result.metrics]
    report.tables += [rank_table(result, metric) for metric in result.metrics]
    report.tables.append(runs_table(result))
    for task in result.tasks:
        report.task_tables[task] = task_table(result, statistics, task, options.alpha)
        report.pvalue_tables[task] = [pvalue_table(result, statistics, task, metric) for metric in TESTED_METRICS]
    for table in [*report.tables, *report.task_tables.values(), *(t for ts in report.pvalue_tables.values() for t in ts)]:
        table.write(tables_dir, TABLE_FORMATS)

    formats = options.figure_formats
    report.figures["curves"] = _save(plots.curves_figure(result), figures_dir, "curves", formats)
    report.figures["boxplots"] = _save(plots.boxplot_figure(result), figures_dir, "boxplots", formats)
    report.figures["diversity"] = _save(plots.diversity_figure(result), figures_dir, "diversity", formats)
    if statistics.critical_difference is not None:
        report.figures["critical-difference"] = _save(
            plots.critical_difference_figure(statistics.critical_difference), figures_dir, "critical-difference", formats)
    _write_data(result, folder / "data")
    for task in result.tasks:
        stem = file_stem(task)
        (task_file,) = _save(plots.task_figure(result, task), figures_dir, f"task-{stem}", TASK_FIGURE_FORMATS)
        (designs_file,) = _save(plots.designs_figure(result, task), figures_dir, f"designs-{stem}", TASK_FIGURE_FORMATS)
        report.task_figures[task] = (task_file, designs_file)
    if options.tsne_methods:
        try:
            pilot = pilot_analysis(result, options.tsne_methods)
        except PilotError as error:
            report.pilot_note = str(error)
        else:
            report.figures["pilot-tsne"] = _save(pilot_figure(pilot), figures_dir, "pilot-tsne", formats)
            table = overlap_table(pilot, result)
            table.write(tables_dir, TABLE_FORMATS)
            report.tables.append(table)
    return report


def _save(figure: plots.Figure, folder: Path, stem: str, formats: Sequence[str]) -> list[str]:
    names = plots.save_figure(figure, folder, stem, formats)
    return [f"figures/{name}" for name in names]


def _write_data(result: KeyResult, folder: Path) -> None:
    """The numbers behind the figures, for redrawing them or for another analysis."""
    folder.mkdir(parents=True, exist_ok=True)
    curves = io.StringIO()
    writer = csv.writer(curves, lineterminator="\n")
    writer.writerow(["task", "method", "evaluations", "mean max fitness", "band low", "band high", "runs"])
    for task, task_result in result.tasks.items():
        for label, method in task_result.methods.items():
            for n in range(result.key.budget):
                writer.writerow([safe_csv_text(task), safe_csv_text(label), n + 1, repr(float(method.curve_mean[n])),
                                 repr(float(method.curve_low[n])), repr(float(method.curve_high[n])),
                                 len(method.run_ids)])
    (folder / "curves.csv").write_text(curves.getvalue(), encoding="utf-8")
    runs = io.StringIO()
    writer = csv.writer(runs, lineterminator="\n")
    fractions = list(next(iter(result.tasks.values())).thresholds) if result.tasks else []
    writer.writerow(["task", "method", "seed", "run", "final best fitness", "evaluations", "invalid", "failed",
                     *(f"evaluations to {f:g} of best" for f in fractions)])
    by_id = {run.run_id: run for run in result.runs}
    for task, task_result in result.tasks.items():
        for label, method in task_result.methods.items():
            for i, run_id in enumerate(method.run_ids):
                evaluations = by_id[run_id].tasks[task]
                reach = ["" if math.isinf(method.reach[f][i]) else int(method.reach[f][i]) for f in fractions]
                writer.writerow([safe_csv_text(task), safe_csv_text(label), method.seeds[i], run_id,
                                 repr(float(method.final_best[i])), len(evaluations), int((~evaluations.valid).sum()),
                                 int(evaluations.failed.sum()), *reach])
    (folder / "run-results.csv").write_text(runs.getvalue(), encoding="utf-8")


def _write_excluded(dataset: Dataset, out: Path) -> None:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["run", "optimizer", "tasks", "seed", "store", "why"])
    for excluded in dataset.excluded:
        spec = excluded.record.spec
        writer.writerow([excluded.record.run_id, safe_csv_text(spec.optimizer), safe_csv_text(" ".join(spec.tasks)),
                         spec.seed, safe_csv_text(excluded.store.name), safe_csv_text(excluded.why)])
    (out / "excluded-runs.csv").write_text(buffer.getvalue(), encoding="utf-8")


def _markdown_report(dataset: Dataset, reports: list[KeyReport]) -> str:
    lines = ["# morphbench report", "",
             "Stores: " + ", ".join(f"`{escape_markdown(str(p.name))}`" for p in dataset.stores), ""]
    if not reports:
        lines += ["No finished or stalled run to rank.", ""]
    for report in reports:
        lines += [f"## {escape_markdown(report.result.key.label())}", ""]
        for role, names in report.figures.items():
            png = next((n for n in names if n.endswith(".png")), names[0])
            lines += [f"![{role}]({report.folder}/{png})", ""]
        if report.pilot_note:
            lines += [f"Pilot analysis not drawn: {escape_markdown(report.pilot_note)}", ""]
        if report.statistics.critical_difference is None:
            lines += [f"No critical-difference diagram: {escape_markdown(report.statistics.critical_difference_note)}",
                      ""]
        for table in report.tables:
            lines += [table.to_markdown(), ""]
    if dataset.excluded:
        lines += ["## Runs not ranked", ""]
        lines += [f"- `{e.record.run_id}` {escape_markdown(e.record.spec.label())}: {escape_markdown(e.why)}"
                  for e in dataset.excluded]
    return "\n".join(lines) + "\n"
