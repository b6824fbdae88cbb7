"""Optimizer diagnostics over generations: what each method reported through ``Optimizer.record``.

Any optimizer may report any numeric keys per generation, per task or for the whole run (see
:meth:`morphbench.api.Optimizer.record`; MorphVAE reports its selection weights' effective
sample size, training KL and reconstruction loss, the entropy of its samples, the distance
between its task priors, its proposal counts and their Hamming distance to the task's best).
Nothing here knows those names: for each method of a comparison key that reported anything,
:func:`method_diagnostics` makes one panel per key (per-task keys and run-wide keys in panels of
their own) with one line per task: at each generation the median over the method's runs (seeds)
that reported a value there, with the min-max band over them when there are several.
:func:`diagnostics_figure` draws it; :func:`diagnostics_csv` gives the numbers behind it.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from morphbench.leaderboard.metrics import KeyResult
from morphbench.leaderboard.naming import plot_text
from morphbench.leaderboard.plots import LEGEND_COLUMNS, PANEL_SIZE, PANELS_PER_ROW
from morphbench.leaderboard.tables import safe_csv_text

WHOLE_RUN = "whole run"
"""The line label of run-wide data of a run that served several tasks at once."""
RUN_WIDE_SUFFIX = " (run-wide)"
"""Added to the panel title of a run-wide key, which is drawn apart from a per-task key of the same name."""
TITLE_INCHES = 0.5
"""Room above the panels for the figure's title."""
LEGEND_INCHES = 0.4
"""Room below the panels for the legend of the tasks."""
FEW_POINTS = 30
"""Lines with fewer generations than this are drawn with a marker at each point."""
_LINE_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
                 "#bcbd22", "#17becf")
_WHOLE_RUN_COLOUR = "#000000"


@dataclass(frozen=True)
class DiagnosticLine:
    """One task's values of one key over generations, summarised over a method's runs.

    Attributes:
        label: the task's column label, or :data:`WHOLE_RUN`.
        generations: ``(n,)`` generations where at least one run reported a number.
        median, low, high: ``(n,)`` median, minimum and maximum over those runs.
        runs: ``(n,)`` how many runs reported a number at each generation.
    """

    label: str
    generations: np.ndarray
    median: np.ndarray
    low: np.ndarray
    high: np.ndarray
    runs: np.ndarray


@dataclass
class MethodDiagnostics:
    """Everything one method reported, as panels of lines.

    Attributes:
        method: the method's label.
        runs: how many of its runs reported diagnostics.
        panels: panel title (the key, with :data:`RUN_WIDE_SUFFIX` for run-wide keys) -> its lines.
    """

    method: str
    runs: int
    panels: dict[str, list[DiagnosticLine]] = field(default_factory=dict)


def method_diagnostics(result: KeyResult) -> dict[str, MethodDiagnostics]:
    """The diagnostics of every method of the key that reported any, by method label."""
    columns = {(task.name, task.version): label for label, task in result.tasks.items()}
    found: dict[str, MethodDiagnostics] = {}
    for label, method in result.methods.items():
        runs = [run for run in result.runs if run.method == method and run.diagnostics]
        if not runs:
            continue
        per_panel: dict[tuple[bool, str], dict[str, list]] = {}
        for run in runs:
            for task, series_by_key in run.diagnostics.items():
                if task is None:
                    tasks = run.record.spec.tasks
                    line = WHOLE_RUN if len(tasks) > 1 else columns.get((tasks[0], run.task_version(tasks[0])), tasks[0])
                else:
                    line = columns.get((task, run.task_version(task)), task)
                for name, series in series_by_key.items():
                    per_panel.setdefault((task is None, name), {}).setdefault(line, []).append(series)
        diagnostics = MethodDiagnostics(label, len(runs))
        order = list(result.tasks) + [WHOLE_RUN]
        for (run_wide, name), lines in sorted(per_panel.items()):
            title = name + (RUN_WIDE_SUFFIX if run_wide else "")
            ranked = sorted(lines.items(), key=lambda item: (order.index(item[0]) if item[0] in order else len(order),
                                                             item[0]))
            summarised = [_summarise(line, series) for line, series in ranked]
            diagnostics.panels[title] = [line for line in summarised if line.generations.size]
        found[label] = diagnostics
    return found


def _summarise(label: str, series: list) -> DiagnosticLine:
    """Median, min and max over runs at each generation any of them reported a number."""
    generations = np.unique(np.concatenate([s.generations for s in series]))
    table = np.full((len(series), generations.size), np.nan)
    for row, s in enumerate(series):
        table[row, np.searchsorted(generations, s.generations)] = s.values
    counts = np.isfinite(table).sum(axis=0)
    keep = counts > 0
    table, generations, counts = table[:, keep], generations[keep], counts[keep]
    return DiagnosticLine(label, generations, np.nanmedian(table, axis=0), np.nanmin(table, axis=0),
                          np.nanmax(table, axis=0), counts)


def diagnostics_figure(diagnostics: MethodDiagnostics, result: KeyResult) -> Figure:
    """One panel per diagnostic key against generation, one line per task, a min-max band over runs."""
    titles = list(diagnostics.panels)
    columns = min(PANELS_PER_ROW, max(1, len(titles)))
    rows = max(1, math.ceil(len(titles) / columns))
    width, height = PANEL_SIZE[0] * columns, PANEL_SIZE[1] * rows + TITLE_INCHES + LEGEND_INCHES
    figure = Figure(figsize=(width, height))  # a fixed grid: constrained layout costs seconds on dozens of panels
    axes = figure.subplots(rows, columns, squeeze=False, gridspec_kw={
        "left": 0.6 / width, "right": 1 - 0.15 / width, "top": 1 - (TITLE_INCHES + 0.3) / height,
        "bottom": (LEGEND_INCHES + 0.45) / height, "hspace": 0.55, "wspace": 0.3}).ravel().tolist()
    colours = {label: _LINE_COLOURS[i % len(_LINE_COLOURS)] for i, label in enumerate(result.tasks)}
    shown: dict[str, str] = {}
    for ax, title in zip(axes, titles, strict=False):
        ax.set_title(plot_text(title), fontsize="medium")
        ax.set_xlabel("generation")
        lines = diagnostics.panels[title]
        if not lines:
            ax.text(0.5, 0.5, "only null values", ha="center", va="center", transform=ax.transAxes)
        for line in lines:
            colour = colours.get(line.label, _WHOLE_RUN_COLOUR)
            shown.setdefault(line.label, colour)
            marker = "." if line.generations.size < FEW_POINTS else None
            ax.plot(line.generations, line.median, color=colour, linewidth=1.4, marker=marker)
            if (line.runs > 1).any():
                ax.fill_between(line.generations, line.low, line.high, color=colour, alpha=0.2, linewidth=0)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
    for extra in axes[len(titles):]:
        extra.set_visible(False)
    band = " (median over runs, min-max band)" if diagnostics.runs > 1 else ""
    figure.suptitle(plot_text(f"{diagnostics.method}: diagnostics per generation{band}, {diagnostics.runs} "
                              f"run{'s' if diagnostics.runs != 1 else ''}"))
    handles = [Line2D([], [], color=colour, linewidth=2) for colour in shown.values()]
    if handles:
        figure.legend(handles, [plot_text(label) for label in shown], loc="lower center",
                      ncols=min(LEGEND_COLUMNS, len(handles)), frameon=False)
    return figure


def diagnostics_csv(diagnostics: dict[str, MethodDiagnostics]) -> str:
    """The numbers behind the figures: method, key, task, generation, median, min, max, runs."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["method", "diagnostic", "task", "generation", "median", "min", "max", "runs"])
    for label, method in diagnostics.items():
        for title, lines in method.panels.items():
            for line in lines:
                for i, generation in enumerate(line.generations):
                    writer.writerow([safe_csv_text(label), safe_csv_text(title), safe_csv_text(line.label),
                                     int(generation), repr(float(line.median[i])), repr(float(line.low[i])),
                                     repr(float(line.high[i])), int(line.runs[i])])
    return out.getvalue()
