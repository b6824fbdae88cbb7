"""The Speciated Evolver (Medvet et al. 2021): a GA whose population is split into species by k-means.

Generation 0 is ``population`` distinct random valid designs. Then, every generation:

1. The population is clustered into ``species`` species by k-means on the one-hot cell
   features (scikit-learn, a fixed number of initialisations, random state drawn from the
   run's generator).
2. The elites are the global best and the best member of every species with at least
   ``population / species`` members; they survive into the next generation with their told
   fitness and are not evaluated again.
3. The remaining ``population - elites`` places are offspring, shared among the species in
   proportion to ``decay ** rank``, where rank 0 is the species with the best member (largest
   remainder rounding, ties to the better rank).
4. Each offspring is a mutated copy (per-cell redraw probability ``rate``, as Evolution Gym
   mutates) of a parent chosen by a tournament of ``tournament`` members of its species; every
   child is valid and never proposed before (a fresh random design when mutation finds none).

Only the offspring are asked, so a budget of 1000 gives roughly 46 generations at the defaults
(the paper's count).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from sklearn.cluster import KMeans
from threadpoolctl import threadpool_limits

from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import DesignSpace
from morphbench.optimizers._archive import DesignArchive, Evaluated, one_hot
from morphbench.params import Param, ParameterError

KMEANS_INITS = 4
"""k-means restarts per generation: the population is tiny, a few restarts find the best split."""
KMEANS_THREADS = 1
"""Threads of k-means: one is several times faster than a thread pool on 25 points."""
SEED_RANGE = 2**31 - 1
"""k-means random states are drawn from [0, SEED_RANGE)."""


def share_offspring(count: int, ranks: int, decay: float) -> list[int]:
    """Split ``count`` offspring among ``ranks`` species with weights ``decay ** rank``.

    Largest-remainder rounding keeps the total exact; equal remainders favour the better rank.

    Returns:
        Offspring per rank (index 0 is the best species); the values sum to ``count``.
    """
    weights = decay ** np.arange(ranks, dtype=float)
    quotas = count * weights / weights.sum()
    shares = np.floor(quotas).astype(int)
    remainder = quotas - shares
    order = np.argsort(-remainder, kind="stable")
    shares[order[: count - int(shares.sum())]] += 1
    return shares.tolist()


class SpeciatedEvolver(Optimizer):
    """GA with k-means species, per-species elites and offspring shared by ``decay ** rank``."""

    name: ClassVar[str] = "se"
    parameters: ClassVar[dict[str, Param]] = {
        "population": Param(25, "designs per generation, elites included", low=2),
        "species": Param(5, "k of the k-means clustering into species (at most the population)", low=1),
        "rate": Param(0.1, "per-cell mutation probability of an offspring", low=0.0, high=1.0),
        "decay": Param(0.75, "offspring share of the species ranked r is proportional to decay ** r", low=0.0, high=1.0),
        "tournament": Param(2, "members of a species drawn (with replacement) per parent selection", low=1),
        "budget": Param(1000, "evaluations per task (the harness sets the run's budget); the last generation is cut to it", low=1),
    }

    @classmethod
    def check_parameters(cls, params: Mapping[str, Any]) -> None:
        """Refuse more species than the population has members."""
        if params["species"] > params["population"]:
            raise ParameterError(
                f"se: parameter 'species' ({params['species']}) must not exceed 'population' ({params['population']})"
            )

    def __init__(self, space: DesignSpace, tasks: Sequence[str], seed: int, **params: Any) -> None:
        super().__init__(space, tasks, seed, **params)
        self.rng = np.random.default_rng(self.seed)
        self.archive = DesignArchive(space, self.rng)
        self.population: list[Evaluated] = []
        self.elites: list[Evaluated] = []
        self.generation = 0

    def ask(self) -> list[Candidate]:
        """Generation 0: distinct random designs; later: the offspring of the current species."""
        remaining = max(1, self.params["budget"] - len(self.archive))
        if not self.population:
            count = min(self.params["population"], remaining)
            designs = [self._propose(self.archive.fresh_random()) for _ in range(count)]
            self.elites = []
        else:
            labels = self._speciate()
            designs = self._offspring(labels, remaining)
        return [Candidate(self.task, design) for design in designs]

    def tell(self, results: list[Result]) -> None:
        """The next population: the elites plus the told offspring (refused candidates left out)."""
        offspring = [self.archive.record(result) for result in results]
        self.population = self.elites + [member for member in offspring if member is not None]
        self.generation += 1

    def _propose(self, design: np.ndarray) -> np.ndarray:
        self.archive.mark_proposed(design)
        return design

    def _speciate(self) -> np.ndarray:
        """Species label of every population member, from k-means on one-hot features."""
        k = min(self.params["species"], len(self.population))
        features = one_hot(np.stack([member.design for member in self.population]))
        kmeans = KMeans(n_clusters=k, n_init=KMEANS_INITS, random_state=int(self.rng.integers(SEED_RANGE)))
        with threadpool_limits(limits=KMEANS_THREADS):
            return kmeans.fit_predict(features)

    def _offspring(self, labels: np.ndarray, limit: int) -> list[np.ndarray]:
        """Choose the elites (kept in ``self.elites``) and return at most ``limit`` new offspring designs."""
        fitness = np.array([member.fitness for member in self.population])
        species = [np.flatnonzero(labels == label) for label in np.unique(labels)]
        # Members of a species in descending fitness; species ranked by their best member.
        species = [members[np.argsort(-fitness[members], kind="stable")] for members in species]
        species.sort(key=lambda members: -fitness[members[0]])
        big_enough = len(self.population) / len(species)
        elite_indices = {int(np.argmax(fitness))}
        elite_indices.update(int(members[0]) for members in species if len(members) >= big_enough)
        self.elites = [self.population[i] for i in sorted(elite_indices)]
        count = max(1, min(self.params["population"] - len(self.elites), limit))
        children: list[np.ndarray] = []
        for members, share in zip(species, share_offspring(count, len(species), self.params["decay"])):
            for _ in range(share):
                contestants = self.rng.choice(members, size=self.params["tournament"], replace=True)
                parent = self.population[int(contestants[np.argmax(fitness[contestants])])]
                children.append(self._propose(self.archive.fresh_child(parent.design, self.params["rate"])))
        return children
