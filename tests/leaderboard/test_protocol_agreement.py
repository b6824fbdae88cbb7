"""Every leaderboard table states the protocol's agreement with the paper preset per task, from the study."""

from __future__ import annotations

import csv
import importlib.resources
import io
import json
import subprocess
import sys
import zipfile
from dataclasses import replace
from pathlib import Path

import pytest

from morphbench.cli import main
from morphbench.executors import InlineExecutor
from morphbench.harness import DEFAULT_PROTOCOL, execute, plan_runs
from morphbench.leaderboard.loading import load_stores
from morphbench.leaderboard.protocol_fidelity import (
    AGREEMENT_THRESHOLD,
    DEFAULT_SPEARMAN_BAR,
    SHIPPED_STUDY,
    Agreement,
    Study,
    discriminates,
    evidence_default,
    is_close,
    load_study,
    study_data,
)
from morphbench.leaderboard.report import key_folder
from morphbench.store import EvaluationRecord, Provenance, RunSpec, RunStore, canonical_json

TASKS = ["Climber-v0", "Walker-v0"]
ROOT = Path(__file__).resolve().parents[2]


def _row(task: str, protocol: str, params: str, task_version: str, sim_version: str, rho: float | None,
         low: float | None, high: float | None, common: int = 12) -> Agreement:
    return Agreement(task=task, protocol=protocol, designs=33, common=common, spearman=rho, spearman_low=low,
                     spearman_high=high, kendall=None, kendall_low=None, kendall_high=None, top_overlap=None,
                     spread_std=0.1, spread_range=0.3, seconds=0.8, env_steps=500.0, protocol_name=protocol,
                     protocol_params=params, task_version=task_version, sim_version=sim_version)


@pytest.fixture(scope="module")
def sine_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Random search on Climber-v0 and Walker-v0 under the real ``sine`` protocol, two designs each."""
    path = tmp_path_factory.mktemp("agreement") / "sine.sqlite"
    with RunStore(path) as store:
        summaries = execute(plan_runs(["random"], TASKS, [0], 2, protocol="sine"), store, InlineExecutor())
    assert [s.status for s in summaries] == ["finished", "finished"]
    return path


def _key_and_versions(store: Path) -> tuple:
    runs = load_stores([store]).runs
    [key] = {run.key for run in runs}
    return key, {task: run.task_version(task) for run in runs for task in run.record.spec.tasks}


def _write_study(store: Path, path: Path) -> Path:
    """A study file with rows for the store's key: Walker-v0 agrees (0.71 [0.42, 0.90]), Climber-v0 does
    not discriminate (0.12 [-0.31, 0.55]); two more rows of other parameters or versions that must never be quoted."""
    key, versions = _key_and_versions(store)
    rows = [
        _row("Walker-v0", key.protocol, key.protocol_params, versions["Walker-v0"], key.sim_version, 0.71, 0.42, 0.9),
        _row("Climber-v0", key.protocol, key.protocol_params, versions["Climber-v0"], key.sim_version, 0.12, -0.31,
             0.55),
        _row("Walker-v0", key.protocol, canonical_json({"period": 99.0}), versions["Walker-v0"], key.sim_version,
             0.99, 0.98, 1.0),
        _row("Climber-v0", key.protocol, key.protocol_params, "other", key.sim_version, 0.99, 0.98, 1.0),
    ]
    path.write_text(json.dumps(study_data(rows, "ppo-paper")))
    return path


def test_every_table_with_task_columns_states_the_agreement_and_marks_the_task_in_every_format(
        sine_store: Path, tmp_path: Path) -> None:
    from morphbench.leaderboard.agreement import annotate, annotate_task_table, note_undiscriminating, task_agreements
    from morphbench.leaderboard.metrics import analyse
    from morphbench.leaderboard.statistics import key_statistics
    from morphbench.leaderboard.tables import metric_table, rank_table, ranking_table, task_table

    study = load_study(_write_study(sine_store, tmp_path / "study.json"))
    [result] = analyse(load_stores([sine_store]))
    statistics = key_statistics(result)
    agreements = task_agreements(result, study)
    tables = [metric_table(result, statistics, "final best fitness"), rank_table(result, "final best fitness")]
    for table in tables:
        annotate(table, result, agreements, study)
        table.write(tmp_path)
    climber = task_table(result, statistics, "Climber-v0")
    annotate_task_table(climber, agreements["Climber-v0"], result, study)
    walker = task_table(result, statistics, "Walker-v0")
    annotate_task_table(walker, agreements["Walker-v0"], result, study)

    markdown = (tmp_path / "final-best-fitness.md").read_text()
    [line] = [text for text in markdown.splitlines() if text.startswith("| *agreement with ppo-paper")]
    assert r"| 0.12 \[-0.31, 0.55\], 12 designs§ | 0.71 \[0.42, 0.90\], 12 designs |" in line  # Climber, Walker
    assert "§: the protocol does not discriminate designs on the task (the interval's lower bound is at or below 0" \
        in markdown
    assert "from study.json" in markdown

    html = (tmp_path / "final-best-fitness.html").read_text()
    assert ('0.12 [-0.31, 0.55], 12 designs<sup title="the protocol does not discriminate designs here">§</sup>'
            in html)
    assert "<td>0.71 [0.42, 0.90], 12 designs</td>" in html

    latex = (tmp_path / "final-best-fitness.tex").read_text()
    assert r"\textit{agreement with ppo-paper (Spearman rho [95 \% CI], designs)}" in latex
    assert r"0.12 [-0.31, 0.55], 12 designs$^{\S}$" in latex
    assert "§: the protocol does not discriminate" in latex

    table = list(csv.reader(io.StringIO((tmp_path / "final-best-fitness.csv").read_text())))
    header, footer = table[0], next(r for r in table if r[0].startswith("agreement with ppo-paper"))
    assert footer[header.index("Climber-v0")] == "0.12" and footer[header.index("Climber-v0 mark")] == "undiscriminating"
    assert footer[header.index("Walker-v0")] == "0.71" and footer[header.index("Walker-v0 mark")] == ""
    assert any(r[0].startswith("# Agreement with ppo-paper") for r in table)

    saved = json.loads((tmp_path / "final-best-fitness.json").read_text())
    assert [c["undiscriminating"] for c in saved["footer"][0]["cells"]] == [True, False, False]
    assert "12 designs§" in (tmp_path / "ranks-final-best-fitness.md").read_text()
    assert "on this task: 0.12 [-0.31, 0.55], 12 designs §." in climber.notes[-1]
    assert "on this task: 0.71 [0.42, 0.90], 12 designs." in walker.notes[-1]
    ranking = ranking_table(result)
    annotate(ranking, result, agreements, study)
    assert ranking.footer == []  # no task columns
    note_undiscriminating(ranking, agreements, study)
    assert ranking.notes[-1].startswith("§ The protocol does not discriminate designs on Climber-v0 (")


@pytest.mark.slow
def test_bench_report_on_a_real_sine_store_shows_the_agreement_and_the_mark(sine_store: Path, tmp_path: Path) -> None:
    study = _write_study(sine_store, tmp_path / "study.json")
    out = tmp_path / "report"
    assert main(["report", "--store", str(sine_store), "--out", str(out), "--formats", "png",
                 "--fidelity", str(study)]) == 0
    key, _ = _key_and_versions(sine_store)
    tables = out / key_folder(key) / "tables"
    for name in ("final-best-fitness", "ranks-final-best-fitness", "final-best-mean", "normalised-score"):
        if (tables / f"{name}.md").exists():
            assert "12 designs§" in (tables / f"{name}.md").read_text(), name
    assert "designs §." in (tables / "task-Climber-v0.md").read_text()
    assert "designs §" not in (tables / "task-Walker-v0.md").read_text()
    report = (out / "report.md").read_text()
    assert r"0.12 \[-0.31, 0.55\], 12 designs§" in report
    ranking = (tables / "ranking.md").read_text()
    assert "§ The protocol does not discriminate designs on Climber-v0 (the study's Spearman lower bound" in ranking


def test_tasks_the_study_has_not_measured_say_so(sine_store: Path, tmp_path: Path) -> None:
    key, versions = _key_and_versions(sine_store)
    rows = [_row("Walker-v0", key.protocol, key.protocol_params, versions["Walker-v0"], key.sim_version,
                 None, None, None, common=0)]
    study = tmp_path / "study.json"
    study.write_text(json.dumps(study_data(rows, "ppo-paper")))
    from morphbench.leaderboard.agreement import annotate, task_agreements
    from morphbench.leaderboard.metrics import analyse
    from morphbench.leaderboard.statistics import key_statistics
    from morphbench.leaderboard.tables import metric_table

    [result] = analyse(load_stores([sine_store]))
    table = metric_table(result, key_statistics(result), "final best fitness")
    loaded = load_study(study)
    annotate(table, result, task_agreements(result, loaded), loaded)
    [(label, cells)] = table.footer
    texts = dict(zip(table.header[1:], (c.text for c in cells), strict=True))
    assert texts == {"Climber-v0": "not measured", "Walker-v0": "not yet measured", "avg. rank": ""}
    assert not any(c.undiscriminating for c in cells)


def test_the_rule_is_the_lower_bound_against_the_threshold_and_null_is_not_measured() -> None:
    assert AGREEMENT_THRESHOLD == 0.0 and DEFAULT_SPEARMAN_BAR == 0.5
    base = _row("Walker-v0", "sine", "{}", "2", "1", 0.6, 0.2, 0.9)
    assert discriminates(base) is True
    assert discriminates(replace(base, spearman_low=0.0)) is False  # at the threshold: no evidence
    assert discriminates(replace(base, spearman_low=-0.4)) is False
    assert discriminates(replace(base, spearman=None, spearman_low=None, spearman_high=None)) is None
    assert discriminates(None) is None
    assert is_close(base) and not is_close(replace(base, spearman=0.49)) and not is_close(None)


def test_the_default_is_the_cheapest_protocol_close_and_discriminating_on_most_tasks() -> None:
    tasks = ("Carrier-v0", "Catcher-v0", "Climber-v0", "Pusher-v0", "UpStepper-v0", "Walker-v0")

    def study(close: dict[str, int], steps: dict[str, float], low: float = 0.1) -> Study:
        rows = [replace(_row(task, protocol, "{}", "2", "1", 0.7 if i < close[protocol] else 0.3, low, 0.9),
                        env_steps=steps[protocol]) for protocol in close for i, task in enumerate(tasks)]
        rows += [_row(task, "ppo-paper", "{}", "2", "1", 1.0, 1.0, 1.0) for task in tasks]
        return Study("ppo-paper", tuple(rows), "test")

    steps = {"sine": 500.0, "sine-es": 16000.0, "ars": 16000.0}
    assert evidence_default(study({"sine": 4, "sine-es": 6, "ars": 6}, steps)) == "sine"
    assert evidence_default(study({"sine": 3, "sine-es": 6, "ars": 4}, steps)) == "sine-es"  # 3 of 6 is not most
    assert evidence_default(study({"sine": 3, "sine-es": 3, "ars": 4}, {**steps, "ars": 18000.0})) == "ars"
    assert evidence_default(study({"sine": 3, "sine-es": 2, "ars": 1}, steps)) is None
    undiscriminating = study({"sine": 6, "sine-es": 6, "ars": 6}, steps, low=-0.1)  # close, but no evidence
    assert evidence_default(undiscriminating) is None


def test_bench_runs_under_the_protocol_the_shipped_study_chooses() -> None:
    assert evidence_default(load_study()) == DEFAULT_PROTOCOL


def _study_store(path: Path) -> None:
    """Study runs of sine and the paper preset on Walker-v0 (task version 2, simulator 1), five designs."""
    provenance = Provenance("1", "1", "x", {}, sim_version="1", task_versions={"Walker-v0": "2"})
    with RunStore(path) as store:
        for protocol, params, offset in (("sine", {"wavelength": 5.0, "period": 8.0}, 0.0),
                                         ("ppo", {"preset": "paper", "keep_policy": False}, 1.0)):
            spec = RunSpec("study-sample", ("Walker-v0",), 0, protocol, params, {"batch": 12, "budget": 5}, 5, (5, 5))
            store.ensure_run(spec, provenance)
            for i in range(5):
                store.add_evaluation(EvaluationRecord(spec.run_id, "Walker-v0", i, 0, str(i) * 25,
                                                      offset + i * (1 + offset) - (i == 2) * 3, True, 0.5, None,
                                                      {"env_steps": 500}))


def test_the_study_report_carries_what_the_runs_recorded_so_a_key_finds_its_row(tmp_path: Path) -> None:
    _study_store(tmp_path / "study.sqlite")
    assert main(["study", "report", "--store", str(tmp_path / "study.sqlite"), "--out", str(tmp_path / "out")]) == 0
    data = json.loads((tmp_path / "out" / "protocol-fidelity.json").read_text())
    assert data["reference"] == "ppo-paper" and data["format"] == 1
    [sine] = [row for row in data["rows"] if row["protocol"] == "sine"]
    assert (sine["protocol_name"], sine["protocol_params"], sine["task_version"], sine["sim_version"]) == (
        "sine", '{"period":8.0,"wavelength":5.0}', "2", "1")
    study = load_study(tmp_path / "out" / "protocol-fidelity.json")
    with RunStore(tmp_path / "study.sqlite", readonly=True) as store:
        spec = next(r.spec for r in store.runs() if r.spec.protocol == "sine")
    from morphbench.leaderboard.loading import ComparisonKey

    key = ComparisonKey(spec.protocol, canonical_json(spec.protocol_params), 1000, (5, 5), "1")
    found = study.find(key, "Walker-v0", "2")
    assert found is not None and found.protocol == "sine" and found.common == 5
    assert study.find(key, "Walker-v0", "1") is None
    assert study.find(replace(key, sim_version="2"), "Walker-v0", "2") is None


def test_a_row_holds_for_runs_that_differ_from_the_study_only_in_what_an_evaluation_keeps(tmp_path: Path) -> None:
    _study_store(tmp_path / "study.sqlite")
    assert main(["study", "report", "--store", str(tmp_path / "study.sqlite"), "--out", str(tmp_path / "out")]) == 0
    study = load_study(tmp_path / "out" / "protocol-fidelity.json")
    [paper] = [row for row in study.rows if row.protocol == "ppo-paper"]
    assert paper.protocol_params == '{"preset":"paper"}' and "keep_policy" in paper.result_free
    assert paper.cpu_measured is False, "records without cpu_seconds report wall seconds, marked as such"
    from morphbench.leaderboard.loading import ComparisonKey

    for kept in (True, False):  # the study ran keep_policy=false; a user's ppo run keeps its policy
        key = ComparisonKey("ppo", canonical_json({"preset": "paper", "keep_policy": kept, "time_limit": 9.0}), 1000, (5, 5), "1")
        assert study.find(key, "Walker-v0", "2") is paper
    other = ComparisonKey("ppo", canonical_json({"preset": "paper", "steps": 1000}), 1000, (5, 5), "1")
    assert study.find(other, "Walker-v0", "2") is None, "a parameter that changes the fitness still tells runs apart"


def test_a_study_whose_runs_of_one_protocol_disagree_on_versions_is_refused_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "study.sqlite"
    _study_store(path)
    with RunStore(path) as store:
        spec = RunSpec("study-sample", ("Walker-v0",), 1, "sine", {"wavelength": 5.0, "period": 8.0}, {}, 5, (5, 5))
        store.ensure_run(spec, Provenance("1", "1", "x", {}, sim_version="2", task_versions={"Walker-v0": "2"}))
    assert main(["study", "report", "--store", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench study report: ") and "simulator 2" in err and "separate stores" in err
    assert "\n" not in err


@pytest.mark.parametrize("content, problem", [
    ("not json", "not JSON data"),
    ('[{"task": "Walker-v0"}]', "not a protocol-fidelity study of format 1"),
    ('{"format": 1, "reference": "ppo-paper", "rows": [{"task": "Walker-v0"}]}', "row 0 is malformed"),
    ('{"format": 1, "reference": "ppo-paper", "rows": [' + "[" * 5000 + "]" * 5000 + "]}", "not JSON data"),
])
def test_a_malformed_study_file_is_refused_by_bench_report_in_one_line(
        content: str, problem: str, sine_store: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    study = tmp_path / "study.json"
    study.write_text(content)
    assert main(["report", "--store", str(sine_store), "--out", str(tmp_path / "out"),
                 "--fidelity", str(study)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("bench report: ")
    assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError, match=problem):
        load_study(study)


def test_the_study_ships_with_the_package_and_loads() -> None:
    assert importlib.resources.files("morphbench.leaderboard").joinpath(SHIPPED_STUDY).is_file()
    study = load_study()
    assert study.reference == "ppo-paper" and study.rows
    assert {row.protocol_name for row in study.rows} >= {"sine", "sine-es"}
    assert all(row.protocol_params == canonical_json(json.loads(row.protocol_params)) for row in study.rows)


@pytest.mark.slow
def test_the_wheel_holds_the_study(tmp_path: Path) -> None:
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path), str(ROOT)],
        check=True, capture_output=True,
    )
    [wheel] = tmp_path.glob("morphbench-*.whl")
    assert f"morphbench/leaderboard/{SHIPPED_STUDY}" in zipfile.ZipFile(wheel).namelist()
