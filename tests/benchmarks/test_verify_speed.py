"""Seconds to verify 10 records per run of a 48-run `sine` store on 2 cores.

Run: pytest tests/benchmarks/test_verify_speed.py --benchmark-only -m ''

Setup (not timed): random search on the six robot tasks with seeds 0-7, budget 10 each, under
`sine`: 48 runs, 480 records, made once by the real harness on 2 worker processes. Timed: the
whole of `bench verify --sample 10 --workers 2` on it (rules, optimizer replays, 480
re-evaluations, worker start-up included). Figure: see docs/verify.md.

The replay benchmark: four AIEA runs (Walker-v0, `sine`, budget 40) replayed with no record
re-simulated, in this process and in 2 spawned ones. Figures: docs/verify.md.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from morphbench.executors import InlineExecutor, ProcessExecutor
from morphbench.harness import execute, plan_runs
from morphbench.states import VerificationStatus
from morphbench.store import RunStore
from morphbench.verify import verify_stores

SEEDS = range(8)
BUDGET = 10
SAMPLE = 10
WORKERS = 2


@pytest.fixture(scope="module")
def sine_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("verify-speed") / "sine48.sqlite"
    specs = plan_runs(["random"], ["all"], list(SEEDS), BUDGET, "sine")
    assert len(specs) == 48
    with RunStore(path) as store, ProcessExecutor(WORKERS) as executor:
        summaries = execute(specs, store, executor)
    assert all(summary.status == "finished" for summary in summaries)
    return path


def test_verify_10_records_per_run_of_a_48_run_sine_store(benchmark, sine_store: Path) -> None:
    def verify() -> list:
        with ProcessExecutor(WORKERS) as executor:
            return verify_stores([sine_store], executor, sample=SAMPLE)

    verifications = benchmark.pedantic(verify, rounds=1, iterations=1)
    assert len(verifications) == 48 and all(v.status == VerificationStatus.VERIFIED for v in verifications)
    records = sum(v.counts()[0] for v in verifications)
    evaluation_seconds = sum(check.seconds for v in verifications for check in v.checks)
    benchmark.extra_info["records"] = records
    benchmark.extra_info["ms_per_record"] = benchmark.stats.stats.mean / records * 1000
    benchmark.extra_info["evaluation_seconds"] = evaluation_seconds
    benchmark.extra_info["overhead_seconds"] = benchmark.stats.stats.mean - evaluation_seconds / WORKERS
    print(f"verified {records} records of 48 runs in {benchmark.stats.stats.mean:.1f} s on {WORKERS} workers; "
          f"the evaluations took {evaluation_seconds:.1f} s of worker time")


REPLAY_SEEDS = range(4)
REPLAY_BUDGET = 40


@pytest.fixture(scope="module")
def aiea_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """AIEA on Walker-v0 under `sine`, seeds 0-3, budget 40: an optimizer whose replay redoes
    surrogate rollouts, the optimizer's own work that dominates replaying the reference."""
    path = tmp_path_factory.mktemp("replay-speed") / "aiea4.sqlite"
    specs = plan_runs(["aiea"], ["Walker-v0"], list(REPLAY_SEEDS), REPLAY_BUDGET, "sine")
    with RunStore(path) as store, ProcessExecutor(WORKERS) as executor:
        summaries = execute(specs, store, executor)
    assert all(summary.status == "finished" for summary in summaries)
    return path


@pytest.mark.parametrize("replay_workers", [1, WORKERS])
def test_replaying_four_aiea_runs(benchmark, aiea_store: Path, replay_workers: int) -> None:
    """Timed: the optimizer replays of the four runs alone (no record re-simulated), in this
    process or in ``WORKERS`` spawned ones (process start-up included)."""
    def verify() -> list:
        return verify_stores([aiea_store], InlineExecutor(), sample=0, replay_workers=replay_workers)

    verifications = benchmark.pedantic(verify, rounds=1, iterations=1)
    assert len(verifications) == len(REPLAY_SEEDS)
    assert all(v.status == VerificationStatus.VERIFIED for v in verifications), [v.problems for v in verifications]
    print(f"replayed {len(verifications)} AIEA runs in {benchmark.stats.stats.mean:.1f} s "
          f"with replay_workers={replay_workers}")
