"""AIEA: an evolutionary algorithm assisted by action inheritance (Liu et al. 2023).

After the code of repository ShuleiLiu/evogym-aiea, ``examples/SAEA/AIEA.py`` (``run_aiea``),
called by ``examples/run_aiea.py`` with a population of 20. Generation 0 evaluates
``population`` distinct random designs. Every later generation

1. draws ``offspring`` children by binary tournament among the parents and mutation (per-cell
   rate ``rate``), and ``local`` mutants of the local-search centre, all valid and never
   evaluated (``variation``, ``local_search``);
2. screens every child with the action-inheritance surrogate (``get_off_fits``): its surrogate
   parent is the evaluated design sharing the most cells with it (``get_similar_id``); the
   parent's recorded actions are replayed open loop on the child, an actuator's column kept
   where the parent has an actuator of the same type in the same cell and drawn uniformly from
   [``fill_low``, ``fill_high``] (the source's range, shifted to our action units) at every
   step otherwise (``integration``,
   ``evaluate_by_transfered_action``); the summed reward is the child's approximate fitness.
   An error estimate of the parent (``error_evaluate``, once per parent) replaces each of the
   parent's action columns in turn by uniform noise, replays the parent, and averages
   ``parent fitness - reward`` over the replays scoring above ``error_share`` x the parent's
   fitness; approximate fitness + error is the corrected fitness;
3. selects the children whose approximate fitness reaches the parent's fitness or whose
   corrected fitness exceeds it, at most ``survivors = max(min_evaluated, ceil(population x
   survival x (budget - used - 1) / (budget - 1)))`` of them (the best corrected ones); when
   fewer than ``min_evaluated`` pass, the best ``survivors`` corrected children of each of the
   two groups are added, half fully inherited and half not (``sel_best``);
4. evaluates the selected children; the next local-search centre is the best evaluated design
   not yet used as one, and the parents are the best ``population`` evaluated designs except it
   (``maintain_pop``).

The replays are surrogate rollouts through the harness (:mod:`morphbench.rollouts`): never
charged to the budget, every simulator step recorded with the run. The parents' actions are the
``actions.npz`` artifacts of their evaluations (the protocol's ``keep_actions``, which this
optimizer asks for). On a task without an environment (the synthetic tasks), or when no
evaluated design kept actions, a child's approximate fitness is the told fitness of its most
similar evaluated design (fitness inheritance) and its error estimate is 0, so every child
passes and the ``survivors`` children nearest the best designs are evaluated. docs/aiea_rfea.md
lists every departure from the source, with file and line.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import ACTUATORS, DesignSet, DesignSpace
from morphbench.params import Param, ParameterError
from morphbench.rollouts import ACTIONS_ARTIFACT, KEEP_ACTIONS, decode_actions

EVOGYM_ACTION_SHIFT = 1.0
"""Evolution Gym's benchmark environments add 1 to every action before clipping it to [0.6, 1.6]
(evogym/envs/base.py:368-373, 41): the source's actions are in units 1 below ours."""
FILL_LOW = round(-1.6 + EVOGYM_ACTION_SHIFT, 9)
"""The source's noise U(-1.6, 1.6) (AIEA.py:92, 204) in our action units: U(-0.6, 2.6), which our
environments clip to [0.6, 1.6] as Evolution Gym's do."""
FILL_HIGH = round(1.6 + EVOGYM_ACTION_SHIFT, 9)
TOURNAMENT_TRIES = 20
"""Binary tournaments tried per wanted child before a generation settles for fewer children
(the source retries without bound, AIEA.py:30-45)."""


@dataclass
class Evaluated:
    """An evaluated design of the run, in evaluation order.

    Attributes:
        code: the design's digits.
        design: integer array ``(rows, cols)``.
        fitness: the told fitness.
        actions: the executed actions ``(steps, n_actuators)``, or ``None`` when none were kept.
    """

    code: str
    design: np.ndarray
    fitness: float
    actions: np.ndarray | None


@dataclass(frozen=True)
class Screened:
    """The surrogate's verdict on one child.

    Attributes:
        approximate: the replayed (or inherited) fitness.
        corrected: ``approximate`` plus the surrogate parent's error estimate.
        unmatched: the child's actuators that inherited no column (0: fully inherited).
        passed: the child reaches its surrogate parent's fitness.
    """

    approximate: float
    corrected: float
    unmatched: int
    passed: bool


def inherit_columns(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """For each actuator of ``child`` (action order), the parent's action column it inherits, or -1.

    A column is inherited where the parent has an actuator of the same type in the same cell
    (AIEA.py:166-193).
    """
    parent_flat, child_flat = np.asarray(parent).reshape(-1), np.asarray(child).reshape(-1)
    parent_cells = np.flatnonzero(np.isin(parent_flat, ACTUATORS))
    child_cells = np.flatnonzero(np.isin(child_flat, ACTUATORS))
    column_of = np.full(parent_flat.size, -1)
    column_of[parent_cells] = np.arange(len(parent_cells))
    columns = column_of[child_cells]
    same_type = parent_flat[child_cells] == child_flat[child_cells]
    return np.where(same_type, columns, -1)


def best_of_groups(fits: np.ndarray, unmatched: np.ndarray, k: int) -> list[int]:
    """The source's ``sel_best`` (AIEA.py:283-308) as intended: ``k`` children by corrected fitness.

    With at least ``k`` fully inherited children, the best ``k // 2`` of them and the best
    ``k - k // 2`` of the others; otherwise the best ``k`` overall (fewer when fewer exist).
    """
    order = np.argsort(-fits, kind="stable")
    full = order[unmatched[order] == 0]
    if len(full) < k:
        return [int(i) for i in order[:k]]
    partial = order[unmatched[order] != 0]
    return [int(i) for i in full[: k // 2]] + [int(i) for i in partial[: k - k // 2]]


class AIEA(Optimizer):
    """Action-inheritance-assisted EA (Liu et al. 2023), after the authors' code (evogym-aiea)."""

    name: ClassVar[str] = "aiea"
    uses_rollouts: ClassVar[bool] = True
    protocol_options: ClassVar[dict[str, Any]] = {KEEP_ACTIONS: True}
    parameters: ClassVar[dict[str, Param]] = {
        "population": Param(20, "designs in generation 0 and parents kept (run_aiea.py:16)", low=2),
        "offspring": Param(20, "children by binary tournament and mutation per generation (AIEA.py:406)", low=0),
        "local": Param(20, "local-search mutants of the centre per generation (AIEA.py:413-414)", low=0),
        "rate": Param(0.1, "per-cell mutation probability (AIEA.py:41, 55)", low=0.0, high=1.0),
        "survival": Param(0.6, "survivor share at the start, falling linearly to 0 (algo_utils.py:178-181)", low=0.0, high=1.0),
        "min_evaluated": Param(4, "fewest children evaluated per generation (AIEA.py:394, 434)", low=1),
        "fill_low": Param(
            FILL_LOW, "low end of the uniform noise of uninherited or perturbed action columns, in action units"
        ),
        "fill_high": Param(
            FILL_HIGH, "high end of the uniform noise of uninherited or perturbed action columns, in action units"
        ),
        "error_share": Param(
            1 / 3, "perturbed replays count in the error when reward > this x parent fitness (AIEA.py:206)"
        ),
        "tail_extension": Param(
            0.0, "share of the replayed sequence repeated from its tail (AIEA.py:72-79 appends 0.2 but never plays it)",
            low=0.0, high=1.0,
        ),
        "budget": Param(1000, "evaluations per task (set by the harness to the run's budget)", low=2),
    }

    @classmethod
    def check_parameters(cls, params: Mapping[str, Any]) -> None:
        """Refuse a noise range whose low end lies above its high end."""
        if params["fill_low"] > params["fill_high"]:
            raise ParameterError(
                f"aiea: parameter 'fill_low' ({params['fill_low']}) must not exceed 'fill_high' ({params['fill_high']})"
            )

    def __init__(self, space: DesignSpace, tasks: Sequence[str], seed: int, **params: Any) -> None:
        super().__init__(space, tasks, seed, **params)
        self.rng = np.random.default_rng(self.seed)
        self.evaluated: list[Evaluated] = []
        self.told = DesignSet(space)
        self.errors: dict[str, float] = {}
        self.centres: list[int] = []
        self.parents: list[Evaluated] = []
        self.used = 0

    # proposals ----------------------------------------------------------------------------------

    def survivor_count(self) -> int:
        """Children evaluated at most this generation: ``max(min_evaluated, ceil(population x share))``."""
        budget = self.params["budget"]
        share = self.params["survival"] * (budget - self.used - 1) / (budget - 1)
        return max(self.params["min_evaluated"], math.ceil(self.params["population"] * share))

    def _initial(self, count: int) -> list[np.ndarray]:
        designs: dict[str, np.ndarray] = {}
        for _ in range(count * TOURNAMENT_TRIES):
            if len(designs) == count:
                break
            design = self.space.sample(self.rng, 1)[0]
            designs.setdefault(self.space.encode(design), design)
        return list(designs.values())

    def _variation(self, taken: DesignSet) -> list[np.ndarray]:
        """Children of binary tournaments among the parents (AIEA.py:25-46)."""
        children: list[np.ndarray] = []
        wanted = self.params["offspring"]
        for _ in range(wanted * TOURNAMENT_TRIES):
            if len(children) == wanted:
                break
            if len(self.parents) >= 2:
                first, second = self.rng.choice(len(self.parents), 2, replace=False)
                a, b = self.parents[first], self.parents[second]
                winner = a if a.fitness > b.fitness else b
            else:
                winner = self.parents[0]
            child = self.space.mutate(winner.design, self.rng, self.params["rate"], exclude=taken.codes)
            if child is not None:
                taken.add(child)
                children.append(child)
        return children

    def _local_search(self, taken: DesignSet) -> list[np.ndarray]:
        """Distinct new mutants of the local-search centre (AIEA.py:49-62)."""
        centre = self.evaluated[self.centres[-1]].design
        children: list[np.ndarray] = []
        wanted = self.params["local"]
        for _ in range(wanted * TOURNAMENT_TRIES):
            if len(children) == wanted:
                break
            child = self.space.mutate(centre, self.rng, self.params["rate"], exclude=taken.codes)
            if child is not None:
                taken.add(child)
                children.append(child)
        return children

    # the surrogate ------------------------------------------------------------------------------

    def _can_replay(self) -> bool:
        return self.rollouts is not None and self.rollouts.can_roll_out(self.task)

    def _surrogate_parent(self, child: np.ndarray, replay: bool) -> Evaluated:
        """The evaluated design sharing the most cells with ``child``, first in evaluation order on ties.

        When replaying, only designs that kept their actions are candidates (AIEA.py:123-129).
        """
        pool = [e for e in self.evaluated if e.actions is not None] if replay else self.evaluated
        shared = (np.stack([e.design for e in pool]) == child[None]).reshape(len(pool), -1).sum(axis=1)
        return pool[int(np.argmax(shared))]

    def _replay(self, design: np.ndarray, actions: np.ndarray) -> float:
        assert self.rollouts is not None
        extra = round(self.params["tail_extension"] * len(actions))
        sequence = np.vstack([actions, actions[len(actions) - extra:]]) if extra else actions
        return self.rollouts.rollout(self.task, design, sequence).total_reward

    def _noise(self, steps: int) -> np.ndarray:
        return self.rng.uniform(self.params["fill_low"], self.params["fill_high"], size=steps)

    def _error(self, parent: Evaluated) -> float:
        """The parent's error estimate, computed once per parent (AIEA.py:196-212, 232-238)."""
        if parent.code not in self.errors:
            assert parent.actions is not None
            gaps = []
            for column in range(parent.actions.shape[1]):
                perturbed = parent.actions.copy()
                perturbed[:, column] = self._noise(len(perturbed))
                reward = self._replay(parent.design, perturbed)
                if reward > parent.fitness * self.params["error_share"]:
                    gaps.append(parent.fitness - reward)
            self.errors[parent.code] = float(np.mean(gaps)) if gaps else 0.0
        return self.errors[parent.code]

    def screen(self, child: np.ndarray, replay: bool) -> Screened:
        """The surrogate's approximate and corrected fitness of ``child`` (AIEA.py:214-249).

        ``replay`` False screens by fitness inheritance (no rollouts).
        """
        parent = self._surrogate_parent(child, replay)
        if not replay:
            return Screened(parent.fitness, parent.fitness, 0, True)
        assert parent.actions is not None
        columns = inherit_columns(parent.design, child)
        actions = np.empty((len(parent.actions), len(columns)), dtype=np.float32)
        for index, column in enumerate(columns):
            actions[:, index] = parent.actions[:, column] if column >= 0 else self._noise(len(actions))
        approximate = self._replay(child, actions)
        corrected = approximate + self._error(parent)
        passed = approximate >= parent.fitness or corrected > parent.fitness
        return Screened(approximate, corrected, int((columns < 0).sum()), passed)

    def _select(self, screened: list[Screened], variation: int) -> list[int]:
        """Indices of the children to evaluate (AIEA.py:424-438)."""
        survivors = self.survivor_count()
        fits = np.asarray([s.corrected for s in screened])
        unmatched = np.asarray([s.unmatched for s in screened])
        chosen = [i for i, s in enumerate(screened) if s.passed]
        if len(chosen) > survivors:
            chosen = sorted(chosen, key=lambda i: -fits[i])[:survivors]
        if len(chosen) < self.params["min_evaluated"]:
            chosen += best_of_groups(fits[:variation], unmatched[:variation], survivors)
            local = best_of_groups(fits[variation:], unmatched[variation:], survivors)
            chosen += [variation + i for i in local]
        chosen = sorted(set(chosen))
        remaining = self.params["budget"] - self.used
        if len(chosen) > remaining:
            chosen = sorted(sorted(chosen, key=lambda i: -fits[i])[:remaining])
        return chosen

    # ask / tell ---------------------------------------------------------------------------------

    def ask(self) -> list[Candidate]:
        """Generation 0: distinct random designs; later: the children the surrogate selects.

        When no new child can be found (a used-up design space), the best design is proposed
        again: the harness answers it from the records and stops the run at its stall limit.
        """
        remaining = max(1, self.params["budget"] - self.used)
        if not self.evaluated:
            return [Candidate(self.task, d) for d in self._initial(min(self.params["population"], remaining))]
        taken = self.told.copy()
        variation = self._variation(taken)
        children = variation + self._local_search(taken)
        if not children:
            best = max(self.evaluated, key=lambda e: e.fitness)
            return [Candidate(self.task, best.design)]
        replay = self._can_replay() and any(e.actions is not None for e in self.evaluated)
        screened = [self.screen(child, replay) for child in children]
        chosen = self._select(screened, len(variation))
        self.record({
            "children": len(children),
            "passed": sum(s.passed for s in screened),
            "evaluated": len(chosen),
            "screening": "replay" if replay else "inheritance",
        })
        return [Candidate(self.task, children[i]) for i in chosen]

    def _actions(self, result: Result) -> np.ndarray | None:
        data = result.artifacts.get(ACTIONS_ARTIFACT)
        return None if data is None else decode_actions(data)

    def tell(self, results: list[Result]) -> None:
        """Add the evaluated children; pick the next local-search centre and the parents."""
        for result in results:
            if result.info.get("rejected"):
                continue
            code = self.space.encode(result.design)
            if not result.info.get("cached"):
                self.used += 1
            if code in self.told.codes:
                continue
            self.told.codes.add(code)
            actions = self._actions(result) if result.valid else None
            self.evaluated.append(Evaluated(code, np.asarray(result.design), float(result.fitness), actions))
        if not self.evaluated:
            return
        order = sorted(range(len(self.evaluated)), key=lambda i: -self.evaluated[i].fitness)
        if not self.centres:  # after generation 0 (AIEA.py:374-379)
            self.centres.append(order[0])
            self.parents = list(self.evaluated)
            return
        fresh = [i for i in order if i not in self.centres]
        if fresh:
            self.centres.append(fresh[0])
        centre = self.centres[-1]
        self.parents = [self.evaluated[i] for i in order if i != centre][: self.params["population"]]
        if not self.parents:
            self.parents = [self.evaluated[centre]]
