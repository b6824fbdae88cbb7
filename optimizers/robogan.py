"""roboGAN (Hu et al. 2022, as the MorphVAE paper runs it): a conditional GAN whose generator is
pulled towards designs that a few GA steps find from its own proposals.

The original code is not public; this is built from the two papers' descriptions, and every
choice they leave open is named here.

One generation, per task (all tasks share one generator and one discriminator, conditioned on
the task: "multi-task like MorphVAE"):

1. **Negatives.** The generator proposes ``population`` (20) valid designs new to the task and
   unique in the generation (each cell sampled from its categorical; at most ``max_queries``
   queries, then random valid designs fill the gap). They are evaluated.
2. **GA steps** (``ga_steps`` = 4, ``survival_rate`` = 0.5). Step 1 keeps the best
   ``floor(20 * 0.5) = 10`` of the 20 proposals; each later step breeds ``20 - 10 = 10``
   offspring by Evolution Gym's mutation (``DesignSpace.mutate``, per-cell rate
   ``mutation_rate`` 0.1, a uniformly drawn survivor as parent; a child is valid and new) and
   keeps the best 10 of survivors + offspring (elitist, as Evolution Gym's GA; invalid designs
   and failed evaluations rank below every usable one; ties keep the earlier design). Evaluations per generation: ``20 + (4 - 1) * 10 = 50``, the paper's figure,
   so a budget of 1000 gives its 20 generations. Mutation only (no crossover), as in Evolution
   Gym's GA that the paper's baselines follow.
3. **Positives.** The survivors of the last step (valid, evaluated designs).
4. **Adversarial training** (``gan_steps`` = 20 iterations; neither paper gives a number. With 10
   positives per task the generator soon memorises them, and since those are already
   evaluated its proposals become duplicates that the query loop replaces by random designs
   (counted in :attr:`RoboGANLog.random_proposals`). On Match-v0, 100 iterations per generation
   made most proposals duplicates by generation 3, 20 iterations only by generation 7, with at
   least as much improvement of the generator). The discriminator learns
   positives (label 1) against the generation's negatives that are not also positives plus fresh
   generator samples (label 0); the generator learns to make the discriminator call its samples
   positive (non-saturating loss, Goodfellow et al. 2014). The generator's discrete samples pass
   gradients by straight-through Gumbel-softmax (temperature ``gumbel_temperature``). Adam with
   the DCGAN settings (lr 2e-4, betas (0.5, 0.999); Radford et al. 2016) for both networks; the
   networks are fine-tuned across generations, never re-initialised. Each generation's
   evaluated designs are used only in that generation (the sample inefficiency the MorphVAE
   paper blames for roboGAN's results).

Ask/tell organisation: a generation is ``ga_steps`` ask/tell rounds. Round 1 asks the
generator's 20 proposals per task; rounds 2..4 ask 10 offspring per task; the GAN trains in
the last round's ``tell``. Candidates come task by task, in ``self.tasks`` order.

Determinism: a ``numpy.random.Generator`` (GA, fallbacks) and a ``torch.Generator`` (networks)
seeded from the run seed; torch runs single-threaded inside ``ask`` and ``tell``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from morphbench.api import Candidate, Optimizer, Result
from morphbench.design import DesignSpace
from morphbench.optimizers._morphvae_common import (
    TaskRecords,
    collect_new_designs,
    one_hot_designs,
    random_new_designs,
)
from morphbench.optimizers._robogan_model import Discriminator, Generator
from morphbench.params import Param
from morphbench.threads import single_threaded_torch

TORCH_SEED_OFFSET = 0x6A4
"""Added to the run seed for the torch generator, so numpy and torch streams differ."""


@dataclass
class Member:
    """One evaluated design of a GA population.

    Attributes:
        design: ``(rows, cols)`` material ids.
        fitness: as told back (the penalty for invalid or failed ones).
        usable: valid and evaluated without error, so it may serve as a positive.
    """

    design: np.ndarray
    fitness: float
    usable: bool


@dataclass
class RoboGANLog:
    """One generation of :class:`RoboGAN` (kept in :attr:`RoboGAN.log`).

    Attributes:
        generation: counted from 0.
        random_proposals: per task, random fallbacks among the generator's proposals.
        positive_fitness: per task, mean fitness of the positives.
        discriminator_loss: mean discriminator loss over the training iterations.
        generator_loss: mean generator loss over the training iterations.
    """

    generation: int
    random_proposals: dict[str, int] = field(default_factory=dict)
    positive_fitness: dict[str, float] = field(default_factory=dict)
    discriminator_loss: float = float("nan")
    generator_loss: float = float("nan")


class RoboGAN(Optimizer):
    """roboGAN (Hu et al. 2022): a task-conditional GAN pulled towards GA-improved versions of its
    own proposals; see the module docstring for the algorithm.

    Args:
        space: the run's design space (any shape).
        tasks: every task of the run (one or more).
        seed: the run seed.
        **params: see :attr:`parameters`.

    Attributes:
        generator, discriminator: the networks.
        records: per-task seen designs (the pool is recorded but never trained on).
        generation: index of the current generation.
        step: GA step (ask/tell round) within the generation, 0 .. ga_steps - 1.
        log: one :class:`RoboGANLog` per generation.
    """

    name: ClassVar[str] = "robogan"
    multitask: ClassVar[bool] = True
    parameters: ClassVar[Mapping[str, Param]] = {
        "population": Param(20, "designs the generator proposes per task per generation", 2, 10_000),
        "ga_steps": Param(4, "GA selection steps per generation (the first selects among the proposals)", 1, 1_000),
        "survival_rate": Param(0.5, "share of the population kept at each GA step", 0.01, 0.99),
        "mutation_rate": Param(0.1, "per-cell probability that mutation redraws a cell", 0.0, 1.0),
        "max_queries": Param(16, "generator queries of `population` samples per task before random fallback", 1, 10_000),
        "gan_steps": Param(20, "discriminator+generator updates per generation", 0, 1_000_000),
        "learning_rate": Param(2e-4, "Adam learning rate of both networks", 0.0, 1.0),
        "adam_beta1": Param(0.5, "Adam beta1 of both networks", 0.0, 1.0),
        "adam_beta2": Param(0.999, "Adam beta2 of both networks", 0.0, 1.0),
        "gumbel_temperature": Param(1.0, "temperature of the straight-through Gumbel-softmax", 1e-3, 100.0),
        "noise_size": Param(64, "dimension of the generator's noise z", 1, 4096),
        "embed_size": Param(32, "size of the generator's task embedding", 1, 4096),
        "hidden_size": Param(128, "units per hidden layer of both networks", 1, 4096),
        "generator_layers": Param(3, "hidden layers of the generator", 1, 16),
        "discriminator_layers": Param(2, "hidden layers of the discriminator", 1, 16),
    }

    def __init__(self, space: DesignSpace, tasks: list[str], seed: int, **params: Any) -> None:
        super().__init__(space, tasks, seed, **params)
        p = self.params
        self.rng = np.random.default_rng(self.seed)
        self.torch_generator = torch.Generator().manual_seed(self.seed + TORCH_SEED_OFFSET)
        with single_threaded_torch():
            self.generator = Generator(
                len(self.tasks), space.n_cells, self.torch_generator,
                noise_size=p["noise_size"], embed_size=p["embed_size"],
                hidden_size=p["hidden_size"], hidden_layers=p["generator_layers"],
            )
            self.discriminator = Discriminator(
                len(self.tasks), space.n_cells, self.torch_generator,
                hidden_size=p["hidden_size"], hidden_layers=p["discriminator_layers"],
            )
        betas = (p["adam_beta1"], p["adam_beta2"])
        self.generator_adam = torch.optim.Adam(self.generator.parameters(), lr=p["learning_rate"], betas=betas, fused=True)
        self.discriminator_adam = torch.optim.Adam(
            self.discriminator.parameters(), lr=p["learning_rate"], betas=betas, fused=True
        )
        self.survivor_count = max(1, math.floor(p["population"] * p["survival_rate"]))
        self.records = TaskRecords(space, self.tasks)
        self.generation = 0
        self.step = 0
        self.log: list[RoboGANLog] = []
        self.proposals: dict[str, list[np.ndarray]] = {task: [] for task in self.tasks}
        self.survivors: dict[str, list[Member]] = {task: [] for task in self.tasks}
        self._awaiting_tell = False

    # ask ---------------------------------------------------------------------------------------

    def ask(self) -> list[Candidate]:
        """The generator's proposals (GA step 0) or the offspring of the survivors (later steps)."""
        if self._awaiting_tell:
            raise RuntimeError(f"{self.name}: ask() called again before tell() of the previous round")
        with single_threaded_torch():
            designs = self._propose() if self.step == 0 else self._breed()
        candidates = [Candidate(task, design) for task in self.tasks for design in designs[task]]
        if not candidates:  # nearly exhausted tiny space: repeats are free, the stall limit ends the run
            candidates = [Candidate(task, self.survivors[task][0].design) for task in self.tasks if self.survivors[task]]
        if not candidates:
            raise RuntimeError(f"{self.name}: the design space {self.space.shape} has no valid design to propose")
        self._awaiting_tell = True
        return candidates

    def _propose(self) -> dict[str, list[np.ndarray]]:
        log = RoboGANLog(self.generation)
        self.generator.eval()
        for index, task in enumerate(self.tasks):

            def sample(count: int, index: int = index) -> np.ndarray:
                ids = torch.full((count,), index, dtype=torch.long)
                return self.generator.sample(ids, self.torch_generator).reshape(count, *self.space.shape)

            designs, fallback = collect_new_designs(
                self.space, sample, self.params["population"], set(self.records.seen[task].codes),
                self.params["max_queries"], self.rng,
            )
            self.proposals[task] = designs
            log.random_proposals[task] = fallback
        self.log.append(log)
        return self.proposals

    def _breed(self) -> dict[str, list[np.ndarray]]:
        wanted = self.params["population"] - self.survivor_count
        offspring: dict[str, list[np.ndarray]] = {}
        for task in self.tasks:
            exclude = set(self.records.seen[task].codes)
            parents = self.survivors[task]
            children: list[np.ndarray] = []
            while parents and len(children) < wanted:
                child = None
                for parent_index in self.rng.permutation(len(parents)):
                    child = self.space.mutate(parents[parent_index].design, self.rng, self.params["mutation_rate"], exclude)
                    if child is not None:
                        break
                if child is None:
                    break
                exclude.add(self.space.encode(child))
                children.append(child)
            children += random_new_designs(self.space, self.rng, wanted - len(children), exclude)
            offspring[task] = children
        return offspring

    # tell --------------------------------------------------------------------------------------

    def tell(self, results: list[Result]) -> None:
        """Select the survivors of this GA step; after the last step, train the GAN."""
        evaluated: dict[str, list[Member]] = {task: [] for task in self.tasks}
        for result in results:
            self.records.add(result)
            if "rejected" in result.info:
                continue
            usable = bool(result.valid) and "error" not in result.info and math.isfinite(result.fitness)
            evaluated[result.task].append(Member(np.asarray(result.design), float(result.fitness), usable))
        for task in self.tasks:
            population = (self.survivors[task] if self.step > 0 else []) + evaluated[task]
            order = sorted(
                range(len(population)), key=lambda i: (not population[i].usable, -_rank_value(population[i].fitness), i)
            )
            self.survivors[task] = [population[i] for i in order[: self.survivor_count]]
        self.step += 1
        if self.step == self.params["ga_steps"]:
            with single_threaded_torch():
                self._train()
            self.step = 0
            self.generation += 1
        self._awaiting_tell = False

    def _train(self) -> None:
        p = self.params
        log = self.log[-1]
        positives, positive_ids, negatives, negative_ids = [], [], [], []
        for index, task in enumerate(self.tasks):
            chosen = [m for m in self.survivors[task] if m.usable]
            if not chosen:
                continue
            log.positive_fitness[task] = float(np.mean([m.fitness for m in chosen]))
            codes = {self.space.encode(m.design) for m in chosen}
            rejected = [d for d in self.proposals[task] if self.space.encode(d) not in codes]
            positives += [m.design for m in chosen]
            positive_ids += [index] * len(chosen)
            negatives += rejected
            negative_ids += [index] * len(rejected)
        if not positives or p["gan_steps"] == 0:
            return
        real = one_hot_designs(np.stack(positives))
        real_ids = torch.as_tensor(positive_ids)
        fixed_fake = one_hot_designs(np.stack(negatives)) if negatives else real[:0]
        fixed_ids = torch.as_tensor(negative_ids, dtype=torch.long)
        fresh_ids = torch.as_tensor(np.repeat(np.arange(len(self.tasks)), p["population"]))
        bce = nn.functional.binary_cross_entropy_with_logits
        d_total = g_total = 0.0
        self.generator.train()
        self.discriminator.train()
        for _ in range(p["gan_steps"]):
            fresh = self.generator.relaxed_sample(real_ids, self.torch_generator, p["gumbel_temperature"]).detach()
            fake = torch.cat([fixed_fake, fresh])
            fake_ids = torch.cat([fixed_ids, real_ids])
            real_logits = self.discriminator(real, real_ids)
            fake_logits = self.discriminator(fake, fake_ids)
            d_loss = bce(real_logits, torch.ones_like(real_logits)) + bce(fake_logits, torch.zeros_like(fake_logits))
            self.discriminator_adam.zero_grad(set_to_none=True)
            d_loss.backward()
            self.discriminator_adam.step()
            samples = self.generator.relaxed_sample(fresh_ids, self.torch_generator, p["gumbel_temperature"])
            sample_logits = self.discriminator(samples, fresh_ids)
            g_loss = bce(sample_logits, torch.ones_like(sample_logits))
            self.generator_adam.zero_grad(set_to_none=True)
            g_loss.backward()
            self.generator_adam.step()
            d_total += float(d_loss.detach())
            g_total += float(g_loss.detach())
        log.discriminator_loss = d_total / p["gan_steps"]
        log.generator_loss = g_total / p["gan_steps"]


def _rank_value(fitness: float) -> float:
    """Fitness for ranking: NaN ranks below everything."""
    return -math.inf if math.isnan(fitness) else fitness
