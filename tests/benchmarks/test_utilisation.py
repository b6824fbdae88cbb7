"""Worker utilisation of one `bench run` with many runs: one run at a time against concurrent runs.

Run: pytest tests/benchmarks/test_utilisation.py --benchmark-only -m '' -s

Utilisation is the evaluations' CPU time over workers x wall time of the command
(:class:`morphbench.harness.Utilisation`). Each test runs the same command twice on one warm
executor (worker start-up not counted): first the old way, one run at a time
(``concurrent_runs=1``), then as `bench run` does by default (a run opens whenever a worker
would idle), timed by pytest-benchmark. Both must leave identical evaluations tables.
``extra_info`` holds both utilisations and wall times, and the occupancy (the evaluations' wall
time over workers x wall time), which still shows idle workers where the cores, not the workers,
are the limit.

* ``test_33_sine_runs_on_2_workers``: ga on Walker-v0, Climber-v0 and Carrier-v0, seeds 0-10,
  budget 30 under ``sine``: 33 runs, generations of 25 then 5.
* ``test_48_synthetic_runs_on_a_local_ray_cluster_of_8``: ga and random on ``Burn-v0`` (a
  test-only task below whose evaluation burns 2 to 50 ms of CPU, by the design's non-empty
  cells), seeds 0-23, budget 30, on a local Ray cluster of 8 worker processes (127.0.0.1). On
  a machine with fewer than 8 cores the CPU utilisation is capped at cores / 8.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import pytest

from morphbench.executors import EvaluationJob, Executor, ProcessExecutor, RayExecutor
from morphbench.harness import Execution, execute, plan_runs
from morphbench.store import RunStore

BURN_TASK = '''
import time

import numpy as np
from morphbench.tasks.spec import DirectTask


class Burn(DirectTask):
    """Burns 2 ms of CPU per non-empty cell; its fitness is the share of actuator cells."""

    def fitness(self, design, seed):
        cells = int(np.count_nonzero(design))
        until = time.process_time() + 0.002 * cells
        while time.process_time() < until:
            pass
        return float(np.isin(design, (3, 4)).mean()), {"cells": cells}


BURN = Burn("Burn-v0", "burns CPU by the design's size", -1.0)
'''


def table(path: Path) -> dict[str, list[tuple]]:
    with RunStore(path, readonly=True) as store:
        return {
            run.run_id: [(r.task, r.index, r.generation, r.design, r.fitness, r.valid, r.error) for r in store.evaluations(run.run_id)]
            for run in store.runs()
        }


def occupancy(path: Path, execution: Execution) -> float:
    """The evaluations' wall time over workers x wall time of the call."""
    with RunStore(path, readonly=True) as store:
        busy = sum(r.seconds for s in execution for r in store.evaluations(s.run_id))
    return busy / (execution.utilisation.workers * execution.utilisation.wall_seconds)


def compare(benchmark, tmp_path: Path, specs: list, executor: Executor) -> None:
    """Run ``specs`` one at a time, then concurrently (timed); record both figures in extra_info."""
    executions = {}
    for mode, concurrent_runs in (("sequential", 1), ("concurrent", None)):
        path = tmp_path / f"{mode}.sqlite"

        def run(path: Path = path, concurrent_runs: int | None = concurrent_runs) -> Execution:
            with RunStore(path) as store:
                return execute(specs, store, executor, concurrent_runs=concurrent_runs)

        start = time.perf_counter()
        execution = benchmark.pedantic(run, rounds=1, iterations=1) if mode == "concurrent" else run()
        assert [s.status for s in execution] == ["finished"] * len(specs)
        executions[mode] = execution
        figures = {
            "utilisation": round(execution.utilisation.share, 4),
            "occupancy": round(occupancy(path, execution), 4),
            "wall_seconds": round(time.perf_counter() - start, 2),
            "cpu_seconds": round(execution.utilisation.cpu_seconds, 2),
        }
        for name, value in figures.items():
            benchmark.extra_info[f"{mode}_{name}"] = value
        print(f"\n{mode}: {len(specs)} runs on {executor.workers} workers: " + ", ".join(f"{k} {v}" for k, v in figures.items()))
    assert table(tmp_path / "sequential.sqlite") == table(tmp_path / "concurrent.sqlite")


def warm(executor: Executor, job: EvaluationJob) -> None:
    """Start every worker before anything is timed."""
    assert all(outcome.error is None for _, outcome in executor.run([job] * (2 * executor.workers)))


def test_33_sine_runs_on_2_workers(benchmark, tmp_path: Path) -> None:
    specs = plan_runs(["ga"], ["Walker-v0", "Climber-v0", "Carrier-v0"], list(range(11)), 30, "sine")
    assert len(specs) == 33
    with ProcessExecutor(2) as executor:
        warm(executor, EvaluationJob("Match-v0", "3" * 25, (5, 5), "none", (), 0))
        compare(benchmark, tmp_path, specs, executor)


@pytest.mark.ray
def test_48_synthetic_runs_on_a_local_ray_cluster_of_8(benchmark, tmp_path: Path, install_plugin: Callable[..., Path]) -> None:
    install_plugin("burn-task", {"morphbench.tasks": {"Burn-v0": "burn_task:BURN"}}, {"burn_task": BURN_TASK})
    specs = plan_runs(["ga", "random"], ["Burn-v0"], list(range(24)), 30)
    assert len(specs) == 48
    with RayExecutor(workers=8) as executor:
        assert executor.workers == 8
        warm(executor, EvaluationJob("Burn-v0", "3" * 25, (5, 5), "none", (), 0))
        compare(benchmark, tmp_path, specs, executor)
