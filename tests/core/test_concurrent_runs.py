"""Several runs at once on one executor: each run's records are those it gets alone."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from morphbench.executors import EvaluationJob, InlineExecutor, ProcessExecutor, run_job
from morphbench.harness import SilentReporter, execute, plan_runs, provenance
from morphbench.store import RunStore

SPECS = dict(optimizers=["ga", "random"], tasks=["Match-v0", "Trap-v0"], seeds=[0, 1], budget=40)
"""8 runs; generations of 25, so each run's last generation is a tail of 15."""


def table(store_path: Path) -> dict[str, list[tuple]]:
    """Every run's status, counters and evaluations table, row for row (wall and CPU times left out)."""
    with RunStore(store_path, readonly=True) as store:
        return {
            run.run_id: [(run.status, run.reason, run.generations, run.rejected, run.owner)] + [
                (r.task, r.index, r.generation, r.design, r.fitness, r.valid, r.error, r.info)
                for r in store.evaluations(run.run_id)
            ]
            for run in store.runs()
        }


class Events(SilentReporter):
    """Remembers the order in which runs start, progress and end."""

    def __init__(self) -> None:
        self.events: list[tuple[str, str]] = []

    def run_started(self, spec, run_id, total, done) -> None:
        self.events.append(("start", run_id))

    def progress(self, run_id, done, best) -> None:
        self.events.append(("progress", run_id))

    def run_ended(self, summary) -> None:
        self.events.append(("end", summary.run_id))

    def most_open(self) -> int:
        """The most runs that were started and not yet ended at one time."""
        open_runs, most = set(), 0
        for kind, run_id in self.events:
            if kind == "start":
                open_runs.add(run_id)
            elif kind == "end":
                open_runs.discard(run_id)
            most = max(most, len(open_runs))
        return most


def one_at_a_time(store_path: Path, **specs) -> None:
    with RunStore(store_path) as store:
        execute(plan_runs(**{**SPECS, **specs}), store, InlineExecutor(), concurrent_runs=1)


@pytest.fixture(scope="module")
def alone(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[tuple]]:
    """The records of SPECS run one after another, the old way."""
    path = tmp_path_factory.mktemp("alone") / "alone.sqlite"
    one_at_a_time(path)
    return table(path)


@pytest.fixture(scope="module")
def pool() -> Iterator[ProcessExecutor]:
    """Two worker processes shared by this module's tests (their tasks are built-in ones)."""
    with ProcessExecutor(2) as executor:
        yield executor


@pytest.mark.parametrize("kind, concurrent_runs", [("process", None), ("process", 2), ("inline", 4)])
def test_runs_run_together_give_the_records_each_gets_alone(tmp_path: Path, alone, pool, kind: str, concurrent_runs) -> None:
    events = Events()
    executor = pool if kind == "process" else InlineExecutor()
    with RunStore(tmp_path / "together.sqlite") as store:
        summaries = execute(plan_runs(**SPECS), store, executor, events, concurrent_runs=concurrent_runs)
    assert [s.status for s in summaries] == ["finished"] * 8
    assert [s.spec for s in summaries] == plan_runs(**SPECS)  # summaries in spec order
    if concurrent_runs is not None:  # by default how many open depends on when outcomes arrive
        assert events.most_open() == concurrent_runs  # generations of several runs were in flight at once
    assert table(tmp_path / "together.sqlite") == alone


def test_open_runs_are_bounded_by_the_workers_or_the_given_number(tmp_path: Path, pool) -> None:
    for concurrent_runs, most in ((None, 2), (3, 3)):  # None: at most one run per worker
        events = Events()
        with RunStore(tmp_path / f"{concurrent_runs}.sqlite") as store:
            execute(plan_runs(**{**SPECS, "seeds": [0]}), store, pool, events, concurrent_runs=concurrent_runs)
        assert 1 <= events.most_open() <= most
        if concurrent_runs is not None:
            assert events.most_open() == most


class InterruptAt(Events):
    """Presses Ctrl-C when ``at`` evaluations of all runs together are recorded."""

    def __init__(self, at: int) -> None:
        super().__init__()
        self.at = at

    def progress(self, run_id, done, best) -> None:
        super().progress(run_id, done, best)
        if sum(kind == "progress" for kind, _ in self.events) == self.at:
            raise KeyboardInterrupt


def test_an_interruption_leaves_every_open_run_resumable_to_the_same_records(tmp_path: Path, alone, pool) -> None:
    specs = plan_runs(**SPECS)
    path = tmp_path / "interrupted.sqlite"
    executor = pool
    with RunStore(path) as store:
        interrupter = InterruptAt(90)
        with pytest.raises(KeyboardInterrupt):
            execute(specs, store, executor, interrupter, concurrent_runs=2)
        assert interrupter.most_open() == 2
        runs = store.runs()
        assert all(run.owner is None for run in runs)  # every lease released: a rerun takes them at once
        partial = [run for run in runs if run.status == "running" and 0 < len(store.evaluations(run.run_id)) < 40]
        assert len(partial) >= 1
        summaries = execute(specs, store, executor)
    assert [s.status for s in summaries] == ["finished"] * 8 and any(s.resumed and not s.already_ended for s in summaries)
    assert table(path) == alone


def test_a_run_leased_by_another_live_process_is_skipped_while_the_others_run(tmp_path: Path, pool) -> None:
    specs = plan_runs(**SPECS)
    executor = pool
    with RunStore(tmp_path / "s.sqlite") as store:
        store.ensure_run(specs[3], provenance(specs[3].optimizer, specs[3].tasks))
        assert store.claim(specs[3].run_id, "elsewhere:1:abcd")
        summaries = execute(specs, store, executor)
        assert store.evaluations(specs[3].run_id) == []
    assert summaries[3].status == "skipped" and "being run by another process (elsewhere:1:abcd)" in summaries[3].reason
    assert [s.status for i, s in enumerate(summaries) if i != 3] == ["finished"] * 7


def test_failing_runs_do_not_stop_the_runs_beside_them(tmp_path: Path, pool, faulty_optimizers) -> None:
    mixed = dict(optimizers=["raises-in-ask", "ga", "raises-in-tell", "random"], seeds=[0])
    one_at_a_time(tmp_path / "alone.sqlite", **mixed)
    with RunStore(tmp_path / "together.sqlite") as store:
        summaries = execute(plan_runs(**{**SPECS, **mixed}), store, pool, concurrent_runs=6)
    statuses = {(s.spec.optimizer, s.status) for s in summaries}
    assert statuses == {("raises-in-ask", "failed"), ("raises-in-tell", "failed"), ("ga", "finished"), ("random", "finished")}
    assert table(tmp_path / "together.sqlite") == table(tmp_path / "alone.sqlite")


def test_the_utilisation_is_the_evaluations_cpu_time_over_workers_and_wall_time(tmp_path: Path, pool) -> None:
    with RunStore(tmp_path / "s.sqlite") as store:
        summaries = execute(plan_runs(["random"], ["Match-v0"], [0, 1], 40), store, pool)
        recorded = sum(r.cpu_seconds for s in summaries for r in store.evaluations(s.run_id))
    utilisation = summaries.utilisation
    assert utilisation.workers == 2 and utilisation.cpu_seconds == pytest.approx(recorded)
    assert utilisation.cpu_seconds == pytest.approx(sum(s.cpu_seconds for s in summaries))
    assert utilisation.share == pytest.approx(recorded / (2 * utilisation.wall_seconds))
    with RunStore(tmp_path / "s.sqlite") as store:
        again = execute(plan_runs(["random"], ["Match-v0"], [0, 1], 40), store, pool)
    assert again.utilisation.cpu_seconds == 0.0 and again.utilisation.share == 0.0  # nothing left to evaluate


def test_bench_run_ends_with_one_utilisation_line(tmp_path: Path, bench) -> None:
    done = bench("run", "--task", "Match-v0", "Trap-v0", "--optimizer", "random", "--budget", "30", "--executor", "inline",
                 "--store", "s.sqlite", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    [line] = [line for line in done.stderr.splitlines() if line.startswith("utilisation ")]
    assert line.endswith(" s") and " s of evaluation CPU time on 1 worker(s) in " in line
    assert done.stderr.strip().splitlines()[-1] == line


def test_one_concurrent_run_at_a_time_is_refused_below_one(tmp_path: Path, bench) -> None:
    done = bench("run", "--task", "Match-v0", "--optimizer", "random", "--concurrent-runs", "0", "--store", "s.sqlite", cwd=tmp_path)
    assert done.returncode == 2 and "--concurrent-runs must be at least 1, got 0" in done.stderr
    with pytest.raises(ValueError, match="concurrent runs must be at least 1"):
        execute([], RunStore(tmp_path / "t.sqlite"), InlineExecutor(), concurrent_runs=0)


def test_an_executor_streams_jobs_of_several_batches_and_cancels_queued_ones(pool: ProcessExecutor) -> None:
    jobs = [EvaluationJob("Match-v0", digits * 25, (5, 5), "none", (), 0) for digits in "12340"]
    first = [pool.submit(job) for job in jobs[:2]]
    second = [pool.submit(job) for job in jobs[2:]]  # two workers: these wait in the queue
    pool.cancel(second[1:])
    finished = {}
    while len(finished) < 3:
        finished.update(pool.collect())
    assert pool.collect(timeout=0.1) == []
    assert sorted(finished) == sorted(first + second[:1])
    assert [finished[ticket].fitness for ticket in first + second[:1]] == [run_job(job).fitness for job in jobs[:3]]


def test_process_workers_take_queued_jobs_while_the_caller_is_busy_elsewhere(pool: ProcessExecutor) -> None:
    tickets = [pool.submit(EvaluationJob("Match-v0", digits * 25, (5, 5), "none", (), 0)) for digits in "123412"]
    time.sleep(3)  # the caller in a slow tell: the dispatcher thread keeps handing out jobs meanwhile
    assert sorted(ticket for ticket, _ in pool.collect(timeout=0)) == tickets


SLOW_RUNS = ["run", "--task", "Slow-v0", "--optimizer", "random", "ga", "--budget", "150", "--workers", "2", "--store", "s.sqlite"]


@pytest.mark.slow
def test_sigterm_stops_like_ctrl_c_with_every_lease_released_and_a_rerun_resumes(tmp_path: Path, test_tasks) -> None:
    command = [sys.executable, "-m", "morphbench", *SLOW_RUNS]
    process = subprocess.Popen(command, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert process.stderr is not None
    lines = []
    for line in process.stderr:  # both runs are open once the second has started
        lines.append(line)
        if "ga on Slow-v0 seed 0: started" in line:
            break
    process.send_signal(signal.SIGTERM)
    _, rest = process.communicate(timeout=60)
    stderr = "".join(lines) + rest
    assert process.returncode == 143, stderr
    assert "Traceback" not in stderr
    last = stderr.strip().splitlines()[-1]
    assert "bench run: terminated (SIGTERM);" in last and last.endswith("resume with: bench " + " ".join(SLOW_RUNS))
    with RunStore(tmp_path / "s.sqlite", readonly=True) as store:
        runs = store.runs()
    assert len(runs) == 2 and all(run.owner is None and run.status == "running" for run in runs)
    again = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    with RunStore(tmp_path / "s.sqlite", readonly=True) as store:
        assert {run.status for run in store.runs()} == {"finished"}
