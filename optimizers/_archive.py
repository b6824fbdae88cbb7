"""Shared bookkeeping of the baseline optimizers: the designs a run has proposed and their results.

:class:`DesignArchive` remembers every design an optimizer has proposed (so it never proposes
one twice) and the fitness told back for each, and draws fresh designs: mutated copies of a
parent that are valid and new, or, when mutation cannot find one, new random valid designs.
:func:`one_hot` turns designs into the feature vectors the GP and k-means work on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphbench.api import Result
from morphbench.design import DESIGN_DTYPE, MATERIALS, SAMPLE_WEIGHTS, DesignSet, DesignSpace

QUICK_SAMPLE_TRIES = 8
"""Single random designs drawn first for a fresh proposal (almost always enough)."""
FRESH_SAMPLE_TRIES = 1000
"""Random valid designs then drawn at once before concluding that the space is used up."""
_MATERIAL_PROBABILITIES = np.asarray(SAMPLE_WEIGHTS) / np.sum(SAMPLE_WEIGHTS)


def one_hot(designs: np.ndarray) -> np.ndarray:
    """One-hot features of designs.

    Args:
        designs: integer array ``(n, rows, cols)`` of material ids.

    Returns:
        Float array ``(n, rows * cols * 5)``: for each cell (row-major), five indicators, one per
        material. The squared Euclidean distance of two feature vectors is twice the Hamming
        distance of the designs.
    """
    designs = np.asarray(designs)
    flat = designs.reshape(len(designs), -1)
    return (flat[:, :, None] == np.asarray(MATERIALS)[None, None, :]).reshape(len(designs), -1).astype(float)


@dataclass(frozen=True)
class Evaluated:
    """A design with the fitness told back for it.

    Attributes:
        design: integer array ``(rows, cols)``.
        fitness: the told fitness (the task's penalty fitness when ``valid`` is False).
        valid: whether the design was simulated.
    """

    design: np.ndarray
    fitness: float
    valid: bool


class DesignArchive:
    """Every design proposed in one run and every result told back.

    Args:
        space: the run's design space.
        rng: the optimizer's generator; proposals draw from it.
    """

    def __init__(self, space: DesignSpace, rng: np.random.Generator) -> None:
        self.space = space
        self.rng = rng
        self.proposed = DesignSet(space)
        self.results: dict[str, Evaluated] = {}
        self.exhausted = False
        """True once :meth:`fresh_random` found no new design (reset when it finds one)."""

    def __len__(self) -> int:
        return len(self.results)

    def is_new(self, design: np.ndarray) -> bool:
        """True when ``design`` was never proposed in this run."""
        return design not in self.proposed

    def mark_proposed(self, design: np.ndarray) -> None:
        """Remember that ``design`` has been proposed."""
        self.proposed.add(design)

    def record(self, result: Result) -> Evaluated | None:
        """Store a told result (the first one told wins for a repeated design) and return it.

        Returns ``None`` for a candidate the harness refused without evaluating it
        (``info["rejected"]``, e.g. beyond the budget): it stays proposed but has no result.
        """
        code = self.space.encode(result.design)
        self.proposed.codes.add(code)
        if result.info.get("rejected"):
            return self.results.get(code)
        if code not in self.results:
            self.results[code] = Evaluated(
                np.asarray(result.design, dtype=np.int64), float(result.fitness), bool(result.valid)
            )
        return self.results[code]

    def fitness_of(self, design: np.ndarray) -> float | None:
        """The told fitness of ``design``, or ``None`` when it has no result yet."""
        entry = self.results.get(self.space.encode(design))
        return None if entry is None else entry.fitness

    def fresh_random(self) -> np.ndarray:
        """A random valid design never proposed before (not yet marked as proposed).

        :data:`QUICK_SAMPLE_TRIES` single draws are tried, then a batch of
        :data:`FRESH_SAMPLE_TRIES`. When none is new (a small design space used up), a design
        proposed before is returned: the harness answers it from the run's records for free,
        and its stall limit ends a run that finds nothing new. From then on (:attr:`exhausted`)
        only the quick draws are tried, until one finds a new design.
        """
        for _ in range(QUICK_SAMPLE_TRIES):
            design = self.space.sample(self.rng, 1)[0]
            if design not in self.proposed:
                self.exhausted = False
                return design
        if not self.exhausted:
            for candidate in self.space.sample(self.rng, FRESH_SAMPLE_TRIES):
                if candidate not in self.proposed:
                    return candidate
            self.exhausted = True
        return design

    def fresh_mutants(self, parents: np.ndarray, count: int, rate: float) -> np.ndarray:
        """Up to ``count`` distinct valid new designs, one mutation attempt each, cycling over ``parents``.

        Each attempt redraws every cell of a copy of its parent with probability ``rate`` from
        Evolution Gym's weights (as :meth:`DesignSpace.mutate` does, vectorised over the whole
        batch); attempts that are invalid, equal to their parent, already proposed or repeated
        within the batch are dropped. Nothing is marked as proposed.

        Args:
            parents: designs ``(p, rows, cols)``, ``p >= 1``.

        Returns:
            Designs ``(k, rows, cols)`` with ``k <= count``, in attempt order.
        """
        base = np.asarray(parents, dtype=DESIGN_DTYPE)[np.arange(count) % len(parents)]
        redraw = self.rng.random(base.shape) < rate
        fresh = self.rng.choice(len(MATERIALS), size=base.shape, p=_MATERIAL_PROBABILITIES)
        children = np.where(redraw, fresh, base)
        changed = (children != base).reshape(count, -1).any(axis=1)
        kept: dict[str, np.ndarray] = {}
        for child in children[changed]:
            code = self.space.encode(child)
            if code not in self.proposed.codes and code not in kept and self.space.validate(child) is None:
                kept[code] = child
        return np.asarray(list(kept.values()), dtype=DESIGN_DTYPE).reshape(-1, *self.space.shape)

    def fresh_child(self, parent: np.ndarray, rate: float) -> np.ndarray:
        """A valid mutated copy of ``parent`` never proposed before, else a fresh random design.

        The child is not marked as proposed; call :meth:`mark_proposed` when it is asked.
        """
        child = self.space.mutate(parent, self.rng, rate, exclude=self.proposed.codes)
        return self.fresh_random() if child is None else child
