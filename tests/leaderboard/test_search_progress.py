"""scripts/search_progress.py: best-so-far at fixed evaluation counts, and whether a run still improves late."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

from .conftest import write_run

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "search_progress.py"


def _tables(capsys: pytest.CaptureFixture[str], *stores: Path) -> tuple[list[list[str]], ...]:
    """The per-run table and the summary table the script prints, as rows of cells."""
    assert runpy.run_path(str(SCRIPT))["main"]([str(store) for store in stores]) == 0
    per_run, summary = capsys.readouterr().out.strip().split("\n\n")
    return tuple([[cell.strip() for cell in line.strip("|").split("|")] for line in table.splitlines()[2:]]
                 for table in (per_run, summary))


def test_best_so_far_at_each_checkpoint_and_late_improvement(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "runs.sqlite"
    climbing = [float(i) for i in range(600)]
    flat_after_first = [5.0] + [1.0] * 599
    write_run(store, "ga", {"Walker-v0": climbing}, optimizer_params={"rate": 0.1})
    write_run(store, "ga", {"Walker-v0": flat_after_first}, optimizer_params={"rate": 0.5})
    write_run(store, "random", {"Walker-v0": climbing[:300]}, budget=1000, status="running")
    rows = {row[0]: row for row in _tables(capsys, store)[0]}
    assert rows["ga (rate 0.1)"][1:] == ["0", "finished", "Walker-v0", "600", "99.000", "249.000", "499.000", "-", "-",
                                         "yes"]
    assert rows["ga (rate 0.5)"][4:] == ["600", "5.000", "5.000", "5.000", "-", "-", "no"]
    assert rows["random"][2:] == ["running", "Walker-v0", "300", "99.000", "249.000", "-", "-", "-", "-"]


def test_the_summary_is_the_mean_final_best_over_the_seeds_of_finished_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "runs.sqlite"
    for seed, top in ((0, 3.0), (1, 5.0), (2, 1000.0)):
        write_run(store, "ga", {"Walker-v0": [top] + [float(i) for i in range(599)]}, seed=seed)
    write_run(store, "ga", {"Walker-v0": [100.0] * 10}, seed=3, budget=600, status="running")
    [row] = _tables(capsys, store)[1]
    assert row == ["ga", "Walker-v0", "3", "732.000", "598.000 - 1000.000", "2 of 3"]
