"""``bench leaderboard``: a static site from run stores, opened straight from the file system.

The site is the report (:mod:`morphbench.leaderboard.report`: tables in every format and the
figures) plus HTML pages::

    index.html                     overall ranking per comparison key, paper figures, the optimizers'
                                   diagnostics figures, all tables, the MorphVAE paper's claims
                                   checked (on a table of the reference's methods), links to the
                                   task pages and to every table's CSV and JSON
    style.css
    <key>/task-<task>.html         one task: its table, gallery (best designs in their world, the top
                                   few animated), curves, boxplot, diversity, best designs, archive
                                   heat maps, the pairwise p-values
    <key>/gallery/                 the gallery's pictures (PNG) and animations (GIF)
    <key>/tables/, <key>/figures/  as written by the report

The pages hold no script at all (their Content-Security-Policy forbids scripts) and every text
that comes from a store is HTML-escaped, so a hostile optimizer or task name shows as text.
"""

from __future__ import annotations

import html
import os
from collections.abc import Mapping, Sequence
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from urllib.parse import quote

from morphbench.leaderboard.claims import (
    FINDINGS_HEADER,
    SUMMARY_HEADER,
    ClaimCheck,
    ClaimTable,
    claim_rows,
    describe_table,
)
from morphbench.leaderboard.loading import Dataset
from morphbench.leaderboard.naming import file_stem
from morphbench.leaderboard.gallery import Gallery, render_gallery
from morphbench.leaderboard.report import (
    CLAIMS_NOTE,
    DIAGNOSTICS_CAPTION,
    KeyReport,
    ReportOptions,
    build_report,
    comparison_note,
)
from morphbench.leaderboard.tables import Table, format_number

CONTENT_SECURITY_POLICY = "script-src 'none'; object-src 'none'; base-uri 'none'; form-action 'none'"
"""No script, plugin, base URL or form, whatever a store contains."""
STYLE = """\
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto; max-width: 1200px;
       padding: 1rem 2rem; color: #1a1a1a; line-height: 1.45; }
h1, h2, h3 { line-height: 1.2; }
nav a { margin-right: 1rem; }
table { border-collapse: collapse; margin: 1rem 0; font-size: 0.9rem; }
caption { font-weight: 600; text-align: left; padding: 0.3rem 0; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25rem 0.6rem; text-align: right; }
th[scope=row], thead th:first-child { text-align: left; white-space: nowrap; }
.table-scroll { overflow-x: auto; }
thead th { border-bottom: 2px solid #444; }
tfoot td { text-align: left; font-size: 0.8rem; color: #555; border: none; }
td.best { background: #e8f4e8; }
tr.about-columns th, tr.about-columns td { border-top: 2px solid #999; font-size: 0.8rem; color: #333; }
sup { color: #b00; }
figure { margin: 1rem 0; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { font-size: 0.85rem; color: #444; }
.note { color: #555; font-size: 0.9rem; }
.downloads { font-size: 0.85rem; columns: 2; }
details { margin: 1rem 0; }
.gallery { display: flex; flex-wrap: wrap; gap: 1rem; }
.gallery figure { margin: 0; max-width: 340px; }
.gallery img { image-rendering: auto; }
"""


def _package_version() -> str:
    try:
        return version("morphbench")
    except PackageNotFoundError:
        return "unknown"


def build_site(dataset: Dataset, out: str | os.PathLike[str], options: ReportOptions | None = None,
                verification: Mapping[str, str] | None = None) -> Path:
    """Write the report and the HTML pages into ``out``; returns the index page.

    Args:
        dataset: the runs.
        out: the output folder (created).
        options: what to compute and draw (``gallery`` and ``animations`` apply to the site only).
        verification: run id -> :class:`~morphbench.states.VerificationStatus` (or its value:
            ``"verified"``, ``"unverified"`` or ``"failed"``), shown per run.
    """
    out = Path(out)
    options = options or ReportOptions()
    reports = build_report(dataset, out, options, verification)
    (out / "style.css").write_text(STYLE, encoding="utf-8")
    for report in reports:
        for task in report.result.tasks:
            gallery = (render_gallery(report.result, task, out / report.folder, options.animations)
                       if options.gallery else Gallery(note="Gallery not drawn (switched off)."))
            page = out / report.folder / task_page(task)
            page.write_text(_task_page(report, task, gallery), encoding="utf-8")
    index = out / "index.html"
    index.write_text(_index_page(dataset, reports), encoding="utf-8")
    return index


def task_page(task: str) -> str:
    """File name of a task's page inside its key folder."""
    return f"task-{file_stem(task)}.html"


def _page(title: str, body: Sequence[str], css: str) -> str:
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f'<meta http-equiv="Content-Security-Policy" content="{CONTENT_SECURITY_POLICY}">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title>",
        '<link rel="icon" href="data:,">',
        f'<link rel="stylesheet" href="{_href(css)}">',
        "</head>",
        "<body>",
        *body,
        f'<footer class="note">Generated by morphbench {html.escape(_package_version())}.</footer>',
        "</body>",
        "</html>",
        "",
    ])


def _href(path: str) -> str:
    return html.escape(quote(path, safe="/"), quote=True)


def _figure(src: str, alt: str, caption: str) -> str:
    return (f'<figure><img src="{_href(src)}" alt="{html.escape(alt)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _downloads(tables: Sequence[Table], prefix: str) -> str:
    items = []
    for table in tables:
        links = " ".join(f'<a href="{_href(f"{prefix}tables/{table.name}.{ext}")}">{ext.upper()}</a>'
                         for ext in ("csv", "json", "md", "tex"))
        items.append(f"<li>{html.escape(table.title)}: {links}</li>")
    return '<ul class="downloads">' + "".join(items) + "</ul>"


_FIGURE_CAPTIONS = {
    "curves": "Max fitness against evaluations: mean over runs with its confidence band.",
    "boxplots": "Fitness of every evaluation per method.",
    "diversity": "Diversity: mean pairwise Hamming distance of each method's designs in the pooled top k %.",
    "critical-difference": "Average ranks of final best fitness; bars join methods the Nemenyi test cannot separate.",
    "pilot-tsne": "t-SNE of the top 10 % designs per task (the paper's pilot analysis).",
    "aggregates": "IQM and mean of normalised scores (random search 0, best known 1) over every run and task, "
                  "with 95 % stratified-bootstrap intervals.",
    "profiles": "Performance profiles: the share of runs whose normalised score exceeds tau, with bootstrap bands.",
    "improvement": "Probability that a run of the first method scores above a run of the second, averaged over "
                   "tasks, with bootstrap intervals; 0.5 is no difference.",
    "ecdf": "Runtime ECDF: the share of (run, target) pairs reached against evaluations; targets are fractions of "
            "the way from the worst valid to the best known fitness, tasks weighted equally.",
}
"""Captions of the key-level figures, by role."""


def _index_page(dataset: Dataset, reports: list[KeyReport]) -> str:
    body = ["<header><h1>morphbench leaderboard</h1>",
            f'<p class="note">{len(dataset.runs)} ranked runs from {len(dataset.stores)} store(s): '
            + ", ".join(f"<code>{html.escape(p.name)}</code>" for p in dataset.stores) + ".</p></header>"]
    if len(reports) > 1:
        body.append("<nav>" + "".join(f'<a href="#{html.escape(r.folder)}">{html.escape(r.result.key.label())}</a>'
                                      for r in reports) + "</nav>")
    if dataset.notes:
        body.append('<ul class="note">' + "".join(f"<li>{html.escape(n)}</li>" for n in dataset.notes) + "</ul>")
    if not reports:
        body.append("<p>No finished or stalled run to rank.</p>")
    for number, report in enumerate(reports):
        result = report.result
        prefix = f"{report.folder}/"
        body += [f'<section id="{html.escape(report.folder)}">', f"<h2>{html.escape(result.key.label())}</h2>",
                 ('<p class="note">Runs of different protocols, budgets, design shapes or simulator versions are '
                  "never ranked together: each section of this page is its own comparison.</p>")]
        body.append(f'<p class="note">{html.escape(comparison_note(report))}</p>')
        ranking, *other_tables = report.tables
        body.append('<div class="table-scroll">'
                    + ranking.to_html(table_id="ranking" if number == 0 else f"ranking-{number}", css_class="ranking")
                    + "</div>")
        if "critical-difference" not in report.figures:
            body.append(f'<p class="note">No critical-difference diagram: '
                        f"{html.escape(report.statistics.critical_difference_note)}</p>")
        if report.pilot_note:
            body.append(f'<p class="note">Pilot analysis not drawn: {html.escape(report.pilot_note)}</p>')
        for role, names in report.figures.items():
            png = next((n for n in names if n.endswith(".png")), names[0])
            body.append(_figure(prefix + png, role, _FIGURE_CAPTIONS.get(role, role)))
        if report.diagnostics:
            body.append("<h3>Optimizer diagnostics</h3>")
            for label, names in report.diagnostics.items():
                png = next((n for n in names if n.endswith(".png")), names[0])
                body.append(_figure(prefix + png, f"diagnostics of {label}", f"{label}: {DIAGNOSTICS_CAPTION}"))
        body.append("<h3>Tasks</h3><ul>")
        for task, task_result in result.tasks.items():
            best = format_number(task_result.best_known)
            body.append(f'<li><a href="{_href(prefix + task_page(task))}">{html.escape(task)}</a> '
                        f"(best known fitness {html.escape(best)})</li>")
        body.append("</ul><h3>Tables</h3>")
        for table in other_tables:
            if table.name == "runs" or table.name.startswith("ranks-"):
                body.append(f"<details><summary>{html.escape(table.title)}</summary>"
                            f'<div class="table-scroll">{table.to_html()}</div></details>')
            else:
                body.append(f'<div class="table-scroll">{table.to_html()}</div>')
        if report.claims is not None:
            body.append(_claims_html(*report.claims))
        body += ["<h3>Data</h3>", _downloads(report.tables, prefix),
                 f'<p class="note">Behind the figures: <a href="{_href(prefix + "data/curves.csv")}">curves.csv</a> '
                 f'(mean max fitness and band per evaluation), <a href="{_href(prefix + "data/run-results.csv")}">'
                 "run-results.csv</a> (each run's final best, counts and evaluations to reach).</p>", "</section>"]
    if dataset.excluded:
        body.append("<section><h2>Runs not ranked</h2><ul>")
        body += [f"<li><code>{html.escape(e.record.run_id)}</code> {html.escape(e.record.spec.label())} "
                 f"({html.escape(e.store.name)}): {html.escape(e.why)}</li>" for e in dataset.excluded]
        body.append('</ul><p class="note">Also in <a href="excluded-runs.csv">excluded-runs.csv</a>.</p></section>')
    return _page("morphbench leaderboard", body, "style.css")


def _claims_html(table: ClaimTable, checks: Sequence[ClaimCheck]) -> str:
    """The MorphVAE paper's claims checked on a key: what they rest on, the claims and the findings."""
    summary, findings = claim_rows(checks)

    def rows(header: Sequence[str], body: list[tuple[str, ...]], caption: str) -> str:
        head = "".join(f'<th scope="col">{html.escape(h)}</th>' for h in header)
        lines = "".join("<tr>" + "".join(f"<td>{html.escape(text)}</td>" for text in row) + "</tr>" for row in body)
        return (f'<div class="table-scroll"><table class="results"><caption>{html.escape(caption)}</caption>'
                f"<thead><tr>{head}</tr></thead><tbody>{lines}</tbody></table></div>")

    return "".join([
        "<h3>The MorphVAE paper's claims, checked on this table</h3>",
        f'<p class="note">{html.escape(CLAIMS_NOTE)} {html.escape(describe_table(table))}</p>',
        rows(SUMMARY_HEADER, summary, "The claims"),
        f"<details><summary>What the runs show, per claim and task</summary>"
        f"{rows(FINDINGS_HEADER, findings, 'The findings')}</details>",
    ])


def _task_page(report: KeyReport, task: str, gallery: Gallery) -> str:
    result = report.result
    table = report.task_tables[task]
    body = ['<nav><a href="../index.html">Leaderboard</a></nav>',
            f"<h1>{html.escape(task)}</h1>", f'<p class="note">{html.escape(result.key.label())}</p>',
            f'<div class="table-scroll">{table.to_html(table_id="task-table")}</div>']
    body += ['<h2>Gallery</h2>', _gallery_html(gallery)]
    if task in report.task_figures:
        task_figure, designs_figure, archive_figure = report.task_figures[task]
        body.append(_figure(task_figure, f"{task}: curves, boxplots and diversity",
                            "Max fitness against evaluations (mean over runs and its bootstrap band, which stays "
                            "within the fitness the runs attained), fitness of every evaluation, and diversity of "
                            "the top k %."))
        body.append(_figure(designs_figure, f"{task}: best designs",
                            "Each method's best distinct designs (rigid black, soft grey, horizontal actuator "
                            "orange, vertical actuator blue)."))
        body.append(_figure(archive_figure, f"{task}: quality-diversity archives",
                            "Each method's archive (its runs pooled): the best fitness found in each cell of body "
                            "size x share of actuators; blank cells were never reached."))
    body.append("<h2>Pairwise tests</h2>")
    body += [t.to_html() for t in report.pvalue_tables[task]]
    body += ["<h2>Data</h2>", _downloads([table, *report.pvalue_tables[task]], "")]
    return _page(f"{task}: morphbench leaderboard", body, "../style.css")


def _gallery_html(gallery: Gallery) -> str:
    items = []
    for item in gallery.items:
        items.append(f'<figure><img src="{_href(item.path)}" alt="{html.escape(item.caption)}" '
                     f'width="{item.size[0]}" height="{item.size[1]}" loading="lazy">'
                     f"<figcaption>{html.escape(item.caption)}</figcaption></figure>")
    note = f'<p class="note">{html.escape(gallery.note)}</p>' if gallery.note else ""
    return (f'<div class="gallery">{"".join(items)}</div>' if items else "") + note
