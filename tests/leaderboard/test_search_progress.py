"""scripts/search_progress.py: best-so-far at fixed evaluation counts, and whether a run still improves late."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

from .conftest import write_run

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "search_progress.py"


def _table(capsys: pytest.CaptureFixture[str], *stores: Path) -> list[list[str]]:
    assert runpy.run_path(str(SCRIPT))["main"]([str(store) for store in stores]) == 0
    rows = [line.strip("|").split("|") for line in capsys.readouterr().out.splitlines()[2:]]
    return [[cell.strip() for cell in row] for row in rows]


def test_best_so_far_at_each_checkpoint_and_late_improvement(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "runs.sqlite"
    climbing = [float(i) for i in range(600)]
    flat_after_first = [5.0] + [1.0] * 599
    write_run(store, "ga", {"Walker-v0": climbing}, optimizer_params={"rate": 0.1})
    write_run(store, "ga", {"Walker-v0": flat_after_first}, optimizer_params={"rate": 0.5})
    write_run(store, "random", {"Walker-v0": climbing[:300]}, budget=1000, status="running")
    rows = {row[0]: row for row in _table(capsys, store)}
    assert rows["ga (rate 0.1)"][3:] == ["600", "99.000", "249.000", "499.000", "-", "-", "yes"]
    assert rows["ga (rate 0.5)"][3:] == ["600", "5.000", "5.000", "5.000", "-", "-", "no"]
    assert rows["random"][1:] == ["running", "Walker-v0", "300", "99.000", "249.000", "-", "-", "-", "-"]
