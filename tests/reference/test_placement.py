"""`bench report --reference` and `bench leaderboard --reference`: a user's runs placed into the shipped
reference of the same comparison key, keys and task versions never mixed, and the headline table."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from morphbench.leaderboard.defaults import CONFIDENCE
from morphbench.leaderboard.loading import load_stores
from morphbench.leaderboard.metrics import analyse
from morphbench.leaderboard.summaries import final_best_iqm_table
from morphbench.leaderboard.reference_table import load_with_reference
from tests.leaderboard.conftest import set_run_versions, write_run
from tests.reference.test_pack_and_shape import BUDGET, TASKS, write_table
from tests.verify._stores import bench

SOURCE = "reference 0.1.0"
"""How the synthetic reference's methods are labelled (its runs record morphbench 0.1.0)."""


@pytest.fixture
def reference(tmp_path: Path, pack: Callable[[Path], Path]) -> Path:
    """A synthetic reference (random and GA on two tasks, two seeds) packed as the shipped one."""
    store = tmp_path / "reference-runs.sqlite"
    write_table(store)
    return pack(store)


def mine(tmp_path: Path, budget: int = BUDGET, tasks=TASKS, seeds=(0, 1)) -> Path:
    """The user's store: a plugin's runs (better than the reference's)."""
    path = tmp_path / "mine.sqlite"
    for seed in seeds:
        for task in tasks:
            write_run(path, "hillclimber", {task: [1.0 + 0.1 * i for i in range(budget)]}, seed=seed, budget=budget)
    return path


def one_line_refusal(capsys: pytest.CaptureFixture[str], *argv: object) -> str:
    assert bench(*argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_the_users_runs_stand_beside_the_reference_runs_labelled_with_its_version(tmp_path: Path, reference: Path) -> None:
    dataset = load_with_reference([mine(tmp_path)])
    (key,) = dataset.keys()
    labels = {run.method.optimizer: run.method.source for run in dataset.runs_of(key)}
    assert labels == {"hillclimber": "", "random": SOURCE, "ga": SOURCE}
    assert dataset.notes[0].startswith(f"Rows labelled [{SOURCE}] are runs of the shipped reference (morphbench 0.1.0)")


def test_the_tables_show_the_plugin_first_and_the_reference_rows_labelled(tmp_path: Path, reference: Path) -> None:
    (result,) = analyse(load_with_reference([mine(tmp_path)]))
    table = final_best_iqm_table(result, CONFIDENCE)
    assert [label for label, _ in table.rows] == ["hillclimber", f"ga [{SOURCE}]", f"random [{SOURCE}]"]
    assert table.rows[0][1][0].best


@pytest.mark.slow
def test_the_report_shows_the_plugin_first_and_the_reference_rows_labelled(
        tmp_path: Path, reference: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "report"
    assert bench("report", "--store", mine(tmp_path), "--out", out, "--reference", "--formats", "png") == 0
    assert "report of 12 runs in 1 comparison group(s)" in capsys.readouterr().out
    report = (out / "report.md").read_text()
    assert f"Rows labelled \\[{SOURCE}\\] are runs of the shipped reference" in report
    iqm = report[report.index("**Final best fitness: interquartile mean over runs**"):]
    rows = [line.split(" | ")[0] for line in iqm.splitlines() if line.startswith("| ") and "---" not in line][1:4]
    assert rows == ["| hillclimber", f"| ga \\[{SOURCE}\\]", f"| random \\[{SOURCE}\\]"]


def test_runs_of_another_budget_are_refused_naming_the_difference_the_fix_and_the_keys_held(
        tmp_path: Path, reference: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = one_line_refusal(capsys, "report", "--store", mine(tmp_path, budget=BUDGET + 1), "--out", tmp_path / "r",
                            "--reference")
    assert "has no runs of your comparison key sine, budget 5" in line
    assert "budget differs (yours 5, the reference's 4)" in line and "run with --budget 4" in line
    assert "the reference holds: sine, budget 4, design 5x5, simulator unknown" in line


def test_runs_of_another_protocol_parameter_are_refused_with_the_protocol_to_run(
        tmp_path: Path, reference: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "mine.sqlite"
    write_run(path, "hillclimber", {"Walker-v0": [1.0] * BUDGET}, protocol_params={"period": 10})
    line = one_line_refusal(capsys, "leaderboard", "--store", path, "--out", tmp_path / "s", "--reference")
    assert "protocol parameters differs (yours {\"period\":10}, the reference's {})" in line
    assert "run with --protocol sine (its defaults)" in line
    assert "leave out --reference" in line


def test_runs_of_another_task_version_are_refused(tmp_path: Path, reference: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = mine(tmp_path, tasks=("Walker-v0",), seeds=(0,))
    (run,) = load_stores([path]).runs
    set_run_versions(path, run.run_id, task_versions={"Walker-v0": "2"})
    line = one_line_refusal(capsys, "report", "--store", path, "--out", tmp_path / "r", "--reference")
    assert "your runs recorded Walker-v0 version 2, the shipped reference (morphbench 0.1.0) version unknown" in line


def test_a_users_copy_of_a_reference_run_is_shown_once_as_the_references(tmp_path: Path, reference: Path) -> None:
    path = mine(tmp_path)
    write_run(path, "ga", {"Walker-v0": [0.1 * i for i in range(BUDGET)]}, seed=0)
    dataset = load_with_reference([path])
    assert len(dataset.runs) == 4 + 8
    assert [run.method.source for run in dataset.runs if run.method.optimizer == "ga"] == [SOURCE] * 4
    assert "1 of your runs are the reference's own" in " ".join(dataset.notes)


@pytest.mark.slow
def test_the_reference_alone_builds_its_site(tmp_path: Path, reference: Path, capsys: pytest.CaptureFixture[str]) -> None:
    site = tmp_path / "site"
    assert bench("leaderboard", "--reference", "--out", site, "--no-gallery", "--formats", "png") == 0
    assert "leaderboard of 8 runs" in capsys.readouterr().out
    assert "ga [reference" not in (site / "index.html").read_text()


def test_the_headline_table_is_the_iqm_of_final_best_per_method_and_task(tmp_path: Path, reference: Path) -> None:
    headline = tmp_path / "headline.md"
    assert bench("reference", "headline", "--out", headline, "--site", "https://example.org/site/") == 0
    text = headline.read_text()
    assert text.startswith("Reference results of morphbench 0.1.0")
    assert "[the leaderboard site](https://example.org/site/)" in text
    assert "### sine, budget 4, design 5x5, simulator unknown" in text
    assert "| method | Climber-v0 | Walker-v0 | runs |" in text and "| ga | " in text and "[reference" not in text


def test_report_without_stores_or_reference_names_the_fix(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = one_line_refusal(capsys, "report", "--out", tmp_path / "r")
    assert "give the run stores to read with --store PATH" in line and "--reference" in line


def test_a_task_the_reference_lacks_is_a_column_of_the_users_runs_only(tmp_path: Path, reference: Path) -> None:
    path = mine(tmp_path, tasks=("Walker-v0", "Carrier-v0"), seeds=(0,))
    dataset = load_with_reference([path])
    (result,) = analyse(dataset)
    assert list(result.tasks["Carrier-v0"].methods) == ["hillclimber"]
    assert any(note.startswith("The reference has no runs of Carrier-v0 under sine, budget 4") for note in dataset.notes)
