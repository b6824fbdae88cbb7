"""The state enums (RunStatus, Skipped, VerificationStatus): stored, read and printed as the very
words they were before they were enums, and an unknown stored status refused with one clear line."""

from __future__ import annotations

import ast
import csv
import io
import json
import sqlite3
import sys
from pathlib import Path

import pytest

import morphbench.states
from morphbench.harness import Skipped, execute, plan_runs
from morphbench.executors import InlineExecutor
from morphbench.progress import ended_note
from morphbench.states import VerificationStatus
from morphbench.store import Provenance, RunSpec, RunStatus, RunStore, StoreError

SPEC = RunSpec("ga", ("Match-v0",), 0, "none", {}, {"rate": 0.1}, 10, (5, 5))
PROVENANCE = Provenance("0.1.0", "0.1.0", "abc", {"cpus": 2})
MEMBERS = [*RunStatus, *Skipped, *VerificationStatus]


def stored_status(path: Path) -> tuple[str, str]:
    """The run's status column as SQLite holds it: (value, SQLite type)."""
    db = sqlite3.connect(path)
    try:
        return db.execute("SELECT status, typeof(status) FROM runs WHERE run_id = ?", (SPEC.run_id,)).fetchone()
    finally:
        db.close()


@pytest.mark.parametrize("final", [RunStatus.FINISHED, RunStatus.STALLED, RunStatus.FAILED], ids=str)
def test_a_status_round_trips_through_a_store_as_its_text(tmp_path: Path, final: RunStatus) -> None:
    path = tmp_path / "s.sqlite"
    with RunStore(path) as store:
        assert store.ensure_run(SPEC, PROVENANCE).status is RunStatus.RUNNING
        assert stored_status(path) == ("running", "text")
        store.finish(SPEC.run_id, "me", final, "why", 3, 0)
    assert stored_status(path) == (final.value, "text")
    with RunStore(path, readonly=True) as store:
        [run] = store.runs()
    assert run.status is final and type(run.status) is RunStatus


def test_a_failed_run_reopened_is_running_again(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with RunStore(path) as store:
        store.ensure_run(SPEC, PROVENANCE)
        store.finish(SPEC.run_id, "me", RunStatus.FAILED, "boom", 1, 0)
        store.reopen(SPEC.run_id)
        assert store.run(SPEC.run_id).status is RunStatus.RUNNING
    assert stored_status(path) == ("running", "text")


def test_finish_takes_the_text_of_a_final_status_and_refuses_running(tmp_path: Path) -> None:
    with RunStore(tmp_path / "s.sqlite") as store:
        store.ensure_run(SPEC, PROVENANCE)
        with pytest.raises(ValueError, match=r"final status must be one of \('finished', 'stalled', 'failed'\), got 'done'"):
            store.finish(SPEC.run_id, "me", "done", None, 0, 0)  # type: ignore[arg-type]
        with pytest.raises(ValueError, match="final status must be one of"):
            store.finish(SPEC.run_id, "me", RunStatus.RUNNING, None, 0, 0)
        store.finish(SPEC.run_id, "me", "stalled", None, 0, 0)  # type: ignore[arg-type]
        assert store.run(SPEC.run_id).status is RunStatus.STALLED


@pytest.mark.parametrize("value", ["done", "Finished", "finished ", b"finished"], ids=repr)
def test_an_unknown_status_in_a_store_is_one_line_naming_the_store_run_and_value(tmp_path: Path, value: object) -> None:
    path = tmp_path / "s.sqlite"
    with RunStore(path) as store:
        store.ensure_run(SPEC, PROVENANCE)
    db = sqlite3.connect(path)
    with db:
        db.execute("UPDATE runs SET status = ?", (value,))
    db.close()
    with RunStore(path, readonly=True) as store, pytest.raises(StoreError) as error:
        store.runs()
    assert str(error.value) == f"{path}: run {SPEC.run_id!r} has unknown status {value!r}"


def test_final_and_complete_statuses() -> None:
    assert [s for s in RunStatus if s.is_final()] == [RunStatus.FINISHED, RunStatus.STALLED, RunStatus.FAILED]
    assert [s for s in RunStatus if s.is_complete()] == [RunStatus.FINISHED, RunStatus.STALLED]


def test_verification_statuses_rank_from_best_to_worst() -> None:
    assert [s.value for s in VerificationStatus] == ["verified", "unverified", "failed"]


@pytest.mark.parametrize("member", MEMBERS, ids=lambda member: f"{type(member).__name__}.{member.name}")
def test_a_member_prints_writes_and_compares_as_its_value(member: RunStatus) -> None:
    value = member.value
    assert str(member) == f"{member}" == format(member) == "%s" % member == "{}".format(member) == value
    assert f"[{member:>12}]" == f"[{value:>12}]"
    assert json.dumps({member: [member]}) == json.dumps({value: [value]})
    buffer = io.StringIO()
    csv.writer(buffer).writerow([member])
    assert buffer.getvalue() == f"{value}\r\n"
    assert member == value and hash(member) == hash(value) and {value: 1}[member] == 1
    assert type(member).parse(value) is member and type(member).parse(member) is member
    assert type(member).parse(value.upper()) is None


def test_a_run_found_ended_prints_as_before(tmp_path: Path) -> None:
    specs = plan_runs(["random"], ["Match-v0"], budget=6)
    with RunStore(tmp_path / "s.sqlite") as store:
        [first] = execute(specs, store, InlineExecutor())
        [again] = execute(specs, store, InlineExecutor())
    assert first.status is RunStatus.FINISHED and again.status is RunStatus.FINISHED and again.already_ended
    assert ended_note(first).startswith("finished, 6 of 6, best ")
    assert ended_note(again).startswith("already finished, skipped (6 of 6, best ")


def test_the_states_import_only_the_standard_library_so_the_leaderboard_may_import_them() -> None:
    source = Path(morphbench.states.__file__)
    imported = {alias.name for node in ast.walk(ast.parse(source.read_text())) if isinstance(node, ast.Import)
                for alias in node.names}
    imported |= {node.module for node in ast.walk(ast.parse(source.read_text()))
                 if isinstance(node, ast.ImportFrom) and node.module}
    assert {name.split(".")[0] for name in imported} <= set(sys.stdlib_module_names) | {"__future__"}
