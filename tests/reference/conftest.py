"""Stores and packed references of the reference tests.

Every test of this folder unpacks into its own cache and, unless it packs one, sees no shipped
reference (the environment variables of :mod:`morphbench.reference` point at empty folders):
no test writes into the user's cache or depends on what the install ships.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from morphbench.reference import CACHE_VARIABLE, FOLDER_VARIABLE
from tests.verify._stores import WALKER_BUDGET, bench, make_store

REAL_SEEDS = (0, 1)
"""Seeds of the tiny real reference."""


@pytest.fixture(autouse=True)
def isolated_reference(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """No shipped reference and a fresh cache for this test; returns the (empty) reference folder."""
    folder = tmp_path / "no-reference"
    folder.mkdir()
    monkeypatch.setenv(FOLDER_VARIABLE, str(folder))
    monkeypatch.setenv(CACHE_VARIABLE, str(tmp_path / "cache"))
    return folder


@pytest.fixture(scope="session")
def real_store_master(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Random search and the GA on Walker-v0 under sine, seeds 0 and 1, budget 3: made by the real harness."""
    path = tmp_path_factory.mktemp("real") / "reference-runs.sqlite"
    return make_store(path, ["random", "ga"], ["Walker-v0"], WALKER_BUDGET, "sine", seeds=REAL_SEEDS)


@pytest.fixture
def pack(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> Callable[[Path], Path]:
    """``pack(store)``: ``bench reference pack`` into a folder that then is the shipped reference; returns it."""
    def packed(store: Path) -> Path:
        folder = tmp_path / "reference"
        assert bench("reference", "pack", store, "--out", folder, "--plan", "present") == 0, capsys.readouterr().err
        monkeypatch.setenv(FOLDER_VARIABLE, str(folder))
        capsys.readouterr()
        return folder

    return packed


@pytest.fixture
def real_reference(real_store_master: Path, tmp_path: Path, pack: Callable[[Path], Path]) -> Path:
    """The tiny real store packed as the shipped reference; returns the reference folder."""
    copy = tmp_path / "to-pack.sqlite"
    shutil.copy(real_store_master, copy)
    return pack(copy)
