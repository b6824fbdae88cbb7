"""MorphVAE (Song et al., AAAI 2024): a task-conditional VAE trained by continuous natural selection.

One model serves every task of the run (``multitask = True``). Each generation:

1. **ask** - for every task, query the model for ``population`` (P) valid designs unique within
   the generation (Algorithm 2, step 1; see :mod:`._morphvae_rebalance` for the bounded query
   loop, rebalancing and fallbacks). As in the released code (MorphVAE.py, line 147: the
   hashes are reset per task and generation) a design of an earlier generation may be proposed
   again; the harness answers it free from the run's records (``novelty = "generation"``).
   The default, ``novelty = "run"`` (ours), rejects every design already told back for the
   task: under sharp selection the model reproduces its best designs so exactly that most
   released-rule proposals repeat, and a run needs several times its planned generations. Generation 0 uses the untrained model
   and no exploration quota (the released code enforces none there). Candidates come task by
   task, in ``self.tasks`` order; how each task's population was found (model samples,
   random fills, fallback queries and the designs they gave) is recorded per generation and
   task in the run's diagnostics (:meth:`Optimizer.record`) and in :attr:`MorphVAE.log`.
2. the harness evaluates them (step 2).
3. **tell** - valid results enter their task's morphology pool with their raw fitness, one entry
   per proposal (a design proposed again is a second entry, as every generation's P designs
   enter the released code's pool: MorphVAE.py, lines 311-346); invalid ones are only
   remembered, never trained on. Then ``m_t`` Adam steps are taken, each on
   ``n_t`` designs per task drawn with replacement from the task's pool with probability
   ``softmax(tau * score)`` (see "Selection" below) and concatenated over tasks (step 3). The model is never
   re-initialised.

Two registered variants of the one implementation: ``morphvae-h`` (tau 1.5, no rebalancing) and
``morphvae-b`` (tau 0.7, exploration-exploitation rebalancing with s = 0.75 and an exploration
share falling linearly from 50 % to 0). Every hyperparameter of Algorithm 2 is a parameter
(defaults are the paper's values, or the released code's where the paper is silent); both
variants accept all of them, only the defaults of ``tau`` and ``rebalance`` differ.

Budget: the schedules of ``m_t`` and the exploration share run over T generations. T is the
``generations`` parameter, or when that is 0 (the default) ``ceil(budget / population)``, where
``budget`` is the per-task budget the harness passes in (the paper: 1000 / 25 = 40).
Generations beyond T keep the final values.

Single-task ablation: with one task (``bench run --task Walker-v0 --optimizer morphvae-h``) the
same class trains a model on that task's pool alone (the embedding has one input), which is the
no-sharing baseline against which the multitask run shows what sharing buys.

Selection: ``softmax(tau x score)`` over a task's pool. The paper's score is the raw fitness
(``selection = "raw"``, exact on the paper preset), so its pressure depends on the fitness
scale: tau 1.5 was chosen for Evolution Gym's rewards (about 0 to 10), and on ``sine``'s
(spread about 0.8, Climber-v0's 0.03) it hardly selects at all. The scale-free rules select
alike on any scale (docs/fidelity.md, "Selection pressure and fitness scale"): ``rank`` scores
each design by the normal quantile of its rank in the pool, ``standardised`` by its z-score,
both scaled to ``selection_spread``, the paper preset's measured fitness spread, so that tau
selects as strongly as the paper's tau does on the paper's fitness. The default is ``rank``
(ours, chosen by measurement: docs/fidelity.md); ``--param selection=raw --param
novelty=generation`` is the paper's and the released code's rule.

Known behaviour: the hidden weights and biases start at N(0, 0.001^2) (the released code's
``normal_(0, 0.001)``; reading 0.001 as a variance gives 0.032, settable). So small, they make
the decoder ignore the latent at first; it then fits the per-cell mixture of every task's
selected designs, and only as the latent path grows do the tasks separate.

Diagnostics (``Optimizer.record``, kept per generation in the run's store): per task, the
proposal counts (model samples, fallbacks), the per-cell entropy of the proposals, their mean
Hamming distance to the task's best design, the selection weights' effective sample size (as a
share of the pool) and the pool size; for the run, the mean training KL and reconstruction loss
per design and the mean distance between the tasks' prior means. Recording draws no random
numbers, so it leaves every proposal unchanged.

Determinism: all randomness comes from a ``numpy.random.Generator`` and a ``torch.Generator``
seeded with the run seed, and torch runs on one thread inside ``ask`` and ``tell``, so the same
seed and the same told results give bit-identical asks (the harness's resume replays them).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np
import torch

from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import DesignSpace
from morphbench.optimizers._generative_diagnostics import (
    cell_entropy,
    effective_sample_size_share,
    mean_hamming,
    mean_pairwise_distance,
)
from morphbench.optimizers._morphvae_common import TaskRecords, one_hot_designs
from morphbench.optimizers._morphvae_model import MorphVAEModel
from morphbench.optimizers._morphvae_rebalance import Proposal, propose_population
from morphbench.optimizers._morphvae_schedule import (
    batch_size,
    exploration_quota,
    RANK,
    REFERENCE_SPREAD,
    SELECTIONS,
    selection_probabilities,
    updates_per_generation,
)
from morphbench.params import Param
from morphbench.threads import single_threaded_torch

TORCH_SEED_OFFSET = 0x5EED
"""Added to the run seed for the torch generator, so numpy and torch streams differ."""
DEFAULT_SELECTION = RANK
"""The default ``selection`` (ours): normal scores of the fitness ranks, the rule that selected as
the paper's does on the paper preset's spread on every task measured, blind to outliers, and
searched best on ``sine`` (docs/fidelity.md, "Selection pressure and fitness scale"). ``raw`` is
the paper's rule."""
NOVELTY = ("generation", "run")
"""Choices of the ``novelty`` parameter: the released code's (within a generation) first."""
DEFAULT_NOVELTY = "run"
"""The default ``novelty`` (ours): no design told back earlier in the run is proposed again."""


def _parameters(tau: float, rebalance: bool) -> dict[str, Param]:
    return {
        "population": Param(25, "P: designs proposed per task per generation", 1, 10_000),
        "budget": Param(1000, "evaluations per task; the harness sets it to the run's budget", 1, 100_000_000),
        "generations": Param(
            0, "T: generations the schedules run over; 0 means ceil(budget / population), 40 in the paper", 0, 100_000
        ),
        "tau": Param(tau, "selection temperature: p_i = softmax(tau * score) in a task's pool", 0.0, 1e6),
        "selection": Param(
            DEFAULT_SELECTION,
            "the score: raw fitness (the paper's), or scale-free: fitness standardised over the pool, or normal"
            " scores of its ranks, both scaled to selection_spread",
            choices=SELECTIONS,
        ),
        "selection_spread": Param(
            REFERENCE_SPREAD,
            "standard deviation of the scale-free scores: the paper preset's fitness spread, so tau means the paper's",
            1e-6, 1e6,
        ),
        "rebalance": Param(rebalance, "use exploration-exploitation rebalancing when proposing designs"),
        "similarity_threshold": Param(
            0.75, "s: a sample is exploration if its fraction of equal cells to every pooled design is below s", 0.0, 1.0
        ),
        "exploration_share": Param(
            0.5, "share of exploration samples in generation 0, falling linearly to 0 at generation T-1", 0.0, 1.0
        ),
        "max_queries": Param(16, "model queries of P samples per task per generation before the fallbacks", 1, 10_000),
        "fallback_queries": Param(
            1000, "further model queries filling an unmet exploitation quota before random designs do", 0, 1_000_000
        ),
        "novelty": Param(
            DEFAULT_NOVELTY, "designs refused as repeats: those chosen earlier in the generation, or every one told back in the run",
            choices=NOVELTY,
        ),
        "updates_first": Param(50, "m_0: Adam steps after generation 0", 0, 1_000_000),
        "updates_last": Param(250, "m_{T-1}: Adam steps after the last planned generation", 0, 1_000_000),
        "batch_fraction": Param(0.5, "n_t = min(floor(batch_fraction * |pool|), batch_cap) designs per task per step", 0.0, 1.0),
        "batch_cap": Param(50, "upper bound of n_t, designs per task per step", 1, 100_000),
        "learning_rate": Param(1e-4, "Adam learning rate", 0.0, 1.0),
        "adam_beta1": Param(0.95, "Adam beta1", 0.0, 1.0),
        "adam_beta2": Param(0.999, "Adam beta2", 0.0, 1.0),
        "kl_weight": Param(1.0, "beta: weight of the KL term in the negative ELBO", 0.0, 1e6),
        "latent_size": Param(128, "dimension of the latent h", 1, 4096),
        "hidden_size": Param(128, "units of every hidden layer", 1, 4096),
        "hidden_layers": Param(3, "Linear+ReLU layers of each MLP (prior, decoder, posterior)", 1, 16),
        "embed_size": Param(128, "size of the task embedding", 1, 4096),
        "init_std": Param(0.001, "standard deviation of the hidden layers' weights and biases at initialisation", 0.0, 1.0),
    }


@dataclass
class GenerationLog:
    """What one generation did, per task and overall (kept in :attr:`MorphVAE.log`).

    Attributes:
        generation: t, counted from 0.
        exploration_quota: exploration designs wanted per task.
        proposals: per task, the counts of :class:`Proposal` (designs excluded).
        updates: Adam steps taken in this generation's tell.
        batch_sizes: per task, n_t of those steps.
        mean_loss: mean negative ELBO per design over those steps (NaN when none were taken).
    """

    generation: int
    exploration_quota: int
    proposals: dict[str, dict[str, int]]
    updates: int = 0
    batch_sizes: dict[str, int] | None = None
    mean_loss: float = float("nan")


class MorphVAE(Optimizer):
    """MorphVAE behind the ask/tell API; use the registered variants :class:`MorphVAEH` and
    :class:`MorphVAEB`. See the module docstring for the algorithm.

    Args:
        space: the run's design space (any shape).
        tasks: every task of the run (one or more).
        seed: the run seed.
        **params: see :attr:`parameters`.

    Attributes:
        model: the :class:`MorphVAEModel`.
        planned_generations: T, the length of the schedules.
        records: the per-task seen designs and morphology pools.
        generation: index of the next generation to propose.
        log: one :class:`GenerationLog` per generation.
    """

    multitask: ClassVar[bool] = True
    parameters: ClassVar[Mapping[str, Param]] = _parameters(tau=1.5, rebalance=False)

    def __init__(self, space: DesignSpace, tasks: list[str], seed: int, **params: Any) -> None:
        super().__init__(space, tasks, seed, **params)
        p = self.params
        self.rng = np.random.default_rng(self.seed)
        self.torch_generator = torch.Generator().manual_seed(self.seed + TORCH_SEED_OFFSET)
        with single_threaded_torch():
            self.model = MorphVAEModel(
                num_tasks=len(self.tasks),
                num_cells=space.n_cells,
                generator=self.torch_generator,
                latent_size=p["latent_size"],
                hidden_size=p["hidden_size"],
                hidden_layers=p["hidden_layers"],
                embed_size=p["embed_size"],
                init_std=p["init_std"],
            )
        self.adam = torch.optim.Adam(
            self.model.parameters(), lr=p["learning_rate"], betas=(p["adam_beta1"], p["adam_beta2"]), fused=True
        )
        self.planned_generations: int = p["generations"] or math.ceil(p["budget"] / p["population"])
        self.records = TaskRecords(space, self.tasks)
        self.generation = 0
        self.log: list[GenerationLog] = []
        self._awaiting_tell = False

    def _exploration_quota(self) -> int:
        if not self.params["rebalance"] or self.generation == 0:
            return 0
        return exploration_quota(
            self.generation, self.planned_generations, self.params["population"], self.params["exploration_share"]
        )

    def _sampler(self, task_index: int) -> Callable[[int], np.ndarray]:
        """``sample(k)``: k designs ``(k, rows, cols)`` from the model for one task."""

        def sample(count: int) -> np.ndarray:
            ids = torch.full((count,), task_index, dtype=torch.long)
            return self.model.sample(ids, self.torch_generator).reshape(count, *self.space.shape)

        return sample

    def ask(self) -> list[Candidate]:
        """One generation: ``population`` valid designs new to each task, task by task."""
        if self._awaiting_tell:
            raise RuntimeError(f"{self.name}: ask() called again before tell() of the previous generation")
        p = self.params
        quota = self._exploration_quota()
        candidates: list[Candidate] = []
        counts: dict[str, dict[str, int]] = {}
        with single_threaded_torch():
            self.model.eval()
            for index, task in enumerate(self.tasks):
                proposal: Proposal = propose_population(
                    self.space,
                    self._sampler(index),
                    population=p["population"],
                    explore_quota=quota,
                    pool=self.records.pool_array(task),
                    threshold=p["similarity_threshold"],
                    exclude=set(self.records.seen[task].codes) if p["novelty"] == "run" else set(),
                    max_queries=p["max_queries"],
                    fallback_queries=p["fallback_queries"],
                    rng=self.rng,
                )
                candidates += [Candidate(task, design) for design in proposal.designs]
                counts[task] = {k: v for k, v in asdict(proposal).items() if k != "designs"}
                self.record(counts[task] | self._proposal_diagnostics(task, proposal.designs), task=task)
            self.record({"prior_mean_distance": self._prior_distance()})
        if not candidates:
            candidates = self._repeat_best()
        self.log.append(GenerationLog(self.generation, quota, counts))
        self._awaiting_tell = True
        return candidates

    def _proposal_diagnostics(self, task: str, designs: list[np.ndarray]) -> dict[str, float | None]:
        """Per-cell entropy (nats) of a task's proposals and their mean Hamming distance to its best design."""
        if not designs:
            return {"sample_entropy": None, "hamming_to_best": None}
        stacked = np.stack(designs)
        best = None
        if self.records.pool_size(task):
            best = self.records.pool_designs[task][int(np.argmax(self.records.pool_fitness[task]))]
        return {
            "sample_entropy": cell_entropy(stacked),
            "hamming_to_best": None if best is None else mean_hamming(stacked, best),
        }

    def _prior_distance(self) -> float:
        """Mean distance between the tasks' prior means: how far the model tells the tasks apart."""
        with torch.no_grad():
            means, _ = self.model.prior(torch.arange(len(self.tasks)))
        return mean_pairwise_distance(means.numpy())

    def _repeat_best(self) -> list[Candidate]:
        """The best pooled design of each task: asked only when no new valid design exists.

        The harness answers repeats from the run's records for free, and its stall limit ends a
        run that proposes nothing new.
        """
        best = [
            Candidate(task, self.records.pool_designs[task][int(np.argmax(self.records.pool_fitness[task]))])
            for task in self.tasks
            if self.records.pool_size(task)
        ]
        if not best:
            raise RuntimeError(f"{self.name}: the design space {self.space.shape} has no valid design to propose")
        return best

    def tell(self, results: list[Result]) -> None:
        """Add the results to the pools, then take this generation's ``m_t`` Adam steps."""
        for result in results:
            self.records.add(result, repeats=self.params["novelty"] == "generation")
        with single_threaded_torch():
            self._train()
        self._awaiting_tell = False
        self.generation += 1

    def _train(self) -> None:
        p = self.params
        steps = updates_per_generation(self.generation, self.planned_generations, p["updates_first"], p["updates_last"])
        pools: list[torch.Tensor] = []
        draws: list[np.ndarray] = []
        task_ids: list[np.ndarray] = []
        sizes: dict[str, int] = {}
        offset = 0
        for index, task in enumerate(self.tasks):
            size = self.records.pool_size(task)
            n = batch_size(size, p["batch_fraction"], p["batch_cap"])
            sizes[task] = n
            if n == 0:
                continue
            probabilities = selection_probabilities(
                np.asarray(self.records.pool_fitness[task]), p["tau"], p["selection"], p["selection_spread"]
            )
            self.record({"selection_ess_share": effective_sample_size_share(probabilities), "pool_size": size}, task=task)
            draws.append(offset + self.rng.choice(size, size=(steps, n), replace=True, p=probabilities))
            pools.append(one_hot_designs(self.records.pool_array(task)))
            task_ids.append(np.full(n, index))
            offset += size
        log = self.log[-1] if self.log and self.log[-1].generation == self.generation else None
        if log is not None:
            log.batch_sizes = sizes
        if not draws or steps == 0:
            return
        pool = torch.cat(pools)
        batch_indices = torch.as_tensor(np.concatenate(draws, axis=1))
        batch_tasks = torch.as_tensor(np.concatenate(task_ids))
        self.model.train()
        total = kl = reconstruction = 0.0
        for step in range(steps):
            terms = self.model.negative_elbo(
                pool[batch_indices[step]], batch_tasks, self.torch_generator, p["kl_weight"]
            )
            self.adam.zero_grad(set_to_none=True)
            terms.loss.backward()
            self.adam.step()
            total += float(terms.loss.detach())
            kl += float(terms.kl.detach())
            reconstruction += float(terms.reconstruction.detach())
        designs = steps * len(batch_tasks)
        self.record({"train_kl": kl / designs, "train_reconstruction": reconstruction / designs, "train_updates": steps})
        if log is not None:
            log.updates = steps
            log.mean_loss = total / (steps * len(batch_tasks))


class MorphVAEH(MorphVAE):
    """MorphVAE-H (high performance): tau = 1.5, no exploration-exploitation rebalancing; rank selection."""

    name: ClassVar[str] = "morphvae-h"
    parameters: ClassVar[Mapping[str, Param]] = _parameters(tau=1.5, rebalance=False)


class MorphVAEB(MorphVAE):
    """MorphVAE-B (biodiversity): tau = 0.7 with exploration-exploitation rebalancing (s = 0.75); rank selection."""

    name: ClassVar[str] = "morphvae-b"
    parameters: ClassVar[Mapping[str, Param]] = _parameters(tau=0.7, rebalance=True)
