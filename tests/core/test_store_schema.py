"""The store's schema: upgrades from schemas 1 and 2, versions with every run, diagnostics,
surrogate steps, the CPU time of every evaluation."""

from __future__ import annotations

import shutil
import sqlite3
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest

from morphbench.cli import main
from morphbench.executors import InlineExecutor
from morphbench.harness import execute, plan_runs, provenance
from morphbench.registry import TASKS
from morphbench.sim import SIM_VERSION
from morphbench.store import (
    SCHEMA_VERSION,
    Diagnostic,
    EvaluationRecord,
    OutdatedStoreError,
    Provenance,
    RunSpec,
    RunStore,
    StoreError,
    upgrade_store,
)

SCHEMA_1_STORE = Path(__file__).parent / "data" / "store-schema-1.sqlite"
"""A store written by morphbench at commit 49c7d87 (schema 1): a finished single-task run with
three evaluations and an artifact, and an unfinished two-task run with an invalid design."""
FINISHED_RUN, UNFINISHED_RUN = "3c63b6b6a9af9a08", "53920cc05b0e9d39"
SCHEMA_2_STORE = Path(__file__).parent / "data" / "store-schema-2.sqlite"
"""A store written by morphbench at commit 5b44e27 (schema 2): a finished random-search run of six
evaluations on Match-v0 and a finished GA run of four on Walker-v0 under ``sine``."""

REPORTING_OPTIMIZER = '''
import numpy as np
from morphbench import Candidate, Optimizer


class Reporting(Optimizer):
    """Samples 5 designs a generation and reports how many valid results it was told."""
    name = "reporting"

    def __init__(self, space, tasks, seed, **params):
        super().__init__(space, tasks, seed, **params)
        self.rng = np.random.default_rng(seed)
        self.generation = 0

    def ask(self):
        self.record({"asked_in": self.generation})
        return [Candidate(self.task, d) for d in self.space.sample(self.rng, 5)]

    def tell(self, results):
        self.record({"valid": sum(r.valid for r in results)}, task=self.task)
        self.record({"told": len(results)})
        self.generation += 1
'''


@pytest.fixture
def schema_1_store(tmp_path: Path) -> Path:
    """A copy of the schema-1 store to upgrade."""
    path = tmp_path / "old.sqlite"
    shutil.copy(SCHEMA_1_STORE, path)
    return path


@pytest.fixture
def reporting_optimizer(install_plugin: Callable[..., Path]) -> None:
    install_plugin(
        "reporting-optimizer",
        {"morphbench.optimizers": {"reporting": "reporting_optimizer:Reporting"}},
        {"reporting_optimizer": REPORTING_OPTIMIZER},
    )


def test_an_older_store_is_refused_untouched_with_the_command_that_upgrades_it(schema_1_store: Path) -> None:
    before = schema_1_store.read_bytes()
    for readonly in (False, True):
        with pytest.raises(OutdatedStoreError, match=f"schema version 1, this morphbench reads {SCHEMA_VERSION}; upgrade it with `bench store upgrade {schema_1_store}`"):
            RunStore(schema_1_store, readonly=readonly)
    assert schema_1_store.read_bytes() == before


def test_upgrading_keeps_every_record_and_gives_old_runs_version_1(schema_1_store: Path) -> None:
    assert upgrade_store(schema_1_store) == (1, SCHEMA_VERSION)
    with RunStore(schema_1_store, readonly=True) as store:
        finished, unfinished = store.run(FINISHED_RUN), store.run(UNFINISHED_RUN)
        assert finished.status == "finished" and unfinished.status == "running"
        assert finished.provenance.sim_version == "1" and finished.provenance.task_versions == {"Walker-v0": "1"}
        assert unfinished.provenance.task_versions == {"Carrier-v0": "1", "Walker-v0": "1"}
        assert finished.provenance.git_revision == "49c7d87" and finished.surrogate_steps == 0
        assert [(e.index, e.fitness, e.info.get("reset_seed")) for e in store.evaluations(FINISHED_RUN)] == [
            (0, 1.5, 7), (1, 2.5, 8), (2, 3.5, 9)
        ]
        assert [e.valid for e in store.evaluations(UNFINISHED_RUN, "Walker-v0")] == [True, False]
        assert store.artifact(FINISHED_RUN, "Walker-v0", "3333333333330333303333033", "policy.npz") == b"\x00\x01\x02"
        assert store.diagnostics(FINISHED_RUN) == [] and store.surrogate_rollouts(FINISHED_RUN) == []


def test_a_schema_2_store_upgrades_keeping_its_records_with_cpu_time_unknown(tmp_path: Path) -> None:
    path = tmp_path / "two.sqlite"
    shutil.copy(SCHEMA_2_STORE, path)
    with pytest.raises(OutdatedStoreError, match=f"schema version 2, this morphbench reads {SCHEMA_VERSION}"):
        RunStore(path, readonly=True)
    with sqlite3.connect(path) as db:
        before = db.execute("SELECT run_id, task, idx, design, fitness, valid, seconds, error, info FROM evaluations ORDER BY run_id, task, idx").fetchall()
    assert upgrade_store(path) == (2, SCHEMA_VERSION)
    with RunStore(path, readonly=True) as store:
        runs = store.runs()
        assert {r.spec.optimizer: r.status for r in runs} == {"random": "finished", "ga": "finished"}
        after = [e for r in sorted(runs, key=lambda r: r.run_id) for e in store.evaluations(r.run_id)]
    assert [(e.run_id, e.task, e.index, e.design, e.fitness, e.valid, e.seconds, e.error) for e in after] == [row[:8] for row in before]
    assert len(after) == 10 and all(e.cpu_seconds is None for e in after)


def test_every_simulated_evaluation_records_its_cpu_time(tmp_path: Path) -> None:
    store_path = tmp_path / "cpu.sqlite"
    assert main(["run", "--task", "Walker-v0", "--optimizer", "random", "--budget", "3", "--protocol", "sine",
                 "--store", str(store_path), "--executor", "inline"]) == 0
    with RunStore(store_path, readonly=True) as store:
        records = store.evaluations(store.runs()[0].run_id)
    assert len(records) == 3
    for record in records:
        assert record.cpu_seconds is not None and 0.0 < record.cpu_seconds <= record.seconds + 0.05


def test_upgrading_a_current_store_changes_nothing_and_unknown_files_are_refused(tmp_path: Path) -> None:
    RunStore(tmp_path / "new.sqlite").close()
    assert upgrade_store(tmp_path / "new.sqlite") == (SCHEMA_VERSION, SCHEMA_VERSION)
    with pytest.raises(StoreError, match="no such store"):
        upgrade_store(tmp_path / "missing.sqlite")
    (tmp_path / "text.sqlite").write_text("not a database")
    with pytest.raises(StoreError, match="not a morphbench store"):
        upgrade_store(tmp_path / "text.sqlite")
    with sqlite3.connect(tmp_path / "new.sqlite") as db:
        db.execute("UPDATE meta SET value='99' WHERE key='schema_version'")
    with pytest.raises(StoreError, match="newer than this morphbench"):
        upgrade_store(tmp_path / "new.sqlite")


def test_bench_store_upgrade_then_bench_run_resumes_the_old_store(schema_1_store: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["store", "upgrade", str(schema_1_store)]) == 0
    assert f"upgraded from schema version 1 to {SCHEMA_VERSION}" in capsys.readouterr().out
    assert main(["store", "upgrade", str(schema_1_store)]) == 0
    assert f"already at schema version {SCHEMA_VERSION}" in capsys.readouterr().out
    assert main(["run", "--task", "Match-v0", "--optimizer", "random", "--budget", "5", "--store", str(schema_1_store), "--executor", "inline"]) == 0
    with RunStore(schema_1_store, readonly=True) as store:
        assert len(store.runs()) == 3


def test_bench_run_on_an_older_store_says_how_to_upgrade_it(schema_1_store: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--task", "Match-v0", "--optimizer", "random", "--budget", "5", "--store", str(schema_1_store)]) == 2
    assert f"bench store upgrade {schema_1_store}" in capsys.readouterr().err


def test_every_run_records_the_simulator_and_task_versions(tmp_path: Path) -> None:
    specs = plan_runs(["random"], ["Match-v0"], budget=5)
    with RunStore(tmp_path / "s.sqlite") as store:
        execute(specs, store, InlineExecutor())
        provenance = store.run(specs[0].run_id).provenance
    assert provenance.sim_version == SIM_VERSION
    assert provenance.task_versions == {"Match-v0": TASKS.get("Match-v0").version}


def test_a_run_recorded_with_another_task_version_is_not_resumed(tmp_path: Path) -> None:
    specs = plan_runs(["random"], ["Match-v0"], budget=10)
    current = provenance("random", ["Match-v0"])
    with RunStore(tmp_path / "s.sqlite") as store:
        store.ensure_run(specs[0], replace(current, task_versions={"Match-v0": "0"}))
        [summary] = execute(specs, store, InlineExecutor())
        assert summary.status == "skipped" and "Match-v0 version 0" in summary.reason
        assert store.evaluations(specs[0].run_id) == []


def test_what_an_optimizer_records_is_kept_per_generation_and_a_resumed_run_keeps_it_once(tmp_path: Path, reporting_optimizer: None) -> None:
    specs = plan_runs(["reporting"], ["Match-v0"], budget=10)
    with RunStore(tmp_path / "s.sqlite") as store:
        execute(specs, store, InlineExecutor())
        first = store.diagnostics(specs[0].run_id)
        with sqlite3.connect(tmp_path / "s.sqlite") as db:
            db.execute("UPDATE runs SET status='running'")
            db.execute("DELETE FROM evaluations WHERE generation=1")
        execute(specs, store, InlineExecutor())
        assert store.diagnostics(specs[0].run_id) == first
    assert first == [
        Diagnostic(0, None, {"asked_in": 0, "told": 5}),
        Diagnostic(0, "Match-v0", {"valid": 5}),
        Diagnostic(1, None, {"asked_in": 1, "told": 5}),
        Diagnostic(1, "Match-v0", {"valid": 5}),
    ]


def test_record_refuses_data_that_is_not_json_and_tasks_not_its_own(reporting_optimizer: None) -> None:
    from morphbench.design import DesignSpace
    from morphbench.registry import OPTIMIZERS

    optimizer = OPTIMIZERS.get("reporting")(DesignSpace(), ["Match-v0"], 0)
    with pytest.raises(ValueError, match="must be JSON values"):
        optimizer.record({"loss": float("nan")})
    with pytest.raises(ValueError, match="task 'Walker-v0' is not one of"):
        optimizer.record({"loss": 1.0}, task="Walker-v0")


def test_surrogate_steps_are_set_per_generation_and_summed_on_the_run(tmp_path: Path) -> None:
    spec = RunSpec("ga", ("Walker-v0",), 0, "sine", {}, {}, 10, (5, 5))
    with RunStore(tmp_path / "s.sqlite") as store:
        store.ensure_run(spec, Provenance("1", "1", "x", {}))
        store.record_surrogate_rollouts(spec.run_id, 0, 3, 1500)
        store.record_surrogate_rollouts(spec.run_id, 1, 2, 1000)
        store.record_surrogate_rollouts(spec.run_id, 1, 2, 1000)
        assert store.run(spec.run_id).surrogate_steps == 2500
        assert store.surrogate_rollouts(spec.run_id) == [(0, 3, 1500), (1, 2, 1000)]


def test_an_evaluation_and_its_artifacts_are_committed_together_or_not_at_all(tmp_path: Path) -> None:
    spec = RunSpec("ga", ("Walker-v0",), 0, "sine", {}, {}, 10, (5, 5))
    record = EvaluationRecord(spec.run_id, "Walker-v0", 0, 0, "3" * 25, 1.0, True, 0.1)
    with RunStore(tmp_path / "s.sqlite") as store:
        store.ensure_run(spec, Provenance("1", "1", "x", {}))
        with pytest.raises(TypeError):
            store.add_evaluation(record, {"policy.npz": b"ok", "broken": object()})  # type: ignore[dict-item]
        assert store.evaluations(spec.run_id) == [] and store.artifact_names(spec.run_id, "Walker-v0", "3" * 25) == []
        store.add_evaluation(record, {"policy.npz": b"weights"})
        assert store.artifact(spec.run_id, "Walker-v0", "3" * 25, "policy.npz") == b"weights"
