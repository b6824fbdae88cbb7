"""`bench verify --reference`: the shipped reference re-simulated on a sample, like any store.

The tests on the reference that ships with this install run only when one ships: its row counts
are its finished cells times 1000 (and, once no table is partial, `bench reference shape`
passes); the fast one verifies a sample of one random-search run of each `sine` table (the
cheapest protocol; every run's records are checked against the rules), and the slow one is the
acceptance check `bench verify --reference --sample 5` over every run. Both re-simulate within
`sine`'s `cross_cpu_rtol`: the reference was recorded on more than one kind of CPU, whose floating
point differs in the last digits (docs/verify.md).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from morphbench.reference import (
    CACHE_VARIABLE,
    FOLDER_VARIABLE,
    MANIFEST_FILE,
    PACKAGE_FOLDER,
    REFERENCE_BUDGET,
    load_manifest,
)
from morphbench.protocols.sine import SineProtocol
from morphbench.store import RunStore
from tests.verify._stores import bench

SINE_CROSS_CPU_RTOL = SineProtocol.cross_cpu_rtol
SHIPS = (PACKAGE_FOLDER / MANIFEST_FILE).is_file()
needs_shipped = pytest.mark.skipif(not SHIPS, reason="no reference ships with this install yet")
SHIPS_COMPLETE = SHIPS and all(shape.complete for shape in load_manifest(PACKAGE_FOLDER).keys)
needs_complete = pytest.mark.skipif(not SHIPS_COMPLETE, reason="the shipped reference is partial (still being computed)")


def test_the_packed_reference_verifies_on_a_sample(real_reference: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert bench("verify", "--reference", "--sample", 2, "--executor", "inline") == 0
    out = capsys.readouterr().out
    assert "checked 2, reproduced 2, differing 0" in out and out.strip().endswith("4 run(s): 4 verified, 0 unverified, 0 failed")


def test_verify_checks_only_the_runs_named(real_reference: Path, real_store_master: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    with RunStore(real_store_master, readonly=True) as store:
        first = store.runs()[0].run_id
    assert bench("verify", "--reference", "--run", first, "--sample", 1, "--executor", "inline") == 0
    assert capsys.readouterr().out.strip().endswith("1 run(s): 1 verified, 0 unverified, 0 failed")
    assert bench("verify", "--reference", "--run", "0123456789abcdef", "--executor", "inline") == 2
    assert "--run 0123456789abcdef: no such run in" in capsys.readouterr().err


@pytest.fixture
def shipped(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The reference installed with the package, unpacked once per session; returns the store."""
    from morphbench.reference import reference_store

    monkeypatch.delenv(FOLDER_VARIABLE)
    monkeypatch.setenv(CACHE_VARIABLE, str(tmp_path_factory.getbasetemp() / "shipped-cache"))
    return reference_store()[0]


@needs_shipped
def test_the_shipped_references_row_counts_are_its_finished_cells_times_the_papers_budget(shipped: Path) -> None:
    from morphbench.leaderboard.reference_table import key_shapes, store_counts

    measured = key_shapes(store_counts(shipped), load_manifest(PACKAGE_FOLDER).plan)
    assert measured == load_manifest(PACKAGE_FOLDER).keys
    for shape in measured:
        cells = len(shape.methods) * len(shape.tasks) * len(shape.seeds)
        assert shape.evaluations == REFERENCE_BUDGET, shape.key
        assert shape.rows == (cells - len(shape.missing)) * REFERENCE_BUDGET, shape.describe()


@needs_complete
def test_the_shipped_reference_has_complete_tables_of_the_papers_budget(shipped: Path) -> None:
    assert bench("reference", "shape", "--evaluations", REFERENCE_BUDGET) == 0


@needs_shipped
def test_a_random_search_run_of_each_sine_table_of_the_shipped_reference_verifies(shipped: Path) -> None:
    with RunStore(shipped, readonly=True) as store:
        chosen: dict[str, str] = {}
        for run in sorted(store.runs(), key=lambda r: (r.spec.seed, r.spec.tasks, r.run_id)):
            if run.spec.optimizer == "random" and run.spec.protocol == "sine":
                chosen.setdefault(str(run.spec.protocol_params) + str(run.spec.budget), run.run_id)
    assert chosen, "the shipped reference holds no random-search run under sine"
    assert bench("verify", "--reference", "--run", *chosen.values(), "--sample", 5, "--rtol", SINE_CROSS_CPU_RTOL,
                 "--executor", "inline") == 0


@needs_shipped
@pytest.mark.slow
def test_the_shipped_reference_passes_verify_on_a_sample_of_five(shipped: Path) -> None:
    assert bench("verify", "--reference", "--sample", 5, "--rtol", SINE_CROSS_CPU_RTOL) == 0


HEADLINE_START = "<!-- reference headline: the output of `bench reference headline` -->"
HEADLINE_END = "<!-- end of the reference headline -->"


@needs_shipped
def test_the_readmes_headline_is_the_shipped_references(shipped: Path, capsys: pytest.CaptureFixture[str]) -> None:
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert HEADLINE_START in readme and HEADLINE_END in readme, "the README's front page lacks the headline table"
    shown = readme[readme.index(HEADLINE_START) + len(HEADLINE_START):readme.index(HEADLINE_END)]
    assert bench("reference", "headline") == 0
    assert shown.strip() == capsys.readouterr().out.strip(), "rerun `bench reference headline` and paste it into the README"


CLAIMS_START = "<!-- claims: the output of `bench reference claims` -->"
CLAIMS_END = "<!-- end of the claims -->"


@needs_shipped
def test_the_claims_in_the_docs_are_the_shipped_references(shipped: Path, capsys: pytest.CaptureFixture[str]) -> None:
    docs = (Path(__file__).resolve().parents[2] / "docs" / "reference.md").read_text()
    assert CLAIMS_START in docs and CLAIMS_END in docs, "docs/reference.md lacks the claims checked"
    shown = docs[docs.index(CLAIMS_START) + len(CLAIMS_START):docs.index(CLAIMS_END)]
    assert bench("reference", "claims") == 0
    assert shown.strip() == capsys.readouterr().out.strip(), "rerun `bench reference claims` and paste it into docs/reference.md"
