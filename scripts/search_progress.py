"""Best-so-far of every run in a store at fixed evaluation counts: does the search still improve?

    python scripts/search_progress.py [STORE ...]   (default: studies/morphvae-selection.sqlite)

For each run (labelled as the leaderboard labels its method: the optimizer and the parameters
that differ between its variants) and task it prints, as a Markdown table, the best fitness after
:data:`CHECKPOINTS` evaluations, the evaluations recorded, and whether the best improved after
the :data:`LATE` th evaluation (what issue 20's acceptance asks of MorphVAE). Runs are read the
way the leaderboard reads untrusted stores (:func:`morphbench.leaderboard.loading.read_store`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from morphbench.leaderboard.loading import Run, read_store
from morphbench.leaderboard.metrics import best_so_far, method_labels

DEFAULT_STORE = Path("studies") / "morphvae-selection.sqlite"
CHECKPOINTS = (100, 250, 500, 750, 1000)
"""Evaluation counts at which the best-so-far is shown."""
LATE = 500
"""A run "still improves" when its best after this many evaluations is beaten later."""


def _labels(runs: list[Run]) -> dict[str, str]:
    """Run id -> the leaderboard's label of its method (the parameters that tell variants apart)."""
    labels = method_labels([run.method for run in runs])
    return {run.run_id: labels[run.method] for run in runs}


def _cell(value: float) -> str:
    return "-" if np.isnan(value) else f"{value:.3f}"


def main(argv: list[str] | None = None) -> int:
    """Print the progress table of the given stores' runs."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stores", nargs="*", type=Path, default=[DEFAULT_STORE])
    args = parser.parse_args(argv)
    runs = [run for store in args.stores for run in read_store(store)]
    labels = _labels(runs)
    checkpoints = " | ".join(f"best at {n}" for n in CHECKPOINTS)
    print(f"| run | status | task | evaluations | {checkpoints} | improves after {LATE} |")
    print("|---|---|---|---|" + "---|" * len(CHECKPOINTS) + "---|")
    for run in sorted(runs, key=lambda r: labels[r.run_id]):
        budget = run.record.spec.budget
        for task in sorted(run.tasks):
            evaluations = run.tasks[task]
            curve = best_so_far(evaluations, budget)
            done = len(evaluations)
            at = [curve[n - 1] if n <= min(done, budget) else np.nan for n in CHECKPOINTS]
            late = "-" if done <= LATE else ("yes" if curve[done - 1] > curve[LATE - 1] else "no")
            cells = " | ".join(_cell(v) for v in at)
            print(f"| {labels[run.run_id]} | {run.record.status} | {task} | {done} | {cells} | {late} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
