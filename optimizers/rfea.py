"""RFEA: Evolution Gym's GA with a random-forest surrogate screening its children (our design).

The MorphVAE paper's appendix compares a "random forest assisted EA" citing Sun et al. 2020
(E2EPP, IEEE TEVC 24(2)): a performance predictor made of many regression trees, each grown on
a random subset of the features. Neither paper publishes code for wiring it into an EA on voxel
designs, so everything below is ours, in the frame the appendix shows (population 20, the GA's
schedule of evaluations):

* The schedule is the GA's (:mod:`morphbench.optimizers.ga`): generation 0 evaluates
  ``population`` distinct random designs; afterwards the best ``survivors = max(2,
  ceil(population x survival x (budget - used - 1) / (budget - 1)))`` evaluated designs survive
  and ``population - survivors`` children are evaluated per generation (20, 30, 41, 53, 67, 83,
  100 evaluations for a budget of 100, the appendix figure's points).
* Screening: each generation draws ``candidates`` distinct new valid mutants (per-cell rate
  ``rate``) of survivors chosen uniformly at random, predicts their fitness with the forest and
  evaluates the best-predicted ones.
* The forest: scikit-learn's ``BaggingRegressor`` of ``trees`` CART regression trees, each fit on
  a bootstrap sample of every evaluated design so far and on a random ``feature_share`` of the
  features (random subspaces, as E2EPP's trees), refit every generation. A design's features are
  its one-hot cells (five indicators per cell). The prediction is the mean of the trees.

Randomness: the mutants, the forest's bootstrap samples and feature subsets all derive from the
run seed, so a run replays exactly.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
from sklearn.ensemble import BaggingRegressor
from sklearn.tree import DecisionTreeRegressor

from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import DesignSet, DesignSpace
from morphbench.optimizers._archive import one_hot
from morphbench.params import Param

PARENT_TRIES = 20
"""Mutation tries (each with the space's 50 attempts) per wanted candidate before a generation
settles for fewer candidates."""
FOREST_SEED_BOUND = 2**31 - 1
"""scikit-learn seeds are below 2**31; each generation's forest seed is drawn below it."""


class RFEA(Optimizer):
    """Random-forest-surrogate EA (ours; Sun et al. 2020's E2EPP idea, no public code): GA children screened by a forest."""

    name: ClassVar[str] = "rfea"
    parameters: ClassVar[dict[str, Param]] = {
        "population": Param(20, "designs per generation (the appendix figure's GA schedule)", low=2),
        "rate": Param(0.1, "per-cell mutation probability", low=0.0, high=1.0),
        "survival": Param(0.6, "share of the population kept at the start, falling linearly to 0", low=0.0, high=1.0),
        "candidates": Param(100, "mutants screened by the forest per generation (ours)", low=1),
        "trees": Param(100, "regression trees in the forest (ours)", low=1),
        "feature_share": Param(0.5, "share of the one-hot features each tree sees (ours)", low=0.01, high=1.0),
        "budget": Param(1000, "evaluations per task (set by the harness to the run's budget)", low=2),
    }

    def __init__(self, space: DesignSpace, tasks: Sequence[str], seed: int, **params: Any) -> None:
        super().__init__(space, tasks, seed, **params)
        self.rng = np.random.default_rng(self.seed)
        self.seen = DesignSet(space)
        self.evaluated: list[Result] = []
        self.known = DesignSet(space)
        self.used = 0

    def survivor_count(self) -> int:
        """Evaluated designs kept as parents: the GA's shrinking survivor count."""
        budget = self.params["budget"]
        share = self.params["survival"] * max(0, budget - self.used - 1) / (budget - 1)
        return min(len(self.evaluated), max(2, math.ceil(self.params["population"] * share)))

    def _fresh_random(self, count: int, taken: DesignSet) -> list[np.ndarray]:
        """Up to ``count`` distinct random valid designs not in ``taken`` (added to it)."""
        designs: list[np.ndarray] = []
        for _ in range(count * PARENT_TRIES):
            if len(designs) == count:
                break
            design = self.space.sample(self.rng, 1)[0]
            if taken.add(design):
                designs.append(design)
        return designs

    def _candidates(self, parents: list[Result], taken: DesignSet) -> list[np.ndarray]:
        """Distinct valid mutants, not in ``taken`` (added to it), of parents drawn uniformly at random."""
        pool: list[np.ndarray] = []
        wanted = self.params["candidates"]
        for _ in range(wanted * PARENT_TRIES):
            if len(pool) == wanted:
                break
            parent = parents[self.rng.integers(len(parents))]
            child = self.space.mutate(parent.design, self.rng, self.params["rate"], exclude=taken.codes)
            if child is not None:
                taken.add(child)
                pool.append(child)
        return pool

    def predict(self, designs: list[np.ndarray]) -> np.ndarray:
        """The forest's fitness predictions for ``designs``, fit on every evaluated design so far."""
        forest = BaggingRegressor(
            estimator=DecisionTreeRegressor(),
            n_estimators=self.params["trees"],
            max_features=self.params["feature_share"],
            bootstrap=True,
            random_state=int(self.rng.integers(FOREST_SEED_BOUND)),
            n_jobs=1,
        )
        features = one_hot(np.stack([r.design for r in self.evaluated]))
        forest.fit(features, np.asarray([r.fitness for r in self.evaluated], dtype=np.float64))
        return forest.predict(one_hot(np.stack(designs)))

    def ask(self) -> list[Candidate]:
        """Generation 0: distinct random designs; later: the best-predicted mutants of the survivors.

        When no new design can be found (a used-up design space), the best design is proposed
        again: the harness answers it from the records and stops the run at its stall limit.
        """
        remaining = max(1, self.params["budget"] - self.used)
        taken = self.seen.copy()
        if not self.evaluated:
            chosen = self._fresh_random(min(self.params["population"], remaining), taken)
        else:
            ranked = sorted(self.evaluated, key=lambda r: -r.fitness)
            survivors = ranked[: self.survivor_count()]
            wanted = max(1, min(self.params["population"] - len(survivors), remaining))
            pool = self._candidates(survivors, taken)
            if len(pool) < wanted:
                pool += self._fresh_random(wanted - len(pool), taken)
            if len(pool) > wanted:
                predicted = self.predict(pool)
                order = np.argsort(-predicted, kind="stable")[:wanted]
                self.record({"candidates": len(pool), "predicted_best": float(predicted[order[0]])})
                pool = [pool[i] for i in sorted(order)]
            chosen = pool
        if not chosen:
            best = max(self.evaluated, key=lambda r: r.fitness) if self.evaluated else None
            chosen = [best.design if best is not None else self.space.sample(self.rng, 1)[0]]
        self.seen.update(chosen)
        return [Candidate(self.task, d) for d in chosen]

    def tell(self, results: list[Result]) -> None:
        """Keep every evaluated design: the forest's training data and the survivors' pool."""
        for result in results:
            if result.info.get("rejected"):
                continue
            if not result.info.get("cached"):
                self.used += 1
            if self.known.add(result.design):
                self.evaluated.append(result)
