"""Best-so-far of every run in a store at fixed evaluation counts: does the search still improve?

    python scripts/search_progress.py [STORE ...]   (default: studies/morphvae-selection.sqlite)

For each run (labelled as the leaderboard labels its method: the optimizer and the parameters
that differ between its variants), seed and task it prints, as a Markdown table, the best fitness
after :data:`CHECKPOINTS` evaluations, the evaluations recorded, and whether the best improved
after the :data:`LATE` th evaluation (what issue 20's acceptance asks of MorphVAE). A second table
summarises the runs that reached their budget, per method and task: the seeds, the mean of their
final best (the acceptance's "mean best"), its range, and how many still improved after
:data:`LATE`. Runs are read the way the leaderboard reads untrusted stores
(:func:`morphbench.leaderboard.loading.read_store`).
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
    """Print the progress table of the given stores' runs, then the summary per method and task."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stores", nargs="*", type=Path, default=[DEFAULT_STORE])
    args = parser.parse_args(argv)
    runs = [run for store in args.stores for run in read_store(store)]
    labels = _labels(runs)
    checkpoints = " | ".join(f"best at {n}" for n in CHECKPOINTS)
    print(f"| run | seed | status | task | evaluations | {checkpoints} | improves after {LATE} |")
    print("|---|---|---|---|---|" + "---|" * len(CHECKPOINTS) + "---|")
    finals: dict[tuple[str, str], list[tuple[float, bool]]] = {}
    for run in sorted(runs, key=lambda r: (labels[r.run_id], r.record.spec.seed)):
        budget = run.record.spec.budget
        for task in sorted(run.tasks):
            evaluations = run.tasks[task]
            curve = best_so_far(evaluations, budget)
            done = len(evaluations)
            at = [curve[n - 1] if n <= min(done, budget) else np.nan for n in CHECKPOINTS]
            improves = done > LATE and bool(curve[done - 1] > curve[LATE - 1])
            late = "-" if done <= LATE else ("yes" if improves else "no")
            cells = " | ".join(_cell(v) for v in at)
            print(f"| {labels[run.run_id]} | {run.record.spec.seed} | {run.record.status} | {task} | {done} | {cells} "
                  f"| {late} |")
            if done >= budget:
                finals.setdefault((labels[run.run_id], task), []).append((float(curve[budget - 1]), improves))
    print()
    print(f"| method | task | seeds | mean final best | min - max | improving after {LATE} |")
    print("|---|---|---|---|---|---|")
    for (label, task), values in sorted(finals.items(), key=lambda item: (item[0][1], item[0][0])):
        best = [value for value, _ in values]
        print(f"| {label} | {task} | {len(values)} | {np.mean(best):.3f} | {min(best):.3f} - {max(best):.3f} "
              f"| {sum(improves for _, improves in values)} of {len(values)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
