"""Calibrate MorphVAE's scale-free selection on the protocol-fidelity study's records.

    python scripts/calibrate_selection.py [STORE ...]   (default: studies/protocol-study.sqlite)

For each robot task it reads the paper preset's fitness of the study's reference designs and
prints, as a Markdown table:

* the standard deviation of that fitness (the spread the paper's ``tau`` acts on); the median over
  the tasks is what :data:`morphbench.optimizers._morphvae_schedule.REFERENCE_SPREAD` should hold;
* the effective sample size share (ESS / K) of the paper's selection, ``softmax(tau x fitness)``
  under the paper preset, for tau 1.5 (MorphVAE-H) and 0.7 (MorphVAE-B): the target;
* the same share for each selection rule applied to the same designs' ``sine`` fitness: ``raw``
  (the paper's rule on the cheap protocol's scale), ``standardised`` and ``rank`` (scale-free,
  at the spread given by ``--spread``, default the median measured here).

A pool of K designs is weighted uniformly at share 1 and on one design at share 1/K.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np

from morphbench.leaderboard.protocol_fidelity import read_scores
from morphbench.optimizers._generative_diagnostics import effective_sample_size_share
from morphbench.optimizers._morphvae_schedule import RAW, SELECTIONS, selection_probabilities
from morphbench.study import reference_protocol, study_protocol

DEFAULT_STORE = Path("studies") / "protocol-study.sqlite"
CHEAP_PROTOCOL = "sine"
"""The cheap protocol whose fitness the selection rules are applied to."""
TAUS = {"H": 1.5, "B": 0.7}
"""MorphVAE-H's and MorphVAE-B's tau."""


def _label(name: str, params: object) -> str | None:
    protocol = study_protocol(name, params)  # type: ignore[arg-type]
    return None if protocol is None else protocol.label


def main() -> None:
    """Print the calibration table for the stores given on the command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("stores", nargs="*", type=Path, default=[DEFAULT_STORE])
    parser.add_argument("--spread", type=float, default=None, help="spread of the scale-free scores (default: the median measured)")
    args = parser.parse_args()
    scores = read_scores(args.stores, _label)
    reference = reference_protocol().label
    tasks = sorted({task for task, label in scores if label == reference})
    spreads = {task: float(np.std(list(scores[task, reference].fitness.values()))) for task in tasks}
    if not spreads:
        raise SystemExit(f"no {reference} records in {', '.join(map(str, args.stores))}")
    spread = args.spread if args.spread is not None else statistics.median(spreads.values())
    print(f"median spread of {reference} fitness over {len(tasks)} tasks: {statistics.median(spreads.values()):.3f}"
          f" (scale-free rules below use {spread:.3f})\n")
    columns = [f"{rule} on {CHEAP_PROTOCOL}" for rule in SELECTIONS]
    print(f"| task | designs | {reference} sd | tau | {reference} raw (target) | " + " | ".join(columns) + " |")
    print("|---|---|---|---|---|" + "---|" * len(columns))
    for task in tasks:
        paper = scores[task, reference].fitness
        cheap = scores.get((task, CHEAP_PROTOCOL))
        designs = sorted(paper) if cheap is None else sorted(set(paper) & set(cheap.fitness))
        for variant, tau in TAUS.items():
            target = effective_sample_size_share(
                selection_probabilities(np.array([paper[d] for d in designs]), tau, RAW)
            )
            shares = [
                "-" if cheap is None else f"{effective_sample_size_share(selection_probabilities(np.array([cheap.fitness[d] for d in designs]), tau, rule, spread)):.3f}"
                for rule in SELECTIONS
            ]
            print(f"| {task} | {len(designs)} | {spreads[task]:.3f} | {tau} ({variant}) | {target:.3f} | " + " | ".join(shares) + " |")


if __name__ == "__main__":
    main()
