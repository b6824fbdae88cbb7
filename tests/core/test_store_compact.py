"""`bench store compact`: a store rewritten in less space keeps every record and every array."""

from __future__ import annotations

import io
import sqlite3
from pathlib import Path

import numpy as np

from morphbench.rollouts import ACTIONS_ARTIFACT, ACTIONS_KEY, decode_actions
from morphbench.store import RunStore
from tests.verify._stores import bench, make_store, sql


def _artifacts(path: Path) -> dict[tuple[str, str, str, str], bytes]:
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        rows = db.execute("SELECT run_id, task, design, name, data FROM artifacts").fetchall()
    return {tuple(row[:4]): bytes(row[4]) for row in rows}


def test_compacting_compresses_kept_actions_and_keeps_records_arrays_and_other_artifacts(tmp_path: Path, capsys) -> None:
    store = make_store(tmp_path / "kept.sqlite", ["random"], ["Walker-v0"], 3, "sine", {"keep_actions": True})
    with RunStore(store, readonly=True) as opened:
        [run] = opened.runs()
        records = opened.evaluations(run.run_id)
    first = records[0]
    plain = io.BytesIO()
    np.savez(plain, **{ACTIONS_KEY: decode_actions(_artifacts(store)[(run.run_id, first.task, first.design, ACTIONS_ARTIFACT)])})
    sql(store, f"UPDATE artifacts SET data = x'{plain.getvalue().hex()}' WHERE design = '{first.design}'",
        f"INSERT INTO artifacts VALUES ('{run.run_id}', '{first.task}', '{first.design}', 'notes.txt', x'{b'kept as is'.hex()}')")
    before = _artifacts(store)

    assert bench("store", "compact", store) == 0
    assert "every record kept" in capsys.readouterr().out
    after = _artifacts(store)
    assert after.keys() == before.keys()
    assert after[(run.run_id, first.task, first.design, "notes.txt")] == b"kept as is"
    key = (run.run_id, first.task, first.design, ACTIONS_ARTIFACT)
    assert len(after[key]) < len(before[key])
    for name, data in after.items():
        if name[3] == ACTIONS_ARTIFACT:
            assert np.array_equal(decode_actions(data), decode_actions(before[name]))
    with RunStore(store, readonly=True) as opened:
        assert opened.evaluations(run.run_id) == records
    assert bench("verify", "--store", store, "--all", "--executor", "inline") == 0


def test_compacting_a_missing_store_is_refused_in_one_line(tmp_path: Path, capsys) -> None:
    assert bench("store", "compact", tmp_path / "missing.sqlite") == 2
    out = capsys.readouterr().out.strip()
    assert out.startswith("bench store compact: ") and "no such store" in out and len(out.splitlines()) == 1
