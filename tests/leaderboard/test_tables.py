"""Tables in Markdown, CSV, LaTeX, HTML and JSON: marks, escaping and provenance."""

from __future__ import annotations

import csv
import io
import json

import pytest

from morphbench.leaderboard.loading import load_stores
from morphbench.leaderboard.metrics import FINAL_BEST, MEDIAN_FITNESS, analyse
from morphbench.leaderboard.statistics import key_statistics
from morphbench.leaderboard.tables import (
    Cell,
    Table,
    escape_latex,
    escape_markdown,
    metric_table,
    rank_table,
    ranking_table,
    safe_csv_text,
)


@pytest.fixture
def final_best_table(make_run, store_path) -> Table:
    for seed in range(5):
        make_run("ga", {"Walker-v0": [10.0 + seed], "Climber-v0": [1.0 + seed]}, seed=seed)
        make_run("bo", {"Walker-v0": [1.0 + seed], "Climber-v0": [2.0 + seed]}, seed=seed)
    (result,) = analyse(load_stores([store_path]))
    return metric_table(result, key_statistics(result), FINAL_BEST)


def test_metric_table_values_marks_and_average_rank(final_best_table):
    assert final_best_table.header == ["method", "Climber-v0", "Walker-v0", "avg. rank"]
    rows = dict(final_best_table.rows)
    climber_bo, walker_bo, rank_bo = rows["bo"]
    climber_ga, walker_ga, rank_ga = rows["ga"]
    assert walker_ga.text == "12 ± 1.6" and walker_ga.value == 12.0 and walker_ga.best
    # 5 runs each, all of ga's above bo's: exact two-sided p = 2/252 < 0.05
    assert walker_bo.worse and not walker_bo.best
    assert climber_bo.best and not climber_ga.worse  # 2..6 against 1..5 is not significant
    assert rank_bo.value == rank_ga.value == 1.5 and rank_bo.best and rank_ga.best


def test_the_legend_warns_when_too_few_runs_can_show_a_difference(make_run, store_path):
    for seed in range(3):
        make_run("ga", {"Walker-v0": [10.0 + seed]}, seed=seed)
        make_run("bo", {"Walker-v0": [1.0 + seed]}, seed=seed)
    (result,) = analyse(load_stores([store_path]))
    table = metric_table(result, key_statistics(result), FINAL_BEST)
    assert "With at most 3 runs per method no difference" in table.notes[1]
    assert "smallest possible p 0.1" in table.notes[1]


def test_every_table_names_protocol_budget_seeds_and_version(final_best_table):
    note = final_best_table.notes[0]
    for part in ("sine, budget 1", "design 5x5", "simulator unknown", "seeds 0, 1, 2, 3, 4", "10 runs",
                 "morphbench 0.1.0 (abc1234)"):
        assert part in note


def test_markdown(final_best_table):
    text = final_best_table.to_markdown()
    assert "| method | Climber-v0 | Walker-v0 | avg. rank |" in text
    assert "| ga | 3 ± 1.6 | **12 ± 1.6** | **1.5** |" in text
    assert "| bo | **4 ± 1.6** | 3 ± 1.6† |" in text
    assert "Runs with sine, budget 1" in text
    assert "no difference" not in text  # five runs each can show one


def test_csv_has_numbers_and_marks(final_best_table):
    rows = list(csv.reader(io.StringIO(final_best_table.to_csv())))
    assert rows[0] == ["method", "Climber-v0", "Climber-v0 mark", "Walker-v0", "Walker-v0 mark", "avg. rank",
                       "avg. rank mark"]
    assert rows[1][0] == "bo" and float(rows[1][3]) == 3.0 and rows[1][4] == "worse"
    assert rows[2][0] == "ga" and float(rows[2][3]) == 12.0 and rows[2][4] == "best"
    assert rows[3][0].startswith("# Runs with sine, budget 1")


def test_latex_booktabs(final_best_table):
    text = final_best_table.to_latex()
    for part in (r"\toprule", r"\midrule", r"\bottomrule", r"\begin{tabular}{lrrr}", r"\textbf{12 ± 1.6}",
                 r"3 ± 1.6$^{\dagger}$", r"\caption{Final best fitness. Runs with sine, budget 1"):
        assert part in text


def test_html_marks_best_and_worse(final_best_table):
    text = final_best_table.to_html(table_id="t")
    assert '<table class="results" id="t">' in text
    assert '<td class="best"><strong>12 ± 1.6</strong></td>' in text
    assert '<td class="worse">3 ± 1.6<sup' in text


def test_json_is_plain_data(final_best_table):
    data = json.loads(json.dumps(final_best_table.to_json()))
    assert data["rows"][1]["label"] == "ga"
    assert data["rows"][1]["cells"][1] == {"text": "12 ± 1.6", "value": 12.0, "best": True, "worse": False,
                                             "thin": False, "undiscriminating": False}
    assert data["footer"] == []


def test_write_every_format(final_best_table, tmp_path):
    names = final_best_table.write(tmp_path)
    assert names == [f"final-best-fitness.{ext}" for ext in ("md", "csv", "tex", "html", "json")]
    assert all((tmp_path / name).stat().st_size > 0 for name in names)


def test_hostile_text_is_escaped_in_every_format():
    name = "<script>alert('x')</script> & _50% | =cmd #1 {a} ~ ^ \\ $"
    table = Table("t", name, ["method", name], [(name, [Cell(name, 1.0, best=True)])], [name])
    html_text = table.to_html()
    assert "<script>" not in html_text and "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt;" in html_text
    markdown = table.to_markdown()
    assert "<script>" not in markdown and r"\|" in markdown and r"\_50%" in markdown
    latex = table.to_latex()
    for escaped in (r"\&", r"\_50\%", r"\#1", r"\{a\}", r"\textasciitilde{}", r"\textasciicircum{}",
                    r"\textbackslash{}", r"\$"):
        assert escaped in latex
    assert safe_csv_text("=cmd|' /C calc'!A0") == "'=cmd|' /C calc'!A0" and safe_csv_text("ga") == "ga"
    assert escape_markdown("a\nb") == "a b" and escape_latex("a_b") == r"a\_b"


def test_ranking_table_sorts_by_final_best_and_counts_tasks(make_run, store_path):
    make_run("ga", {"Walker-v0": [1.0], "Climber-v0": [1.0]})
    make_run("bo", {"Walker-v0": [2.0], "Climber-v0": [2.0]})
    make_run("se", {"Walker-v0": [3.0]})
    (result,) = analyse(load_stores([store_path]))
    table = ranking_table(result)
    assert [label for label, _ in table.rows] == ["se", "bo", "ga"]
    header = table.header
    se = dict(zip(header[1:], table.rows[0][1]))
    assert se[FINAL_BEST].value == 1.0 and se[FINAL_BEST].best and se["tasks"].text == "1"
    assert dict(zip(header[1:], table.rows[1][1]))[MEDIAN_FITNESS].value == 1.5


def test_rank_table_per_task_with_the_average(make_run, store_path):
    make_run("ga", {"Walker-v0": [3.0], "Climber-v0": [1.0]})
    make_run("bo", {"Walker-v0": [2.0], "Climber-v0": [2.0]})
    make_run("se", {"Walker-v0": [1.0]})
    (result,) = analyse(load_stores([store_path]))
    table = rank_table(result, FINAL_BEST)
    assert table.header == ["method", "Climber-v0", "Walker-v0", "avg. rank"]
    rows = {label: [c.text for c in cells] for label, cells in table.rows}
    assert rows == {"bo": ["1", "2", "1.5"], "ga": ["2", "1", "1.5"], "se": ["—", "3", "3"]}
