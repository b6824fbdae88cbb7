"""Issue 18's acceptance: a store made by the real `bench run` on 2 workers, verified, then tampered with."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from morphbench.store import EvaluationRecord, RunStore

from tests.verify._stores import bench, sql

pytestmark = pytest.mark.slow

BUDGET = 3
TASKS = ("Walker-v0", "Carrier-v0")
WORKERS = ("--workers", "2", "--executor", "process")


@pytest.fixture(scope="module")
def honest_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """GA and random search on two robot tasks under sine and a 3-rollout sine-es, by `bench run`."""
    path = tmp_path_factory.mktemp("acceptance") / "honest.sqlite"
    for protocol in ("sine", "sine-es:rollouts=3,popsize=2"):
        code = bench("run", "--task", *TASKS, "--optimizer", "ga", "random", "--budget", BUDGET, "--protocol", protocol,
                     "--param", "ga.population=2", "--store", path, *WORKERS)
        assert code == 0
    return path


@pytest.fixture
def store(honest_store: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "copy.sqlite"
    shutil.copy(honest_store, copy)
    return copy


def _run(path: Path, optimizer: str, protocol: str, task: str = "Walker-v0") -> str:
    with RunStore(path, readonly=True) as opened:
        [run_id] = [r.run_id for r in opened.runs() if (r.spec.optimizer, r.spec.protocol, r.spec.tasks) == (optimizer, protocol, (task,))]
    return run_id


def _first_record(path: Path, run_id: str) -> EvaluationRecord:
    with RunStore(path, readonly=True) as opened:
        return opened.evaluations(run_id)[0]


def test_the_honest_store_is_verified(honest_store: Path, capsys) -> None:
    assert bench("verify", "--store", honest_store, *WORKERS) == 0
    out = capsys.readouterr().out
    assert "8 run(s): 8 verified, 0 unverified, 0 failed" in out


def test_a_fitness_changed_with_sqlite3_is_named(store: Path, capsys) -> None:
    run_id = _run(store, "random", "sine-es")
    record = _first_record(store, run_id)
    sql(store, f"UPDATE evaluations SET fitness = {record.fitness + 1.0!r} WHERE run_id = '{run_id}' AND idx = 0 "
               f"AND task = '{record.task}'")
    assert bench("verify", "--store", store, "--all", *WORKERS) == 1
    out = capsys.readouterr().out
    assert (f"DIFFERS run {run_id} {record.task} design {record.design}: recorded {record.fitness + 1.0!r}, "
            f"replayed {record.fitness!r}") in out


def test_a_design_changed_with_sqlite3_is_named(store: Path, capsys) -> None:
    run_id = _run(store, "ga", "sine")
    record = _first_record(store, run_id)
    changed = "".join("3" if d in "34" else "4" if d in "12" else d for d in record.design)
    sql(store, f"UPDATE evaluations SET design = '{changed}' WHERE run_id = '{run_id}' AND idx = 0 AND task = '{record.task}'")
    assert bench("verify", "--store", store, "--all", *WORKERS) == 1
    out = capsys.readouterr().out
    assert f"DIFFERS run {run_id} {record.task} design {changed}: recorded {record.fitness!r}" in out


def test_records_duplicated_beyond_the_budget_are_named_by_the_rules(store: Path, capsys) -> None:
    run_id = _run(store, "random", "sine")
    sql(
        store,
        "CREATE TABLE copied AS SELECT * FROM evaluations",
        f"INSERT INTO copied SELECT run_id, task, idx + {BUDGET}, generation, design, fitness, valid, seconds, error, "
        f"info, cpu_seconds FROM evaluations WHERE run_id = '{run_id}'",
        "DROP TABLE evaluations",
        "ALTER TABLE copied RENAME TO evaluations",
    )
    assert bench("verify", "--store", store, "--sample", "1", *WORKERS) == 1
    out = capsys.readouterr().out
    assert f"PROBLEM run {run_id}: Walker-v0 has {2 * BUDGET} records, above the run's budget of {BUDGET}" in out


@pytest.mark.parametrize("protocol", ["sine", "sine-es"])
def test_the_best_record_of_each_protocol_replays_to_its_fitness(honest_store: Path, protocol: str, capsys) -> None:
    run_id = _run(honest_store, "ga", protocol)
    assert bench("show", "--store", honest_store, "--run", run_id, "--rank", 1) == 0
    out = capsys.readouterr().out
    assert "(identical)" in out, out
