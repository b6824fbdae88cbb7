"""The acceptance check of the shipped reference: `bench report --store mine.sqlite --reference` for a
plugin's runs, compared with a reference of the same key unpacked on first use (a fresh cache).

The plugin is the example hill climber (examples/hillclimber, installed with the test extras),
run for five seeds under `sine` through `bench run`; the reference is the tiny real store of
random search and the GA packed by `bench reference pack`.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from morphbench import __version__
from morphbench.reference import CACHE_VARIABLE
from morphbench.registry import OPTIMIZERS, RegistryError
from tests.reference.conftest import REAL_SEEDS
from tests.verify._stores import WALKER_BUDGET, bench

PLUGIN_SEEDS = ("0", "1", "2", "3", "4")


def hillclimber_installed() -> bool:
    try:
        OPTIMIZERS.get("hillclimber")
    except RegistryError:
        return False
    return True


@pytest.mark.slow
@pytest.mark.skipif(not hillclimber_installed(), reason="the example plugin is not installed (pip install examples/hillclimber)")
def test_a_plugins_runs_are_reported_beside_the_reference(real_reference: Path, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    mine = tmp_path / "mine.sqlite"
    assert bench("run", "--optimizer", "hillclimber", "--task", "Walker-v0", "--seed", *PLUGIN_SEEDS, "--budget",
                 WALKER_BUDGET, "--protocol", "sine", "--executor", "inline", "--store", mine) == 0
    cache = Path(os.environ[CACHE_VARIABLE])
    shutil.rmtree(cache)  # as after a fresh install: the reference is not unpacked yet
    out = tmp_path / "report"
    assert bench("report", "--store", mine, "--out", out, "--reference", "--formats", "png") == 0
    runs = len(PLUGIN_SEEDS) + 2 * len(REAL_SEEDS)
    assert f"report of {runs} runs in 1 comparison group(s)" in capsys.readouterr().out
    assert list(cache.glob("reference-*.sqlite"))
    report = (out / "report.md").read_text()
    source = f"reference {__version__}"
    assert f"Rows labelled \\[{source}\\] are runs of the shipped reference (morphbench {__version__})" in report
    table = report[report.index("**Final best fitness: interquartile mean over runs**"):]
    labels = [line.split(" | ")[0] for line in table.splitlines()[4:7]]
    assert labels == ["| hillclimber", f"| ga \\[{source}\\]", f"| random \\[{source}\\]"]
    assert (out / next(p.name for p in out.iterdir() if p.is_dir()) / "figures" / "curves.png").is_file()
