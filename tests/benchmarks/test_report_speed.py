"""Speed of ``bench report`` on a paper-sized store: 7 methods x 6 tasks x 3 seeds x 1000 evaluations.

Run with ``pytest tests/benchmarks/test_report_speed.py --benchmark-only -m ''``. The target is
a report (metrics, statistics, every table and figure) in under 60 s on the 2-core dev machine;
the site (the report plus its pages) is measured too.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from morphbench.leaderboard.loading import load_stores
from morphbench.leaderboard.report import ReportOptions, build_report
from morphbench.leaderboard.site import build_site
from morphbench.store import Provenance, RunSpec, RunStore

METHODS = ("ga", "bo", "cppn-neat", "se", "robogan", "morphvae-b", "morphvae-h")
TASKS = ("Walker-v0", "Climber-v0", "UpStepper-v0", "Catcher-v0", "Carrier-v0", "Pusher-v0")
SEEDS = (0, 1, 2)
BUDGET = 1000
GENERATION_SIZE = 25
PROVENANCE = Provenance("1.0", "0.1.0", "abc1234", {"host": "benchmark"}, "1", {})
INFO = '{"env_steps":500}'
"""Each valid evaluation records the steps it simulated (one 500-step episode)."""


def write_paper_sized_store(path: Path, seed: int = 0) -> int:
    """A store like the paper's experiment: every method, task and seed with a full budget.

    Runs are created through :class:`RunStore`; evaluations go in with one ``executemany`` per
    run (the harness commits them one by one, which is far slower to generate). Fitness rises
    with the evaluation index at a per-method rate plus noise; designs are random digits.

    Returns:
        The number of evaluations written.
    """
    rng = np.random.default_rng(seed)
    digits = np.frombuffer(b"01234", dtype=np.uint8)
    with RunStore(path) as store:
        specs = []
        for skill, method in enumerate(METHODS):
            for task in TASKS:
                for run_seed in SEEDS:
                    spec = RunSpec(method, (task,), run_seed, "sine-es", {"steps": 100}, {}, BUDGET, (5, 5))
                    store.ensure_run(spec, PROVENANCE)
                    specs.append((spec, skill))
    db = sqlite3.connect(path)
    rows = []
    for spec, skill in specs:
        progress = np.log1p(np.arange(BUDGET)) * (0.4 + 0.1 * skill)
        fitness = progress + rng.normal(0.0, 1.0, BUDGET)
        valid = rng.random(BUDGET) > 0.02
        fitness[~valid] = -3.0
        codes = digits[rng.integers(0, 5, size=(BUDGET, 25))]
        designs = [bytes(row).decode("ascii") for row in codes]
        task = spec.tasks[0]
        rows.extend(
            (spec.run_id, task, i, i // GENERATION_SIZE, designs[i], float(fitness[i]), int(valid[i]), 1.0, None,
             INFO if valid[i] else "{}", 0.9)
            for i in range(BUDGET)
        )
    with db:
        db.executemany("INSERT INTO evaluations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", rows)
        db.execute("UPDATE runs SET status='finished', finished_at=updated_at")
    db.close()
    return len(rows)


@pytest.fixture(scope="module")
def paper_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("speed") / "paper.sqlite"
    assert write_paper_sized_store(path) == len(METHODS) * len(TASKS) * len(SEEDS) * BUDGET
    return path


def test_report_of_126000_evaluations(benchmark, paper_store: Path, tmp_path: Path) -> None:
    def report() -> None:
        build_report(load_stores([paper_store]), tmp_path / "report", ReportOptions())

    benchmark.pedantic(report, rounds=1, iterations=1)
    assert (tmp_path / "report" / "report.md").is_file()


def test_leaderboard_site_of_126000_evaluations(benchmark, paper_store: Path, tmp_path: Path) -> None:
    def site() -> None:
        build_site(load_stores([paper_store]), tmp_path / "site", ReportOptions())

    benchmark.pedantic(site, rounds=1, iterations=1)
    assert (tmp_path / "site" / "index.html").is_file()
