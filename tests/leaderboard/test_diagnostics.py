"""Optimizer diagnostics: read from real and from damaged stores, plotted in the report and on the site."""

from __future__ import annotations

import csv
import html
import io
import sqlite3
import statistics
from pathlib import Path

import numpy as np
import pytest

from morphbench.executors import InlineExecutor
from morphbench.harness import execute, plan_runs
from morphbench.leaderboard.diagnostics import RUN_WIDE_SUFFIX, WHOLE_RUN, diagnostics_figure, method_diagnostics
from morphbench.leaderboard.loading import MAX_DIAGNOSTIC_CHARS, MAX_DIAGNOSTIC_KEYS, load_stores
from morphbench.leaderboard.metrics import analyse
from morphbench.leaderboard.naming import file_stem
from morphbench.leaderboard.plots import save_figure
from morphbench.store import RunStore

HOSTILE_OPTIMIZER = "<script>alert(1)</script>"

TASKS = ["Match-v0", "Trap-v0"]
TINY_MORPHVAE = {"population": 8, "latent_size": 8, "hidden_size": 16, "embed_size": 8, "hidden_layers": 1,
                 "updates_first": 3, "updates_last": 5}
"""A morphvae-h small enough that two seeds of three generations on the synthetic tasks take a few seconds."""


@pytest.fixture(scope="module")
def morphvae_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two seeds of a tiny multitask morphvae-h and one random search run, through the real harness."""
    path = tmp_path_factory.mktemp("diagnostics") / "runs.sqlite"
    specs = plan_runs(["morphvae-h"], TASKS, [0, 1], 24, optimizer_params=TINY_MORPHVAE)
    specs += plan_runs(["random"], TASKS[:1], [0], 24)
    with RunStore(path) as store:
        summaries = execute(specs, store, InlineExecutor())
    assert all(s.status == "finished" for s in summaries)
    return path


def test_the_diagnostics_a_real_morphvae_run_recorded_are_read_per_task_and_run_wide(morphvae_store: Path) -> None:
    dataset = load_stores([morphvae_store])
    [first, second] = [run for run in dataset.runs if run.record.spec.optimizer == "morphvae-h"]
    with RunStore(morphvae_store, readonly=True) as store:
        stored = store.diagnostics(first.run_id)
    assert set(first.diagnostics) == {None, *TASKS}
    assert {"train_kl", "train_reconstruction", "prior_mean_distance"} <= set(first.diagnostics[None])
    assert {"selection_ess_share", "sample_entropy", "hamming_to_best", "pool_size"} <= set(first.diagnostics["Match-v0"])
    kl = first.diagnostics[None]["train_kl"]
    assert kl.generations.tolist() == [d.generation for d in stored if d.task is None]
    assert kl.values.tolist() == [d.data["train_kl"] for d in stored if d.task is None]
    hamming = [d.data["hamming_to_best"] for d in stored if d.task == "Match-v0"]
    assert hamming[0] is None  # no best yet in generation 0: a missing point, not a skipped row
    assert np.isnan(first.diagnostics["Match-v0"]["hamming_to_best"].values[0])
    assert dataset.notes == []
    [random_run] = [run for run in dataset.runs if run.record.spec.optimizer == "random"]
    assert random_run.diagnostics == {}


def test_each_method_gets_one_panel_per_key_and_one_line_per_task_with_the_median_over_seeds(
        morphvae_store: Path) -> None:
    dataset = load_stores([morphvae_store])
    [result] = analyse(dataset)
    found = method_diagnostics(result)
    assert list(found) == ["morphvae-h (selection rank)"]  # random search reported nothing
    morphvae = found["morphvae-h (selection rank)"]
    assert morphvae.runs == 2
    ess = morphvae.panels["selection_ess_share"]
    assert [line.label for line in ess] == TASKS
    kl = morphvae.panels["train_kl" + RUN_WIDE_SUFFIX]
    assert [line.label for line in kl] == [WHOLE_RUN]
    runs = [run for run in dataset.runs if run.record.spec.optimizer == "morphvae-h"]
    at_zero = [run.diagnostics["Match-v0"]["selection_ess_share"].values[0] for run in runs]
    assert ess[0].median[0] == pytest.approx(statistics.median(at_zero))
    assert (ess[0].low[0], ess[0].high[0]) == (min(at_zero), max(at_zero))
    assert ess[0].runs.tolist() == [2, 2, 2]
    assert kl[0].generations.tolist() == [0, 1, 2]


def test_a_figure_has_one_panel_per_key(morphvae_store: Path, tmp_path: Path) -> None:
    [result] = analyse(load_stores([morphvae_store]))
    morphvae = method_diagnostics(result)["morphvae-h (selection rank)"]
    figure = diagnostics_figure(morphvae, result)
    titles = [ax.get_title() for ax in figure.axes if ax.get_visible()]
    assert titles == list(morphvae.panels)
    assert "train_kl (run-wide)" in titles and "selection_ess_share" in titles
    assert save_figure(figure, tmp_path, "diagnostics", ("png",)) == ["diagnostics.png"]


def test_the_report_and_the_site_show_each_reporting_methods_diagnostics_and_the_notes(small_site: Path) -> None:
    [key_dir] = [p for p in small_site.iterdir() if (p / "figures").is_dir()]
    figures = sorted(p.name for p in (key_dir / "figures").glob("diagnostics-*"))
    stem = "diagnostics-" + file_stem(HOSTILE_OPTIMIZER)
    assert figures == [f"{stem}.png", f"{stem}.svg"]  # ga and bo reported nothing
    markdown = (small_site / "report.md").read_text()
    assert "### Optimizer diagnostics" in markdown
    assert f"]({key_dir.name}/figures/{stem}.png)" in markdown
    index = (small_site / "index.html").read_text()
    assert f'src="{key_dir.name}/figures/{stem}.png"' in index
    assert f'alt="diagnostics of {html.escape(HOSTILE_OPTIMIZER)}"' in index
    note = "1 diagnostic entry with data that is not a JSON object skipped."
    assert note in markdown and note in index
    rows = list(csv.DictReader(io.StringIO((key_dir / "data" / "diagnostics.csv").read_text())))
    spread = [row for row in rows if row["diagnostic"] == "spread" and row["task"] == "Walker-v0"]
    assert [(row["generation"], row["median"], row["min"], row["max"], row["runs"]) for row in spread] == [
        ("0", "1.0", "1.0", "1.0", "1"), *((str(g), str(g + 0.5), str(float(g)), str(g + 1.0), "2") for g in range(1, 6))]
    assert {row["diagnostic"] for row in rows} == {"spread", "<loss> (run-wide)"}


def _damage(path: Path, run_id: str, task: str) -> None:
    """Diagnostics rows of every kind of damage, beside one good row, written straight into the table."""
    many_keys = "{" + ",".join(f'"k{i:03d}": {i}' for i in range(MAX_DIAGNOSTIC_KEYS + 5)) + "}"
    rows = [
        (run_id, 90, task, '{"good": 1.5, "missing": null}'),
        (run_id, 91, task, '{"good": '),                                       # malformed JSON
        (run_id, 92, task, "[1, 2, 3]"),                                       # not an object
        (run_id, 93, task, '{"good": ' + "1" * MAX_DIAGNOSTIC_CHARS + "}"),    # absurd size
        (run_id, 94, task, '{"good": NaN}'),                                   # a constant, not data
        (run_id, 95, task, '{"good": "high", "flag": true, "list": [1]}'),     # not numbers
        (run_id, 96, task, '{"good": 1e999}'),                                 # not finite
        (run_id, 97, task, '{"good": ' + "9" * 5000 + "}"),                    # an integer Python refuses to parse
        (run_id, 98, "Nowhere-v0", '{"good": 2}'),                             # not a task of the run
        (run_id, -1, task, '{"good": 2}'),                                     # negative generation
        (run_id, "late", task, '{"good": 2}'),                                 # generation not an integer
        (run_id, 99, task, '{"bad\\u0000key": 2}'),                            # a key that is not a name
        (run_id, 100, task, "[" * 10_000 + "]" * 10_000),                      # nested past the recursion limit
        (run_id, 101, "", many_keys),                                          # too many keys
        (run_id, 102, task, sqlite3.Binary(b'{"good": 3}')),                   # a blob, not text
        ("f" * 16, 0, task, '{"good": 4}'),                                    # a run the store does not hold
    ]
    db = sqlite3.connect(path)
    with db:
        db.execute("DELETE FROM diagnostics WHERE run_id = ?", (run_id,))
        db.executemany("INSERT INTO diagnostics VALUES (?, ?, ?, ?)", rows)
    db.close()


def test_a_store_with_damaged_diagnostics_is_read_and_reported_with_a_note_per_problem(
        morphvae_store: Path, tmp_path: Path) -> None:
    path = tmp_path / "damaged.sqlite"
    path.write_bytes(morphvae_store.read_bytes())
    dataset = load_stores([path])
    victim = next(run for run in dataset.runs if run.record.spec.optimizer == "morphvae-h")
    _damage(path, victim.run_id, "Match-v0")
    dataset = load_stores([path])
    run = next(r for r in dataset.runs if r.run_id == victim.run_id)
    good = run.diagnostics["Match-v0"]["good"]
    assert good.generations.tolist() == [90] and good.values.tolist() == [1.5]
    assert np.isnan(run.diagnostics["Match-v0"]["missing"].values).all()
    assert len({key for keys in run.diagnostics.values() for key in keys}) == MAX_DIAGNOSTIC_KEYS
    notes = " ".join(dataset.notes)
    for why in ("data that is not a JSON object", f"data that is not text of at most {MAX_DIAGNOSTIC_CHARS}",
                "a value that is not a finite number or null", "a task that is not one of the run's",
                "a generation that is not a non-negative integer", "a key that is not a name",
                f"a key beyond the first {MAX_DIAGNOSTIC_KEYS}"):
        assert why in notes, why
    assert "9 diagnostic entries with data that is not a JSON object" not in notes  # counted per kind
    assert all(note.startswith(f"damaged.sqlite: run {victim.run_id}:") for note in dataset.notes)
    [result] = analyse(dataset)
    assert "good" in method_diagnostics(result)["morphvae-h (selection rank)"].panels
