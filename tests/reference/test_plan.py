"""The reference's plan: every built-in optimizer and the single-task ablation, what scripts/reference.sh
runs, and what `bench reference pack` measures a table against (partial until every cell is there)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from morphbench.reference import MANIFEST_FILE, REFERENCE_PLAN, PlannedMethod
from morphbench.registry import OPTIMIZERS
from morphbench.study import SAMPLE_OPTIMIZER
from tests.leaderboard.conftest import write_run
from tests.reference.test_pack_and_shape import BUDGET, TASKS, write_table
from tests.verify._stores import bench

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "reference.sh"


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


def test_scripts_reference_sh_runs_the_plan() -> None:
    script = SCRIPT.read_text()
    [full] = [line for line in script.splitlines() if line.startswith("bench run") and "COMMON" in line]
    listed = full.split("--optimizer ")[1].split(" --task")[0].split()
    assert set(listed) == {method.optimizer for method in REFERENCE_PLAN.methods if method.shared or
                           not OPTIMIZERS.get(method.optimizer).multitask}
    [ablation] = re.findall(r"bench run --optimizer (\S+) --task \"\$task\"", script)
    assert ablation == "morphvae-h"
    assert re.search(r"TASKS=\((.*?)\)", script).group(1).split() == list(REFERENCE_PLAN.tasks)
    assert re.search(r"SEEDS=\((.*?)\)", script).group(1).split() == [str(s) for s in REFERENCE_PLAN.seeds]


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
