"""Output in a log (stdout and stderr not terminals): whole lines at start, every 10 % and at the end."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

from morphbench.executors import InlineExecutor
from morphbench.harness import execute, plan_runs
from morphbench.progress import LogReporter
from morphbench.store import RunStore


def test_a_log_gets_one_line_per_run_at_start_every_ten_percent_and_at_the_end(tmp_path: Path) -> None:
    stream = io.StringIO()
    specs = plan_runs(["random"], ["Match-v0"], budget=50, optimizer_params={"batch": 5})
    with RunStore(tmp_path / "s.sqlite") as store:
        execute(specs, store, InlineExecutor(), LogReporter(stream))
    lines = stream.getvalue().splitlines()
    assert lines[0] == "random on Match-v0 seed 0: started, 0 of 50"
    assert [line.split(": ")[1].split(" (")[0] for line in lines[1:-1]] == [f"{k} of 50" for k in range(5, 50, 5)]
    assert all(f"({k} %)" in line for k, line in zip(range(10, 100, 10), lines[1:-1]))
    assert lines[-1].startswith("random on Match-v0 seed 0: finished, 50 of 50, best ")


def test_a_piped_bench_run_is_never_cut_and_says_resumed_and_skipped(tmp_path: Path) -> None:
    store = tmp_path / ("a-store-with-a-rather-long-name-so-that-lines-pass-eighty-columns-" * 2 + ".sqlite")
    base = [sys.executable, "-m", "morphbench", "run", "--task", "Match-v0", "Trap-v0", "--optimizer", "random",
            "--executor", "inline", "--store", str(store)]
    first = subprocess.run([*base, "--budget", "20"], capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr
    header = first.stderr.splitlines()[0]
    assert header == f"morphbench 0.2.0: 2 run(s) into {store} on 1 worker(s)" and len(header) > 80
    table = [line for line in first.stdout.splitlines() if "Match-v0" in line]
    assert len(table) == 1 and "finished" in table[0] and "20/20" in table[0]
    second = subprocess.run([*base, "--budget", "20"], capture_output=True, text=True, timeout=300)
    assert second.stderr.splitlines()[0] == f"{header}; 2 of them already ended"
    assert "random on Match-v0 seed 0: already finished, skipped (20 of 20, best " in second.stderr
    assert "random on Trap-v0 seed 0: already finished, skipped" in second.stderr


class InterruptAt(LogReporter):
    """A log reporter that presses Ctrl-C once ``at`` evaluations are recorded."""

    def __init__(self, at: int) -> None:
        super().__init__(io.StringIO())
        self.at = at

    def progress(self, run_id: str, done: int, best: float | None) -> None:
        if done == self.at:
            raise KeyboardInterrupt


def test_a_resumed_run_says_where_it_resumes(tmp_path: Path) -> None:
    specs = plan_runs(["random"], ["Match-v0"], budget=50, optimizer_params={"batch": 5})
    with RunStore(tmp_path / "s.sqlite") as store:
        try:
            execute(specs, store, InlineExecutor(), InterruptAt(20))
        except KeyboardInterrupt:
            pass
        stream = io.StringIO()
        execute(specs, store, InlineExecutor(), LogReporter(stream))
    assert stream.getvalue().splitlines()[0] == "random on Match-v0 seed 0: resumed at 20 of 50"
