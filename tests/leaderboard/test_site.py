"""The static site: pages, links, downloads, and hostile names shown escaped."""

from __future__ import annotations

import html
import json
import re
from pathlib import Path
from urllib.parse import unquote

import pytest

HOSTILE_OPTIMIZER = "<script>alert(1)</script>"
HOSTILE_TASK = "<img src=x onerror=alert(2)>"


def pages(site: Path) -> list[Path]:
    """The site's pages (the tables/ folders hold HTML table fragments, not pages)."""
    return sorted(p for p in site.rglob("*.html") if p.parent.name != "tables")


def test_index_has_the_ranking_figures_task_pages_and_downloads(small_site):
    index = (small_site / "index.html").read_text()
    assert '<table class="ranking" id="ranking">' in index
    for figure in ("curves.png", "boxplots.png", "diversity.png", "pilot-tsne.png"):
        assert figure in index
    assert "task-Walker-v0.html" in index and "task-Climber-v0.html" in index
    assert "tables/final-best-fitness.csv" in index and "tables/ranking.json" in index
    assert "Runs not ranked" in index and "status running" in index


def test_every_local_link_and_image_resolves(small_site):
    for page in pages(small_site):
        text = page.read_text()
        for target in re.findall(r'(?:href|src)="([^"#]+)"', text):
            if target.startswith("data:"):
                continue
            assert (page.parent / unquote(html.unescape(target))).is_file(), f"{page.name} links {target}"


def test_no_page_holds_a_script_and_every_page_forbids_them(small_site):
    for fragment in small_site.rglob("tables/*.html"):
        assert "<script" not in fragment.read_text().lower()
    for page in pages(small_site):
        text = page.read_text()
        assert "<script" not in text.lower()
        assert "<img src=x" not in text
        assert "script-src 'none'" in text


def test_hostile_names_appear_escaped(small_site):
    index = (small_site / "index.html").read_text()
    assert html.escape(HOSTILE_OPTIMIZER) in index
    assert html.escape(HOSTILE_TASK) in index
    hostile_pages = [p for p in pages(small_site) if p.name.startswith("task-img-src")]
    assert len(hostile_pages) == 1
    assert f"<h1>{html.escape(HOSTILE_TASK)}</h1>" in hostile_pages[0].read_text()
    markdown = (small_site / "report.md").read_text()
    assert "<script>" not in markdown and "&lt;script&gt;" in markdown


def test_task_page_has_table_figures_and_pairwise_tests(small_site):
    (key,) = [d for d in small_site.iterdir() if d.is_dir()]
    page = (key / "task-Walker-v0.html").read_text()
    assert 'id="task-table"' in page
    assert "figures/task-Walker-v0.png" in page and "figures/designs-Walker-v0.png" in page
    assert "p-values, final best fitness" in page and "p-values, median fitness" in page
    assert '<a href="../index.html">' in page


def test_data_behind_every_table_is_downloadable(small_site):
    (key,) = [d for d in small_site.iterdir() if d.is_dir()]
    tables = key / "tables"
    for name in ("ranking", "final-best-fitness", "median-fitness", "diversity-top-10", "diversity-top-5",
                 "evaluations-to-0-9-of-best", "ranks-final-best-fitness", "ranks-diversity-top-5", "runs",
                 "task-Walker-v0", "pilot-overlap"):
        for extension in ("csv", "json", "md", "tex", "html"):
            assert (tables / f"{name}.{extension}").is_file(), f"{name}.{extension}"
    ranking = json.loads((tables / "ranking.json").read_text())
    assert [row["label"] for row in ranking["rows"]] == [HOSTILE_OPTIMIZER, "bo", "ga"]
    runs = json.loads((tables / "runs.json").read_text())
    assert len(runs["rows"]) == 6


def test_paper_figures_in_png_and_svg(small_site):
    (key,) = [d for d in small_site.iterdir() if d.is_dir()]
    for stem in ("curves", "boxplots", "diversity", "pilot-tsne"):
        assert (key / "figures" / f"{stem}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert b"<svg" in (key / "figures" / f"{stem}.svg").read_bytes()[:1000]
    svg = (key / "figures" / "curves.svg").read_text()
    assert "<script" not in svg


def test_the_data_behind_the_figures(small_site):
    import csv

    import numpy as np

    from morphbench.leaderboard.loading import load_stores
    from morphbench.leaderboard.metrics import analyse
    from morphbench.leaderboard.tables import safe_csv_text

    (key,) = [d for d in small_site.iterdir() if d.is_dir()]
    curves = list(csv.DictReader((key / "data" / "curves.csv").open()))
    walker_ga = [row for row in curves if row["task"] == "Walker-v0" and row["method"] == "ga"]
    assert [float(row["mean max fitness"]) for row in walker_ga][:2] == [0.025, 0.125]  # seeds 0 and 1
    # A row where a curve changes and one at the budget: filled forward, each curve is the analysis's.
    (result,) = analyse(load_stores([small_site.parent / "small.sqlite"]))
    for task, task_result in result.tasks.items():
        for label, method in task_result.methods.items():
            rows = [r for r in curves if r["task"] == safe_csv_text(task) and r["method"] == safe_csv_text(label)]
            assert rows[0]["evaluations"] == "1" and rows[-1]["evaluations"] == "12"
            filled = [float(next(r for r in reversed(rows) if int(r["evaluations"]) <= n)["mean max fitness"])
                      for n in range(1, 13)]
            np.testing.assert_array_equal(filled, method.curve_mean)
    runs = list(csv.DictReader((key / "data" / "run-results.csv").open()))
    assert len(runs) == 3 * 3 * 2
    first = next(r for r in runs if r["task"] == "Walker-v0" and r["method"] == "ga" and r["seed"] == "0")
    assert float(first["final best fitness"]) == pytest.approx(1.1) and first["evaluations"] == "12"


def test_curves_csv_has_a_row_where_a_curve_changes_and_one_at_the_budget(make_run, store_path, tmp_path):
    import csv

    from morphbench.leaderboard.loading import load_stores
    from morphbench.leaderboard.site import build_site

    make_run("ga", {"Walker-v0": [1.0, 1.0, 0.5, 2.0, 0.0, 1.5]})  # best so far: 1 1 1 2 2 2
    build_site(load_stores([store_path]), tmp_path / "site")
    (data,) = (tmp_path / "site").glob("*/data/curves.csv")
    rows = list(csv.DictReader(data.open()))
    assert [(r["evaluations"], r["mean max fitness"]) for r in rows] == [("1", "1.0"), ("4", "2.0"), ("6", "2.0")]


def test_a_store_with_nothing_to_rank_gives_an_empty_leaderboard(make_run, store_path, tmp_path):
    from morphbench.leaderboard.loading import load_stores
    from morphbench.leaderboard.site import build_site

    make_run("ga", {"Walker-v0": [1.0]}, status="running")
    index = build_site(load_stores([store_path]), tmp_path / "site")
    text = index.read_text()
    assert "No finished or stalled run to rank." in text and "status running" in text
