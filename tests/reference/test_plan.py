"""The reference's plan: every built-in optimizer and the single-task ablation, what `bench reference run`
runs, and what `bench reference pack` measures a table against (partial until every cell is there)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from morphbench.harness import plan_runs
from morphbench.reference import (
    MANIFEST_FILE,
    REFERENCE_BUDGET,
    REFERENCE_PLAN,
    PlannedMethod,
    ReferencePlan,
    plan_specs,
)
from morphbench.registry import OPTIMIZERS
from morphbench.store import RunStore
from morphbench.study import SAMPLE_OPTIMIZER
from tests.leaderboard.conftest import write_run
from tests.reference.test_pack_and_shape import BUDGET, TASKS, write_table
from tests.verify._stores import bench

def test_the_plan_holds_every_built_in_optimizer_as_the_harness_runs_it_and_the_ablation() -> None:
    built_in = {entry.name for entry in OPTIMIZERS.entries()
                if entry.distribution == "morphbench" and entry.name != SAMPLE_OPTIMIZER}
    shared = [method for method in REFERENCE_PLAN.methods if method.shared]
    assert {method.optimizer for method in REFERENCE_PLAN.methods} == built_in
    for name in built_in:
        assert PlannedMethod(name, OPTIMIZERS.get(name).multitask) in REFERENCE_PLAN.methods, name
    assert [m.optimizer for m in REFERENCE_PLAN.methods if not m.shared and OPTIMIZERS.get(m.optimizer).multitask] \
        == ["morphvae-h"]
    assert len(shared) == 3 and len(REFERENCE_PLAN.tasks) == 6 and REFERENCE_PLAN.seeds == (0, 1, 2, 3, 4)


def test_bench_reference_run_plans_the_runs_bench_run_plans_for_the_table() -> None:
    every_task = plan_runs([m.optimizer for m in REFERENCE_PLAN.methods if m.shared or
                            not OPTIMIZERS.get(m.optimizer).multitask], ["all"], seeds=REFERENCE_PLAN.seeds,
                           protocol="sine")
    ablation = [spec for task in REFERENCE_PLAN.tasks
                for spec in plan_runs(["morphvae-h"], [task], seeds=REFERENCE_PLAN.seeds, protocol="sine")]
    planned = plan_specs(REFERENCE_PLAN, "sine", {})
    assert sorted(s.run_id for s in planned) == sorted(s.run_id for s in every_task + ablation)
    assert len(planned) == 5 * (3 + 7 * 6 + 6)
    assert [s.seed for s in planned] == sorted(s.seed for s in planned)  # seed by seed


def test_bench_reference_run_runs_the_plan_through_the_harness_and_resumes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import morphbench.reference_cli as cli

    monkeypatch.setattr(cli, "REFERENCE_PLAN", ReferencePlan((PlannedMethod("random"),), ("Match-v0",), (0, 1)))
    store = tmp_path / "reference.sqlite"
    assert bench("reference", "run", "--store", store, "--executor", "inline") == 0
    with RunStore(store, readonly=True) as runs:
        assert [(r.spec.seed, r.status) for r in runs.runs()] == [(0, "finished"), (1, "finished")]
        assert all(runs.count_evaluations(r.run_id) == {"Match-v0": REFERENCE_BUDGET} for r in runs.runs())
    capsys.readouterr()
    assert bench("reference", "run", "--store", store, "--executor", "inline") == 0
    assert capsys.readouterr().err.count("already finished, skipped") == 2


def test_bench_reference_run_refuses_an_unknown_protocol_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert bench("reference", "run", "--store", tmp_path / "r.sqlite", "--protocol", "sine:period=-1") == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("bench reference run: ") and "period" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "r.sqlite").exists()


def test_a_table_short_of_the_plan_is_partial_and_names_the_methods_and_seeds_it_lacks(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "table.sqlite"
    write_table(store)  # random search and the GA on two tasks, seeds 0 and 1: complete as it stands
    assert bench("reference", "pack", store, "--out", tmp_path / "out") == 2
    assert "is partial" in capsys.readouterr().err
    assert bench("reference", "pack", store, "--out", tmp_path / "out", "--partial") == 0
    out = capsys.readouterr().out
    cells = len(REFERENCE_PLAN.methods) * 6 * 5
    assert f"11 methods x 6 tasks x 5 seeds x {BUDGET} evaluations = {cells * BUDGET} rows expected, " \
           f"{2 * 2 * 2 * BUDGET} recorded (PARTIAL: {cells - 2 * 2 * 2} cell(s) without a complete run" in out
    shape = json.loads((tmp_path / "out" / MANIFEST_FILE).read_text())["keys"][0]
    assert "morphvae-h (6 tasks) on Carrier-v0 seed 0" in shape["missing"]
    assert "morphvae-h (1 task) on Walker-v0 seed 4" in shape["missing"]
    assert "ga on Walker-v0 seed 0" not in shape["missing"] and sorted(TASKS)[0] in shape["tasks"]


def test_runs_outside_the_plan_are_not_shipped(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "table.sqlite"
    write_table(store)
    seven = write_run(store, "ga", {"Walker-v0": [0.1] * BUDGET}, seed=7)
    write_run(store, "random", {"Walker-v0": [0.2] * BUDGET}, optimizer_params={"batch": 5})
    assert bench("reference", "pack", store, "--out", tmp_path / "out", "--partial") == 2
    err = capsys.readouterr().err
    assert f"run {seven.run_id} (ga on Walker-v0 seed 7, sine) is outside the reference's plan" in err
    assert "random has runs of two parameter settings" in err
    assert "--plan present" in err
    assert not (tmp_path / "out" / MANIFEST_FILE).exists()
