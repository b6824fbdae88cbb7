"""Draining (``execute(drain_after=S)``, ``bench run --drain-after DURATION``): no run opens
after S seconds, the open ones go on to their end, and a rerun carries on as if nothing had
stopped."""

from __future__ import annotations

from pathlib import Path

import pytest

from morphbench.executors import InlineExecutor
from morphbench.harness import execute, plan_runs
from morphbench.store import RunStore

from tests.core._cli import one_line
from tests.core.test_concurrent_runs import table

def test_runs_open_at_the_drain_time_end_and_the_rest_wait_for_a_rerun(
    paced_random: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("MORPHBENCH_TEST_ASK_SECONDS", "0.05")
    specs = plan_runs(["paced-random"], ["Match-v0"], list(range(4)), 16, optimizer_params={"batch": 4})
    with RunStore(tmp_path / "whole.sqlite") as store:
        execute(specs, store, InlineExecutor(), concurrent_runs=1)
    path = tmp_path / "drained.sqlite"
    with RunStore(path) as store:
        drained = execute(specs, store, InlineExecutor(), concurrent_runs=1, drain_after=0.1)
    assert [s.status for s in drained] == ["finished", "skipped", "skipped", "skipped"]
    assert drained[1].reason == "not opened: no run opens after 0.1 s of the command (--drain-after); rerun it to go on"
    with RunStore(path, readonly=True) as store:
        assert [run.run_id for run in store.runs()] == [drained[0].run_id]
        assert store.runs()[0].status == "finished"
    with RunStore(path) as store:
        rerun = execute(specs, store, InlineExecutor(), drain_after=3600)
    assert [s.status for s in rerun] == ["finished"] * 4 and rerun[0].already_ended
    assert table(path) == table(tmp_path / "whole.sqlite")


def test_a_drain_of_zero_opens_nothing_and_summarises_the_ended_runs_as_they_ended(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with RunStore(path) as store:
        execute(plan_runs(["random"], ["Match-v0"], [0], 10), store, InlineExecutor())
        summaries = execute(plan_runs(["random"], ["Match-v0"], [0, 1], 10), store, InlineExecutor(), drain_after=0)
    assert [(s.status, s.already_ended) for s in summaries] == [("finished", True), ("skipped", False)]
    with RunStore(path, readonly=True) as store:
        assert store.run(summaries[1].run_id) is None


def test_bench_run_drains_after_a_duration_and_refuses_a_malformed_one(tmp_path: Path, bench) -> None:
    done = bench("run", "--task", "Match-v0", "--optimizer", "random", "--seed", "0", "1", "--budget", "5",
                 "--executor", "inline", "--store", "s.sqlite", "--drain-after", "0s", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    for seed in (0, 1):
        assert f"random on Match-v0 seed {seed}: skipped: not opened: no run opens after 0 s of the command " \
               "(--drain-after); rerun it to go on" in done.stderr
    done = bench("run", "--task", "Match-v0", "--optimizer", "random", "--store", "s.sqlite", "--drain-after", "soon",
                 cwd=tmp_path)
    assert done.returncode == 2
    assert "--drain-after must be a duration such as 5400, 90m or 1h30m, got 'soon'" in one_line(done.stderr)
