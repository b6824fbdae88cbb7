"""The genetic algorithm of Evolution Gym's design-optimization baselines.

Generation 0 is a population of distinct random valid designs. After each generation the
population is ranked by fitness and the best ``survivors`` are kept, where

    survivors = max(2, ceil(population x survival x (budget - used - 1) / (budget - 1)))

falls linearly with the evaluations ``used`` so far (``survival`` = 0.6 at the start). The rest
of the next population are children: mutated copies (per-cell redraw probability ``rate``) of
survivors chosen uniformly at random, each valid and never seen before. Survivors keep their
evaluated fitness and are not asked again, so only children cost evaluations (63 generations
for a budget of 1000 with a population of 25).

A child is made as Evolution Gym's ``mutate`` does (examples/utils/algo_utils.py, lines 46-64):
up to 50 mutation attempts on the *same* child, each redrawing its cells with probability
``rate``, until the child is valid; a valid child that was seen before (or equals its parent)
is dropped and a new parent is drawn (examples/ga/run.py, lines 212-223).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import (
    DESIGN_DTYPE,
    MATERIALS,
    MUTATION_TRIES,
    SAMPLE_WEIGHTS,
    DesignSet,
    DesignSpace,
)
from morphbench.params import Param

PARENT_TRIES = 1000
"""Parents tried for one child before falling back to a fresh random design (Evolution Gym
tries without bound; only a used-up design space reaches this)."""
_MATERIAL_PROBABILITIES = np.asarray(SAMPLE_WEIGHTS) / np.sum(SAMPLE_WEIGHTS)
FRESH_ROUNDS = 20
"""Batches of :data:`FRESH_BATCH` random designs searched for a new one before the design space
counts as used up."""
FRESH_BATCH = 64


class GeneticAlgorithm(Optimizer):
    """Evolution Gym's GA: truncation selection with a shrinking survivor share and mutation."""

    name: ClassVar[str] = "ga"
    parameters: ClassVar[dict[str, Param]] = {
        "population": Param(25, "designs per generation", low=2),
        "rate": Param(0.1, "per-cell mutation probability", low=0.0, high=1.0),
        "survival": Param(0.6, "share of the population kept at the start, falling linearly to 0", low=0.0, high=1.0),
        "budget": Param(1000, "evaluations per task (set by the harness to the run's budget)", low=2),
    }

    def __init__(self, space: DesignSpace, tasks: Sequence[str], seed: int, **params: Any) -> None:
        super().__init__(space, tasks, seed, **params)
        self.rng = np.random.default_rng(self.seed)
        self.seen = DesignSet(space)
        self.population: list[Result] = []
        self.used = 0

    def _fresh_random(self) -> np.ndarray | None:
        for _ in range(FRESH_ROUNDS):
            for design in self.space.sample(self.rng, FRESH_BATCH):
                if design not in self.seen:
                    return design
        return None

    def survivor_count(self) -> int:
        """How many of the ranked population survive into the next generation."""
        budget = self.params["budget"]
        share = self.params["survival"] * max(0, budget - self.used - 1) / (budget - 1)
        return min(len(self.population), max(2, math.ceil(self.params["population"] * share)))

    def ask(self) -> list[Candidate]:
        """Generation 0: distinct random designs; later: children of the survivors.

        When no new design can be found (a used-up design space), the best design is proposed
        again: the harness answers it from the records and stops the run at its stall limit.
        """
        remaining = max(1, self.params["budget"] - self.used)
        if self.population:
            self.population.sort(key=lambda r: r.fitness, reverse=True)
            self.population = self.population[: self.survivor_count()]
            wanted = max(1, min(self.params["population"] - len(self.population), remaining))
        else:
            wanted = min(self.params["population"], remaining)
        fresh: list[np.ndarray] = []
        while len(fresh) < wanted:
            design = self._child() if self.population else self._fresh_random()
            if design is None:  # the design space is used up: stop searching this generation
                break
            self.seen.add(design)
            fresh.append(design)
        if not fresh:
            known = self.population[0].design if self.population else self.space.sample(self.rng, 1)[0]
            fresh = [known]
        return [Candidate(self.task, d) for d in fresh]

    def mutate(self, parent: np.ndarray) -> np.ndarray | None:
        """Evolution Gym's mutation: redraw cells of one child until it is valid (50 attempts).

        Each attempt mutates the child left by the previous one (not a fresh copy of the
        parent). Returns ``None`` when no attempt gave a valid design.
        """
        child = np.array(parent, dtype=DESIGN_DTYPE)
        for _ in range(MUTATION_TRIES):
            redraw = self.rng.random(child.shape) < self.params["rate"]
            fresh = self.rng.choice(len(MATERIALS), size=child.shape, p=_MATERIAL_PROBABILITIES)
            child = np.where(redraw, fresh, child).astype(DESIGN_DTYPE)
            if self.space.is_valid(child):
                return child
        return None

    def _child(self) -> np.ndarray | None:
        for _ in range(PARENT_TRIES):
            parent = self.population[self.rng.integers(len(self.population))]
            child = self.mutate(parent.design)
            if child is not None and child not in self.seen:
                return child
        return self._fresh_random()

    def tell(self, results: list[Result]) -> None:
        """Add the evaluated children to the population."""
        self.used += sum(1 for r in results if not r.info.get("cached"))
        self.population.extend(results)
