"""``bench report``: metrics, statistics, tables and paper figures from run stores, written to a folder.

Layout of the output folder (one sub-folder per comparison key, named by :func:`key_folder`)::

    report.md                      every table in Markdown with links to the figures, and the MorphVAE
                                   paper's claims checked on a table of the reference's methods
    excluded-runs.csv              runs read but not ranked (running or failed), with the reason
    <key>/tables/<name>.{md,csv,tex,html,json}
    <key>/figures/{curves,boxplots,diversity,critical-difference}.{png,svg}   the paper's figures
    <key>/figures/{aggregates,profiles,improvement,ecdf}.{png,svg}     intervals and aggregates
    <key>/figures/task-<task>.png, designs-<task>.png, archive-<task>.png   (per task, for the site)
    <key>/figures/pilot-tsne.{png,svg}                      (with --tsne)
    <key>/figures/diagnostics-<method>.{png,svg}   what each method's optimizer reported per generation
    <key>/data/curves.csv          the curves behind the figures: task, method, evaluations, mean, band
                                   (a row where a curve changes and at the budget; it holds until its next row)
    <key>/data/run-results.csv     one row per run and task: final best, normalised score, QD, cost
    <key>/data/profiles.csv, ecdf.csv   the performance profiles and runtime ECDFs behind the figures
    <key>/data/diagnostics.csv     the diagnostics behind their figures (for methods that reported any)
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from morphbench.leaderboard import aggregate_plots, plots, summaries
from morphbench.leaderboard.agreement import annotate, annotate_task_table, note_undiscriminating, task_agreements
from morphbench.leaderboard.claims import ClaimCheck, ClaimTable, checks_markdown, reference_claims
from morphbench.leaderboard.diagnostics import diagnostics_csv, diagnostics_figure, method_diagnostics
from morphbench.leaderboard.aggregates import KeyAggregates, key_aggregates
from morphbench.leaderboard.defaults import (
    ALPHA,
    ANIMATED_DESIGNS,
    CONFIDENCE,
    DIVERSITY_TOP_PERCENTS,
    FIGURE_FORMATS,
    POOL_RUNS,
    REACH_FRACTIONS,
    SUPPORTED_FIGURE_FORMATS,
)
from morphbench.leaderboard.loading import UNKNOWN_VERSION, ComparisonKey, Dataset
from morphbench.leaderboard.metrics import KeyResult, analyse, check_metric_options
from morphbench.leaderboard.naming import file_stem
from morphbench.leaderboard.pilot import PilotError, overlap_table, pilot_analysis, pilot_figure
from morphbench.leaderboard.protocol_fidelity import Study, load_study
from morphbench.leaderboard.statistics import TESTED_METRICS, KeyStatistics, key_statistics
from morphbench.leaderboard.tables import (
    TABLE_FORMATS,
    Table,
    check_verification,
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
from morphbench.states import VerificationStatus

DIAGNOSTICS_CAPTION = ("What each method's optimizer reported per generation (Optimizer.record): one panel per "
                       "key, one line per task (median over runs with the min-max band), run-wide keys in their "
                       "own panels; numbers in data/diagnostics.csv.")
"""The caption of the diagnostics figures, in the report and on the site."""
CLAIMS_NOTE = ("Each qualitative claim of the MorphVAE paper, the statistic that decides it, and what these runs "
               "show (docs/reference.md, \"The paper's claims, checked\"): holds, not shown, contradicted, or "
               "undecided while methods the claim needs are missing or have fewer than five seeds.")
"""The legend of the claims checked, in the report and on the site."""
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
        diversity_pooling: ``"runs"`` (each run its own top-k % pool, the default) or ``"pooled"``
            (every run of every method pooled, the previous leaderboard's choice).
        gallery: draw each task's best designs in its world (site only; needs the tasks installed).
        animations: best designs per task whose recorded controller is animated (site only; 0: none).
        fidelity: the protocol-fidelity study file whose agreement with the paper preset the tables
            state per task (``bench study report``'s ``protocol-fidelity.json``); ``None``: the one
            shipped with the package.
    """

    fractions: Sequence[float] = REACH_FRACTIONS
    top_percents: Sequence[float] = DIVERSITY_TOP_PERCENTS
    alpha: float = ALPHA
    confidence: float = CONFIDENCE
    figure_formats: Sequence[str] = FIGURE_FORMATS
    tsne_methods: Sequence[str] = ()
    diversity_pooling: str = POOL_RUNS
    gallery: bool = True
    animations: int = ANIMATED_DESIGNS
    fidelity: str | os.PathLike[str] | None = None

    def __post_init__(self) -> None:
        check_metric_options(self.fractions, self.top_percents, self.diversity_pooling)
        if self.animations < 0:
            raise ValueError(f"the number of animated designs must be >= 0, got {self.animations}")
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
        task_figures: task -> (figure file, designs figure file, archive figure file).
        diagnostics: method label -> its diagnostics figure files, for the methods whose optimizer
            reported diagnostics (:mod:`morphbench.leaderboard.diagnostics`).
        pilot_note: why the pilot analysis is absent, if it was asked for.
        aggregates: the across-task analysis.
        verification: run id -> verification status, for the runs a verification looked at.
        claims: the MorphVAE paper's claims checked on the key, when its runs form a reference
            table (:func:`~morphbench.leaderboard.claims.reference_claims`); else ``None``.
    """

    result: KeyResult
    statistics: KeyStatistics
    folder: str
    aggregates: KeyAggregates | None = None
    verification: dict[str, VerificationStatus] = field(default_factory=dict)
    tables: list[Table] = field(default_factory=list)
    task_tables: dict[str, Table] = field(default_factory=dict)
    pvalue_tables: dict[str, list[Table]] = field(default_factory=dict)
    figures: dict[str, list[str]] = field(default_factory=dict)
    task_figures: dict[str, tuple[str, str, str]] = field(default_factory=dict)
    diagnostics: dict[str, list[str]] = field(default_factory=dict)
    pilot_note: str = ""
    claims: tuple[ClaimTable, list[ClaimCheck]] | None = None


def key_folder(key: ComparisonKey) -> str:
    """The sub-folder name of a comparison key: readable, and distinct for distinct keys."""
    rows, cols = key.design_shape
    identity: tuple = (key.protocol, key.protocol_params, key.budget, key.design_shape)
    if key.sim_version != UNKNOWN_VERSION:  # folders of stores without versions keep their names
        identity += (key.sim_version,)
    digest = hashlib.sha256(repr(identity).encode())
    return f"{file_stem(key.protocol)[:40]}-{key.budget}-{rows}x{cols}-{digest.hexdigest()[:8]}"


def build_report(dataset: Dataset, out: str | os.PathLike[str], options: ReportOptions | None = None,
                 verification: Mapping[str, str] | None = None) -> list[KeyReport]:
    """Analyse the dataset and write tables, figures and ``report.md`` into ``out``.

    Args:
        dataset: the runs.
        out: the output folder (created).
        options: what to compute and draw.
        verification: run id -> :class:`~morphbench.states.VerificationStatus` (or its value:
            ``"verified"``, ``"unverified"`` or ``"failed"``; from ``bench leaderboard --verify``),
            shown per run; runs absent from it show as not checked.

    Returns:
        One :class:`KeyReport` per comparison key.

    Raises:
        ValueError: a verification status is not one of the three, or the fidelity study file is
            unreadable or malformed.
    """
    options = options or ReportOptions()
    statuses = check_verification(verification)
    study = load_study(options.fidelity)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    reports = []
    for result in analyse(dataset, options.fractions, options.top_percents, options.confidence,
                          options.diversity_pooling):
        report = _write_key(result, out, options, statuses, study)
        report.claims = reference_claims(result.key, dataset.runs_of(result.key), options.confidence, result)
        reports.append(report)
    _write_excluded(dataset, out)
    (out / "report.md").write_text(_markdown_report(dataset, reports), encoding="utf-8")
    return reports


def _write_key(result: KeyResult, out: Path, options: ReportOptions, verification: dict[str, VerificationStatus],
               study: Study) -> KeyReport:
    statistics = key_statistics(result, options.alpha)
    aggregates = key_aggregates(result, options.confidence)
    run_ids = {run.run_id for run in result.runs}
    report = KeyReport(result, statistics, key_folder(result.key), aggregates,
                       {run_id: status for run_id, status in verification.items() if run_id in run_ids})
    folder = out / report.folder
    tables_dir, figures_dir = folder / "tables", folder / "figures"
    level = options.confidence
    report.tables.append(ranking_table(result))
    report.tables += [
        summaries.normalised_table(result, aggregates, level),
        summaries.improvement_table(result, aggregates, level),
        summaries.profile_table(result, aggregates, level),
        summaries.ecdf_table(result, aggregates),
        summaries.cost_table(result),
        summaries.final_best_mean_table(result, level),
        summaries.final_best_iqm_table(result, level),
        summaries.qd_score_table(result, level),
        summaries.coverage_table(result, level),
    ]
    cd_table = critical_difference_table(result, statistics)
    if cd_table is not None:
        report.tables.append(cd_table)
    report.tables += [metric_table(result, statistics, metric, options.alpha) for metric in result.metrics]
    report.tables += [rank_table(result, metric) for metric in result.metrics]
    report.tables.append(runs_table(result, report.verification))
    agreements = task_agreements(result, study)
    for table in report.tables:
        annotate(table, result, agreements, study)
    note_undiscriminating(report.tables[0], agreements, study)
    for task in result.tasks:
        report.task_tables[task] = task_table(result, statistics, task, options.alpha)
        annotate_task_table(report.task_tables[task], agreements[task], result, study)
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
    for role, draw in (("aggregates", aggregate_plots.aggregate_figure), ("profiles", aggregate_plots.profile_figure),
                       ("improvement", aggregate_plots.improvement_figure), ("ecdf", aggregate_plots.ecdf_figure)):
        report.figures[role] = _save(draw(result, aggregates), figures_dir, role, formats)
    _write_data(result, aggregates, folder / "data")
    _write_diagnostics(report, folder, formats)
    for task in result.tasks:
        stem = file_stem(task)
        (task_file,) = _save(plots.task_figure(result, task), figures_dir, f"task-{stem}", TASK_FIGURE_FORMATS)
        (designs_file,) = _save(plots.designs_figure(result, task), figures_dir, f"designs-{stem}", TASK_FIGURE_FORMATS)
        (archive_file,) = _save(aggregate_plots.archive_figure(result, task), figures_dir, f"archive-{stem}",
                                TASK_FIGURE_FORMATS)
        report.task_figures[task] = (task_file, designs_file, archive_file)
    if options.tsne_methods:
        try:
            pilot = pilot_analysis(result, options.tsne_methods)
        except PilotError as error:
            report.pilot_note = str(error)
        else:
            report.figures["pilot-tsne"] = _save(pilot_figure(pilot), figures_dir, "pilot-tsne", formats)
            table = overlap_table(pilot, result)
            annotate(table, result, agreements, study)
            table.write(tables_dir, TABLE_FORMATS)
            report.tables.append(table)
    return report


def _write_diagnostics(report: KeyReport, folder: Path, formats: Sequence[str]) -> None:
    """One figure per method that reported diagnostics, and ``data/diagnostics.csv`` behind them."""
    diagnostics = method_diagnostics(report.result)
    if not diagnostics:
        return
    stems: set[str] = set()
    for label, method in diagnostics.items():
        stem, number = f"diagnostics-{file_stem(label)}", 1
        while stem in stems:  # two labels may share a stem only through the hash's prefix: keep files apart
            number += 1
            stem = f"diagnostics-{file_stem(label)}-{number}"
        stems.add(stem)
        report.diagnostics[label] = _save(diagnostics_figure(method, report.result), folder / "figures", stem, formats)
    (folder / "data").mkdir(parents=True, exist_ok=True)
    (folder / "data" / "diagnostics.csv").write_text(diagnostics_csv(diagnostics), encoding="utf-8")


def _save(figure: plots.Figure, folder: Path, stem: str, formats: Sequence[str]) -> list[str]:
    names = plots.save_figure(figure, folder, stem, formats)
    return [f"figures/{name}" for name in names]


def _write_data(result: KeyResult, aggregates: KeyAggregates, folder: Path) -> None:
    """The numbers behind the figures, for redrawing them or for another analysis.

    The max fitness curves are step functions (a mean of running bests, and its band): curves.csv
    holds a row where a method's curve changes and one at the budget, and a curve holds its value
    until its next row; at 1000 evaluations that is about a tenth of the rows, the same curves.
    """
    folder.mkdir(parents=True, exist_ok=True)
    curves = io.StringIO()
    writer = csv.writer(curves, lineterminator="\n")
    writer.writerow(["task", "method", "evaluations", "mean max fitness", "band low", "band high", "runs"])
    for task, task_result in result.tasks.items():
        for label, method in task_result.methods.items():
            last = None
            for n in range(result.key.budget):
                values = tuple(repr(float(c[n])) for c in (method.curve_mean, method.curve_low, method.curve_high))
                if values != last or n == result.key.budget - 1:
                    writer.writerow([safe_csv_text(task), safe_csv_text(label), n + 1, *values, len(method.run_ids)])
                last = values
    (folder / "curves.csv").write_text(curves.getvalue(), encoding="utf-8")
    runs = io.StringIO()
    writer = csv.writer(runs, lineterminator="\n")
    fractions = list(next(iter(result.tasks.values())).thresholds) if result.tasks else []
    writer.writerow(["task", "method", "seed", "run", "final best fitness", "normalised score", "evaluations",
                     "invalid", "failed", "simulator steps", "CPU s", "QD-score", "coverage",
                     *(f"evaluations to {f:g} of best" for f in fractions)])
    by_id = {run.run_id: run for run in result.runs}
    for task, task_result in result.tasks.items():
        for label, method in task_result.methods.items():
            for i, run_id in enumerate(method.run_ids):
                evaluations = by_id[run_id].tasks[task]
                reach = ["" if math.isinf(method.reach[f][i]) else int(method.reach[f][i]) for f in fractions]
                scores = aggregates.scores[label].get(task)
                known = evaluations.env_steps >= 0
                steps = int(evaluations.env_steps[known].sum()) \
                    if known[evaluations.valid & ~evaluations.failed].all() else ""
                archive = method.archives[i]
                writer.writerow([safe_csv_text(task), safe_csv_text(label), method.seeds[i], run_id,
                                 repr(float(method.final_best[i])), "" if scores is None else repr(float(scores[i])),
                                 len(evaluations), int((~evaluations.valid).sum()), int(evaluations.failed.sum()),
                                 steps, repr(float(evaluations.seconds.sum())),
                                 repr(archive.qd_score(result.tasks[task].qd_offset)), repr(archive.coverage()),
                                 *reach])
    (folder / "run-results.csv").write_text(runs.getvalue(), encoding="utf-8")
    profiles = io.StringIO()
    writer = csv.writer(profiles, lineterminator="\n")
    writer.writerow(["method", "tau", "share above", "band low", "band high"])
    for label, (profile, low, high) in aggregates.profiles.items():
        for tau, value, lo, hi in zip(aggregates.profile_taus, profile, low, high):
            writer.writerow([safe_csv_text(label), repr(float(tau)), repr(float(value)), repr(float(lo)),
                             repr(float(hi))])
    (folder / "profiles.csv").write_text(profiles.getvalue(), encoding="utf-8")
    ecdf = io.StringIO()
    writer = csv.writer(ecdf, lineterminator="\n")
    writer.writerow(["method", "evaluations", "share of (run, target) pairs reached"])
    for label, curve in aggregates.ecdf.items():
        for n, value in enumerate(curve, start=1):
            writer.writerow([safe_csv_text(label), n, repr(float(value))])
    (folder / "ecdf.csv").write_text(ecdf.getvalue(), encoding="utf-8")


def comparison_note(report: KeyReport) -> str:
    """What this group compares, and what the verification found, in a sentence or two."""
    result = report.result
    versions = ", ".join(f"{task} version {t.version}" for task, t in result.tasks.items())
    text = (f"Runs of one protocol, parameter setting, budget, design shape and simulator version; tasks: "
            f"{versions or 'none'}. Runs of other versions are never ranked with these.")
    if report.verification:
        counts = {status: sum(s == status for s in report.verification.values()) for status in VerificationStatus}
        text += (f" Verification: {counts[VerificationStatus.VERIFIED]} verified, "
                 f"{counts[VerificationStatus.UNVERIFIED]} unverified, "
                 f"{counts[VerificationStatus.FAILED]} failed of {len(result.runs)} runs (see the runs table).")
    return text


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
    lines += [f"- {escape_markdown(note)}" for note in dataset.notes] + ([""] if dataset.notes else [])
    if not reports:
        lines += ["No finished or stalled run to rank.", ""]
    for report in reports:
        lines += [f"## {escape_markdown(report.result.key.label())}", ""]
        lines += [escape_markdown(comparison_note(report)), ""]
        for role, names in report.figures.items():
            png = next((n for n in names if n.endswith(".png")), names[0])
            lines += [f"![{role}]({report.folder}/{png})", ""]
        if report.diagnostics:
            lines += ["### Optimizer diagnostics", "", escape_markdown(DIAGNOSTICS_CAPTION), ""]
            for label, names in report.diagnostics.items():
                png = next((n for n in names if n.endswith(".png")), names[0])
                lines += [f"![diagnostics of {escape_markdown(label)}]({report.folder}/{png})", ""]
        if report.pilot_note:
            lines += [f"Pilot analysis not drawn: {escape_markdown(report.pilot_note)}", ""]
        if report.statistics.critical_difference is None:
            lines += [f"No critical-difference diagram: {escape_markdown(report.statistics.critical_difference_note)}",
                      ""]
        for table in report.tables:
            lines += [table.to_markdown(), ""]
        if report.claims is not None:
            lines += ["### The MorphVAE paper's claims, checked on this table", "", escape_markdown(CLAIMS_NOTE), "",
                      *checks_markdown(*report.claims), ""]
    if dataset.excluded:
        lines += ["## Runs not ranked", ""]
        lines += [f"- `{e.record.run_id}` {escape_markdown(e.record.spec.label())}: {escape_markdown(e.why)}"
                  for e in dataset.excluded]
    return "\n".join(lines) + "\n"
