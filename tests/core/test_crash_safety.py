"""The run store under SIGKILL and under two `bench run` processes at once."""

from __future__ import annotations

import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from morphbench.executors import InlineExecutor
from morphbench.harness import execute, plan_runs
from morphbench.store import RunStore

BENCH = [sys.executable, "-m", "morphbench"]
MAX_KILLS = 8


def records(store_path: Path) -> dict[str, list[tuple]]:
    with RunStore(store_path, readonly=True) as store:
        return {
            run.run_id: [(r.task, r.index, r.generation, r.design, r.fitness, r.valid, r.error, r.info) for r in store.evaluations(run.run_id)]
            for run in store.runs()
        }


def bench_run(store: Path, executor: str, budget: int, seeds: list[str]) -> list[str]:
    return BENCH + ["run", "--task", "Slow-v0", "--optimizer", "ga", "random", "--budget", str(budget),
                    "--seed", *seeds, "--executor", executor, "--workers", "2", "--store", str(store)]


@pytest.mark.parametrize("executor", ["inline", "process"])
def test_a_run_killed_at_random_points_resumes_to_exactly_the_uninterrupted_records(
    tmp_path: Path, test_tasks, executor: str
) -> None:
    budget = 200
    with RunStore(tmp_path / "whole.sqlite") as store:
        execute(plan_runs(["ga", "random"], ["Slow-v0"], [5], budget), store, InlineExecutor())
    expected = records(tmp_path / "whole.sqlite")

    killed = tmp_path / "killed.sqlite"
    moments = random.Random(executor).sample(range(5, 21), MAX_KILLS)
    kills = 0
    for tenths in moments:
        process = subprocess.Popen(bench_run(killed, executor, budget, ["5"]), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            process.wait(timeout=tenths / 10 + 0.5)
        except subprocess.TimeoutExpired:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
            kills += 1
        if process.returncode == 0:
            break
    subprocess.run(bench_run(killed, executor, budget, ["5"]), check=True, capture_output=True)
    assert kills >= 1
    assert records(killed) == expected
    with RunStore(killed, readonly=True) as store:
        assert {run.status for run in store.runs()} == {"finished"}


def test_two_bench_run_processes_share_one_store_without_corrupting_it(tmp_path: Path, test_tasks) -> None:
    store = tmp_path / "shared.sqlite"
    first = subprocess.Popen(bench_run(store, "inline", 60, ["0", "1", "2"]), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    time.sleep(0.3)
    second = subprocess.Popen(bench_run(store, "inline", 60, ["2", "1", "0"]), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert first.wait(timeout=240) == 0, first.stderr.read().decode()
    assert second.wait(timeout=240) == 0, second.stderr.read().decode()
    with sqlite3.connect(store) as db:
        assert db.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    with RunStore(store, readonly=True) as opened:
        runs = opened.runs()
        assert len(runs) == 6 and {run.status for run in runs} == {"finished"}
        assert all(opened.count_evaluations(run.run_id) == {"Slow-v0": 60} for run in runs)
    with RunStore(tmp_path / "alone.sqlite") as alone:
        execute(plan_runs(["ga", "random"], ["Slow-v0"], [0, 1, 2], 60), alone, InlineExecutor())
    assert records(store) == records(tmp_path / "alone.sqlite")


class _InterruptedAfterBegin:
    """A store connection on which Ctrl-C lands just after the next BEGIN has run."""

    def __init__(self, connection: sqlite3.Connection) -> None:
        self.connection = connection
        self.armed = True

    def execute(self, statement: str, *args):
        result = self.connection.execute(statement, *args)
        if self.armed and statement == "BEGIN IMMEDIATE":
            self.armed = False
            raise KeyboardInterrupt
        return result

    def __getattr__(self, name: str):
        return getattr(self.connection, name)


def test_a_ctrl_c_between_begin_and_the_write_leaves_the_store_writable(tmp_path: Path) -> None:
    specs = plan_runs(["random"], ["Match-v0"], [0], 6)
    with RunStore(tmp_path / "s.sqlite") as store:
        execute(specs, store, InlineExecutor())
        [run] = store.runs()
        store._db = _InterruptedAfterBegin(store._db)
        with pytest.raises(KeyboardInterrupt):
            store.release(run.run_id, "me")
        assert not store._db.in_transaction
        store.release(run.run_id, "me")
        store.heartbeat(run.run_id, "me", 1, 0)
