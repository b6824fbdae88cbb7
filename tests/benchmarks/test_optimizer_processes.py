"""A command bound by its optimizers' own work: the optimizers in the command's process against
optimizer processes.

Run: pytest tests/benchmarks/test_optimizer_processes.py --benchmark-only -m '' -s

Four BO runs on the synthetic Match-v0 (evaluations take microseconds, so the command's time
is BO's: its Gaussian-process fits with five restarts and its Thompson sampling of 25 000
anchors per generation), seeds 0-3, budget 120 in generations of 10, on 2 worker processes. The
same command runs first with the optimizers in its own process (``optimizer_processes=0``, the
default), then in 2 optimizer processes (timed by pytest-benchmark); both must leave identical
evaluations tables. ``extra_info`` holds both wall times. With the optimizers in one process
their work takes turns on one core whatever the machine; in N processes it spreads over N
cores, which is what a command on a cluster (many workers, one optimizer process) lacks.
"""

from __future__ import annotations

import time
from pathlib import Path

from morphbench.executors import EvaluationJob, ProcessExecutor
from morphbench.harness import execute, plan_runs
from morphbench.store import RunStore

from tests.benchmarks.test_utilisation import table, warm


def test_four_bo_runs_with_their_optimizers_here_and_in_two_processes(benchmark, tmp_path: Path) -> None:
    specs = plan_runs(["bo"], ["Match-v0"], [0, 1, 2, 3], 120, optimizer_params={"population": 10})
    with ProcessExecutor(2) as executor:
        warm(executor, EvaluationJob("Match-v0", "3" * 25, (5, 5), "none", (), 0))
        for processes in (0, 2):
            path = tmp_path / f"processes-{processes}.sqlite"

            def run(path: Path = path, processes: int = processes) -> None:
                with RunStore(path) as store:
                    execution = execute(specs, store, executor, optimizer_processes=processes)
                assert [s.status for s in execution] == ["finished"] * len(specs)

            start = time.perf_counter()
            benchmark.pedantic(run, rounds=1, iterations=1) if processes else run()
            wall = round(time.perf_counter() - start, 2)
            benchmark.extra_info[f"wall_seconds_{processes}_optimizer_processes"] = wall
            print(f"\n{len(specs)} BO runs, {processes} optimizer process(es): {wall} s")
    assert table(tmp_path / "processes-0.sqlite") == table(tmp_path / "processes-2.sqlite")
