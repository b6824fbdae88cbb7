"""Random search: batches of uniformly sampled valid designs never proposed before."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import DesignSet, DesignSpace
from morphbench.params import Param

FRESH_SAMPLE_ROUNDS = 50
"""Batches drawn per generation while looking for designs not proposed before."""


class RandomSearch(Optimizer):
    """Uniform valid designs (Evolution Gym's sampling weights), each proposed once."""

    name: ClassVar[str] = "random"
    parameters: ClassVar[dict[str, Param]] = {
        "batch": Param(25, "designs proposed per generation", low=1),
        "budget": Param(1000, "evaluations per task (set by the harness to the run's budget)", low=1),
    }

    def __init__(self, space: DesignSpace, tasks: Sequence[str], seed: int, **params: Any) -> None:
        super().__init__(space, tasks, seed, **params)
        self.rng = np.random.default_rng(self.seed)
        self.seen = DesignSet(space)

    def ask(self) -> list[Candidate]:
        """Propose up to ``batch`` designs not proposed before (fewer near the end of the budget).

        When the design space is used up, the last design is proposed again: the harness
        answers it from the records and stops the run at its stall limit.
        """
        wanted = max(1, min(self.params["batch"], self.params["budget"] - len(self.seen)))
        batch: list[Candidate] = []
        for _ in range(FRESH_SAMPLE_ROUNDS):
            for design in self.space.sample(self.rng, wanted):
                if len(batch) < wanted and self.seen.add(design):
                    batch.append(Candidate(self.task, design))
            if len(batch) == wanted:
                break
        if not batch:
            batch.append(Candidate(self.task, self.space.sample(self.rng, 1)[0]))
        return batch

    def tell(self, results: list[Result]) -> None:
        """Random search learns nothing from results."""
