"""The `bench` command end to end, and the one-namespace packaging."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

from morphbench.store import RunStore

ROOT = Path(__file__).resolve().parents[2]


def bench(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "morphbench", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_bench_run_writes_the_default_store_and_a_summary(tmp_path: Path) -> None:
    done = bench("run", "--task", "Match-v0", "Trap-v0", "--optimizer", "ga", "--budget", "60", "--seed", "0", "1", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "bench run summary" in done.stdout and "finished" in done.stdout
    with RunStore(tmp_path / "results" / "morphbench.sqlite", readonly=True) as store:
        runs = store.runs()
    assert len(runs) == 4 and all(run.status == "finished" for run in runs)
    run = runs[0]
    assert run.provenance.morphbench_version == "0.2.0" and run.provenance.optimizer_version == "0.2.0"
    assert run.provenance.git_revision and run.provenance.machine["cpus"] >= 1
    assert run.spec.optimizer_params == {"population": 25, "rate": 0.1, "survival": 0.6, "budget": 60}
    again = bench("run", "--task", "Match-v0", "Trap-v0", "--optimizer", "ga", "--budget", "60", "--seed", "0", "1", cwd=tmp_path)
    assert again.returncode == 0 and again.stdout.count("finished") == 4


def test_the_example_plugin_runs_through_bench_run(tmp_path: Path) -> None:
    done = bench("run", "--task", "Match-v0", "--optimizer", "hillclimber", "--budget", "50", "--param", "offspring=5",
                 "--store", str(tmp_path / "s.sqlite"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    with RunStore(tmp_path / "s.sqlite", readonly=True) as store:
        [run] = store.runs()
    assert run.spec.optimizer == "hillclimber" and run.status == "finished"
    assert run.provenance.optimizer_version == "1.0.0" and run.spec.optimizer_params["offspring"] == 5


def test_bad_input_gets_a_clear_error_and_exit_code_2(tmp_path: Path) -> None:
    cases = {
        ("--task", "Nope-v0", "--optimizer", "ga"): "unknown task 'Nope-v0'",
        ("--task", "Match-v0", "--optimizer", "ga", "--param", "rate=7"): "parameter 'rate' must be <= 1.0",
        ("--task", "Match-v0", "--optimizer", "ga", "--param", "rate"): "expected key=value",
        ("--task", "Match-v0", "--optimizer", "ga", "--executor", "dask"): "unknown executor 'dask'",
        ("--task", "Walker-v0", "--optimizer", "aiea", "--param", "fill_low=3", "--param", "fill_high=1"):
            "aiea: parameter 'fill_low' (3.0) must not exceed 'fill_high' (1.0)",
        ("--task", "Match-v0", "--optimizer", "se", "--param", "species=30"):
            "se: parameter 'species' (30) must not exceed 'population' (25)",
    }
    for args, message in cases.items():
        done = bench("run", *args, "--store", str(tmp_path / "s.sqlite"), cwd=tmp_path)
        assert done.returncode == 2 and message in " ".join(done.stderr.split()), (args, done.stderr)
        assert not (tmp_path / "s.sqlite").exists(), f"{args} was refused before the store was created"
    not_a_store = tmp_path / "notes.txt"
    not_a_store.write_text("hello " * 1000)
    done = bench("run", "--task", "Match-v0", "--optimizer", "ga", "--store", str(not_a_store), cwd=tmp_path)
    assert done.returncode == 2 and "not a morphbench store" in " ".join(done.stderr.split())
    assert not_a_store.read_text() == "hello " * 1000


def test_python_dash_m_and_the_console_script_agree(tmp_path: Path) -> None:
    assert bench("--version", cwd=tmp_path).stdout.strip() == "morphbench 0.2.0"
    script = Path(sys.executable).parent / "bench"
    assert subprocess.run([str(script), "--version"], capture_output=True, text=True).stdout.strip() == "morphbench 0.2.0"


def test_nothing_installs_as_a_top_level_sim_tasks_optimizers_benchmark_or_leaderboard(tmp_path: Path) -> None:
    probe = "import importlib.util as u; print([n for n in ('sim','tasks','optimizers','benchmark','leaderboard') if u.find_spec(n)])"
    assert subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, cwd=tmp_path).stdout.strip() == "[]"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp_path), str(ROOT)],
        check=True, capture_output=True,
    )
    [wheel] = tmp_path.glob("morphbench-*.whl")
    tops = {name.split("/")[0] for name in zipfile.ZipFile(wheel).namelist()}
    assert tops == {"morphbench", "morphbench-0.2.0.dist-info"}
    names = zipfile.ZipFile(wheel).namelist()
    assert "morphbench/optimizers/ga.py" in names and "morphbench/sim/__init__.py" in names


def test_the_command_line_loads_without_the_analysis_and_plotting_stack() -> None:
    probe = "import sys, morphbench.cli; print(sorted(m for m in ('matplotlib', 'sklearn', 'scipy.stats', 'torch') if m in sys.modules))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"  # bench report / leaderboard import them when they run
