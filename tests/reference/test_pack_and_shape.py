"""`bench reference pack` and `bench reference shape`: what may be shipped, the shipped form, its row counts."""

from __future__ import annotations

import json
import lzma
import shutil
import sqlite3
from collections.abc import Callable
from pathlib import Path

import pytest

from morphbench.reference import MANIFEST_FILE, STORE_FILE, cache_folder, reference_store
from morphbench.store import RunStore
from tests.leaderboard.conftest import set_run_versions, write_run
from tests.verify._stores import bench

TASKS = ("Walker-v0", "Climber-v0")
BUDGET = 4


def write_table(path: Path, optimizers=("random", "ga"), seeds=(0, 1), budget: int = BUDGET) -> None:
    """A complete synthetic table: every optimizer on every task and seed, ``budget`` evaluations each."""
    for optimizer in optimizers:
        for seed in seeds:
            for task in TASKS:
                write_run(path, optimizer, {task: [0.1 * i + seed for i in range(budget)]}, seed=seed)


def refusal(capsys: pytest.CaptureFixture[str], *argv: object) -> str:
    """The error output of a `bench` call that must exit 2."""
    assert bench(*argv) == 2
    return capsys.readouterr().err


def test_a_packed_store_is_the_same_store_compressed_with_its_shape_in_the_manifest(
        tmp_path: Path, pack: Callable[[Path], Path]) -> None:
    store = tmp_path / "table.sqlite"
    write_table(store)
    folder = pack(store)
    manifest = json.loads((folder / MANIFEST_FILE).read_text())
    (shape,) = manifest["keys"]
    assert (shape["methods"], shape["tasks"], shape["seeds"]) == (["random", "ga"], sorted(TASKS), [0, 1])
    assert shape["rows"] == shape["expected"] == 2 * 2 * 2 * BUDGET and shape["missing"] == []
    unpacked, read = reference_store()
    assert read.sha256 == manifest["sha256"] and unpacked.stat().st_size == manifest["store_bytes"]
    with RunStore(store, readonly=True) as original, RunStore(unpacked, readonly=True) as shipped:
        assert [r.run_id for r in shipped.runs()] == [r.run_id for r in original.runs()]
        for run in original.runs():
            assert shipped.evaluations(run.run_id) == original.evaluations(run.run_id)
    assert sqlite3.connect(unpacked).execute("PRAGMA journal_mode").fetchone() == ("delete",)
    assert lzma.open(folder / STORE_FILE).read(16).startswith(b"SQLite format 3")


def test_the_shape_command_reports_the_table_and_checks_its_row_counts(
        tmp_path: Path, pack: Callable[[Path], Path], capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "table.sqlite"
    write_table(store)
    pack(store)
    assert bench("reference", "shape", "--evaluations", BUDGET) == 0
    assert f"2 methods x 2 tasks x 2 seeds x {BUDGET} evaluations = 32 rows expected, 32 recorded (complete)" \
        in capsys.readouterr().out
    assert bench("reference", "shape") == 1
    assert f"{BUDGET} evaluations per run, expected 1000" in capsys.readouterr().err


def test_packing_refuses_a_run_that_has_not_finished(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "table.sqlite"
    write_table(store)
    spec = write_run(store, "bo", {"Walker-v0": [0.5]}, budget=BUDGET, status="running")
    err = refusal(capsys, "reference", "pack", store, "--out", tmp_path / "out", "--plan", "present")
    assert f"run {spec.run_id} (bo on Walker-v0 seed 0, sine) is status running: only finished runs are shipped" in err
    assert "--partial to leave it out" in err
    assert not (tmp_path / "out" / STORE_FILE).exists()


def test_a_partial_pack_leaves_unfinished_runs_out_of_the_shipped_copy_and_keeps_them_in_the_store(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from morphbench.reference import FOLDER_VARIABLE

    store = tmp_path / "table.sqlite"
    write_table(store)
    spec = write_run(store, "bo", {"Walker-v0": [0.5]}, budget=BUDGET, status="running")
    with RunStore(store) as runs:
        runs.add_diagnostics(spec.run_id, 0, "Walker-v0", {"ess": 0.5})
    assert bench("reference", "pack", store, "--out", tmp_path / "out", "--plan", "present", "--partial") == 0
    out = capsys.readouterr().out
    assert f"left out: run {spec.run_id} (bo on Walker-v0 seed 0, sine) is status running" in out
    assert "2 methods x 2 tasks x 2 seeds" in out and "(complete)" in out
    monkeypatch.setenv(FOLDER_VARIABLE, str(tmp_path / "out"))
    shipped, _ = reference_store()
    with RunStore(shipped, readonly=True) as copy, RunStore(store, readonly=True) as original:
        assert spec.run_id not in {r.run_id for r in copy.runs()}
        assert copy.evaluations(spec.run_id) == [] and copy.diagnostics(spec.run_id) == []
        assert len(copy.runs()) == 8 and len(original.runs()) == 9
        assert len(original.evaluations(spec.run_id)) == 1 and original.diagnostics(spec.run_id)


def test_packing_refuses_a_protocol_with_runs_of_two_budgets(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "table.sqlite"
    write_table(store)
    write_table(store, optimizers=("bo",), budget=BUDGET + 1)
    err = refusal(capsys, "reference", "pack", store, "--out", tmp_path / "out", "--plan", "present")
    assert "protocol sine has runs of 2 comparison keys" in err and "differing in budget" in err


def test_packing_refuses_a_task_with_runs_of_two_versions(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "table.sqlite"
    write_table(store)
    with RunStore(store, readonly=True) as runs:
        first = next(r for r in runs.runs() if r.spec.tasks == ("Walker-v0",))
    set_run_versions(store, first.run_id, task_versions={"Walker-v0": "2"})
    err = refusal(capsys, "reference", "pack", store, "--out", tmp_path / "out", "--plan", "present")
    assert "task Walker-v0 has runs of versions 2, unknown" in err


def test_a_partial_table_is_refused_unless_asked_for_and_then_labelled_partial(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "table.sqlite"
    write_table(store, seeds=(0,))
    write_table(store, optimizers=("random",), seeds=(1,))
    err = refusal(capsys, "reference", "pack", store, "--out", tmp_path / "out", "--plan", "present")
    assert "is partial" in err and "ga on Climber-v0 seed 1" in err and "--partial" in err
    assert bench("reference", "pack", store, "--out", tmp_path / "out", "--plan", "present", "--partial") == 0
    assert "(PARTIAL: 2 cell(s) without a complete run" in capsys.readouterr().out


def test_every_method_of_a_partial_table_is_labelled_partial_wherever_it_is_shown(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    from morphbench.leaderboard.metrics import method_labels
    from morphbench.leaderboard.reference_table import load_reference
    from morphbench.reference import FOLDER_VARIABLE

    store = tmp_path / "table.sqlite"
    write_table(store, seeds=(0,))
    write_table(store, optimizers=("random",), seeds=(1,))
    assert bench("reference", "pack", store, "--out", tmp_path / "out", "--plan", "present", "--partial") == 0
    monkeypatch.setenv(FOLDER_VARIABLE, str(tmp_path / "out"))
    for labelled, expected in ((True, "ga [reference 0.1.0, PARTIAL table]"), (False, "ga [PARTIAL table]")):
        dataset, _ = load_reference(labelled)  # the test store's runs record morphbench 0.1.0
        labels = method_labels([run.method for run in dataset.runs])
        assert expected in labels.values(), labels
        assert all("PARTIAL table" in label for label in labels.values())


def test_the_real_tiny_reference_has_the_shape_of_its_runs(real_reference: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert bench("reference", "shape", "--evaluations", 3) == 0
    out = capsys.readouterr().out
    assert "sine (period 8, wavelength 5), budget 3" in out
    assert "2 methods x 1 tasks x 2 seeds x 3 evaluations = 12 rows expected, 12 recorded (complete)" in out


def test_every_command_reading_the_reference_says_when_none_ships(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (("reference", "shape"), ("reference", "headline"), ("verify", "--reference"),
                 ("report", "--reference", "--out", tmp_path / "r"), ("leaderboard", "--reference", "--out", tmp_path / "s")):
        err = refusal(capsys, *argv)
        assert "no reference ships with this install" in err and len(err.strip().splitlines()) == 1, argv


def test_the_reference_files_install_with_the_package() -> None:
    import fnmatch
    import tomllib

    root = Path(__file__).resolve().parents[2]
    package_data = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    patterns = [*package_data.get("*", []), *package_data.get("morphbench.reference", [])]
    assert (root / "benchmark" / "reference" / "__init__.py").is_file()  # a package: setup.py picks it up
    for name in (STORE_FILE, MANIFEST_FILE):
        assert any(fnmatch.fnmatch(name, pattern) for pattern in patterns), name


def test_a_damaged_reference_is_refused_naming_the_fix(tmp_path: Path, pack: Callable[[Path], Path],
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "table.sqlite"
    write_table(store)
    folder = pack(store)
    shutil.rmtree(cache_folder())  # not unpacked yet, as after an install
    packed = (folder / STORE_FILE).read_bytes()
    (folder / STORE_FILE).write_bytes(packed[:len(packed) // 2])
    err = refusal(capsys, "reference", "shape")
    assert "the reference is damaged: reinstall morphbench" in err and len(err.strip().splitlines()) == 1
    manifest = json.loads((folder / MANIFEST_FILE).read_text())
    (folder / STORE_FILE).write_bytes(packed)
    (folder / MANIFEST_FILE).write_text(json.dumps(manifest | {"sha256": "0" * 64}))
    assert "does not match the manifest's SHA-256" in refusal(capsys, "verify", "--reference")
