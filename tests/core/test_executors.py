"""Executors: the same records whatever the worker count or executor; dead workers are contained."""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from morphbench.executors import EvaluationJob, InlineExecutor, ProcessExecutor, RayExecutor, make_executor
from morphbench.harness import execute, plan_runs
from morphbench.store import RunStore


def records(store_path: Path) -> dict[str, list[tuple]]:
    with RunStore(store_path) as store:
        return {
            run.run_id: [(r.task, r.index, r.generation, r.design, r.fitness, r.valid, r.error, r.info) for r in store.evaluations(run.run_id)]
            for run in store.runs()
        }


def run_with(executor, store_path: Path, optimizers=("ga", "random"), tasks=("Match-v0", "Trap-v0"), budget=80) -> None:
    specs = plan_runs(list(optimizers), list(tasks), [0, 1], budget)
    with RunStore(store_path) as store, executor:
        summaries = execute(specs, store, executor)
    assert all(s.status == "finished" for s in summaries)


def test_one_and_two_workers_give_identical_records(tmp_path: Path, test_tasks) -> None:
    run_with(ProcessExecutor(1), tmp_path / "one.sqlite", tasks=("Match-v0", "Noisy-v0"))
    run_with(ProcessExecutor(2), tmp_path / "two.sqlite", tasks=("Match-v0", "Noisy-v0"))
    run_with(InlineExecutor(), tmp_path / "inline.sqlite", tasks=("Match-v0", "Noisy-v0"))
    assert records(tmp_path / "one.sqlite") == records(tmp_path / "two.sqlite") == records(tmp_path / "inline.sqlite")


def test_a_dead_worker_is_replaced_and_its_evaluation_retried_once_then_failed(tmp_path: Path, test_tasks) -> None:
    jobs = [
        EvaluationJob("Crashy-v0", "3" * 25, (5, 5), "none", (), 0),  # os._exit(3)
        EvaluationJob("Crashy-v0", "1" * 12 + "3" + "1" * 12, (5, 5), "none", (), 0),  # fine
        EvaluationJob("Crashy-v0", "4" * 25, (5, 5), "none", (), 0),  # SIGKILL
        EvaluationJob("Flaky-v0", "3" * 25, (5, 5), "none", (), 0),  # dies once, then succeeds
    ]
    with ProcessExecutor(2) as executor:
        outcomes = dict(executor.run(jobs))
        assert "exited with code 3" in outcomes[0].error and "tried 2 times" in outcomes[0].error
        assert outcomes[1].error is None and outcomes[1].fitness == 25.0 + 2
        assert "signal SIGKILL" in outcomes[2].error
        assert outcomes[3].error is None and outcomes[3].fitness == 1.0
        again = dict(executor.run(jobs[1:2]))  # the pool still works after its workers died
        assert again[0].fitness == outcomes[1].fitness


def test_worker_deaths_fail_only_their_evaluations_and_the_run_goes_on(tmp_path: Path, test_tasks, faulty_optimizers) -> None:
    specs = plan_runs(["scripted"], ["Crashy-v0"], [0], 4)
    with RunStore(tmp_path / "s.sqlite") as store, ProcessExecutor(2) as executor:
        [summary] = execute(specs, store, executor)
        evaluations = {e.design[0]: e for e in store.evaluations(summary.run_id)}
    assert summary.status == "finished" and summary.failed == 2
    assert "exited with code 3" in evaluations["3"].error and "signal SIGKILL" in evaluations["4"].error
    assert evaluations["3"].fitness == evaluations["4"].fitness == -1.0
    assert evaluations["1"].error is None and evaluations["1"].fitness == 24 + 3
    assert evaluations["2"].error is None and evaluations["2"].fitness == 48 + 4


def test_unknown_executors_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown executor 'dask'"):
        make_executor("dask")


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[str]:
    """A real local Ray cluster started with `ray start --head` on loopback; yields its address."""
    ray_command = shutil.which("ray")
    if ray_command is None:
        pytest.skip("ray is not installed")
    port = _free_port()
    env = dict(os.environ)
    subprocess.run(
        [ray_command, "start", "--head", "--node-ip-address=127.0.0.1", f"--port={port}", "--num-cpus=2",
         "--include-dashboard=false", "--disable-usage-stats"],
        check=True, capture_output=True, env=env, timeout=120,
    )
    try:
        yield f"127.0.0.1:{port}"
    finally:
        subprocess.run([ray_command, "stop", "--force"], capture_output=True, env=env, timeout=120)


@pytest.mark.ray
def test_a_real_local_ray_cluster_gives_the_same_records(tmp_path: Path, ray_cluster: str) -> None:
    run_with(ProcessExecutor(2), tmp_path / "local.sqlite", budget=60)
    executor = RayExecutor(ray_cluster)
    assert {node["NodeManagerAddress"] for node in executor._ray.nodes()} == {"127.0.0.1"}
    run_with(executor, tmp_path / "ray.sqlite", budget=60)
    assert records(tmp_path / "local.sqlite") == records(tmp_path / "ray.sqlite")


@pytest.mark.ray
def test_concurrent_runs_on_a_real_ray_cluster_give_the_records_of_runs_run_one_at_a_time(tmp_path: Path, ray_cluster: str) -> None:
    specs = plan_runs(["ga", "random"], ["Match-v0", "Trap-v0"], [0, 1], 40)
    with RunStore(tmp_path / "alone.sqlite") as store:
        execute(specs, store, InlineExecutor(), concurrent_runs=1)
    with RunStore(tmp_path / "ray.sqlite") as store, RayExecutor(ray_cluster) as executor:
        summaries = execute(specs, store, executor, concurrent_runs=4)
    assert [s.status for s in summaries] == ["finished"] * 8 and summaries.utilisation.workers == 2
    assert records(tmp_path / "alone.sqlite") == records(tmp_path / "ray.sqlite")


@pytest.mark.ray
def test_optimizer_processes_beside_a_real_ray_cluster_give_the_records_of_optimizers_here(
    tmp_path: Path, ray_cluster: str
) -> None:
    specs = plan_runs(["ga", "bo", "random"], ["Match-v0"], [0, 1], 30, optimizer_params={"bo.anchors": 500})
    with RunStore(tmp_path / "here.sqlite") as store:
        execute(specs, store, InlineExecutor())
    with RunStore(tmp_path / "ray.sqlite") as store, RayExecutor(ray_cluster) as executor:
        summaries = execute(specs, store, executor, optimizer_processes=2)
    assert [s.status for s in summaries] == ["finished"] * 6
    assert records(tmp_path / "here.sqlite") == records(tmp_path / "ray.sqlite")


@pytest.mark.ray
def test_bench_run_with_executor_ray_starts_a_local_cluster(tmp_path: Path) -> None:
    import sys

    done = subprocess.run(
        [sys.executable, "-m", "morphbench", "run", "--task", "Match-v0", "--optimizer", "ga", "--budget", "40",
         "--executor", "ray", "--workers", "2", "--store", str(tmp_path / "ray.sqlite")],
        capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr
    run_with(InlineExecutor(), tmp_path / "inline.sqlite", optimizers=("ga",), tasks=("Match-v0",), budget=40)
    inline = records(tmp_path / "inline.sqlite")
    ray_records = records(tmp_path / "ray.sqlite")
    assert ray_records == {run_id: inline[run_id] for run_id in ray_records}


def _match_job(digits: str) -> EvaluationJob:
    return EvaluationJob("Match-v0", digits, (5, 5), "none", (), 0)


def test_a_worker_that_died_while_idle_is_replaced_when_the_send_to_it_fails() -> None:
    jobs = [_match_job("3" * 25), _match_job("4" * 25)]
    with ProcessExecutor(1) as executor:
        assert [outcome.error for _, outcome in executor.run(jobs[:1])] == [None]
        [idle] = executor._pool
        idle.process.kill()
        idle.process.wait()
        outcomes = dict(executor.run(jobs))
    assert sorted(outcomes) == [0, 1] and all(o.error is None and o.fitness is not None for o in outcomes.values())
