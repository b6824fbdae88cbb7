"""roboGAN: 50 evaluations per generation in 4 GA rounds, elitist survival of the best half,
mutation offspring, a generator pulled towards the positives, determinism and resume."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from morphbench.api import Result
from morphbench.design import DesignSpace
from morphbench.optimizers._robogan_model import Discriminator, Generator
from morphbench.optimizers.robogan import RoboGAN
from morphbench.registry import OPTIMIZERS
from morphbench.synthetic import MATCH
from tests.optimizers._harness import (
    assert_only_valid_new_designs,
    resumed_equals_uninterrupted,
    run,
)

SPACE = DesignSpace()
SMALL = {"hidden_size": 32, "noise_size": 8, "embed_size": 8}
TASKS = ["Match-v0", "Trap-v0"]


def test_robogan_is_registered_with_the_papers_setting() -> None:
    assert OPTIMIZERS.get("robogan") is RoboGAN and RoboGAN.multitask
    defaults = {k: RoboGAN.parameters[k].default for k in ("population", "ga_steps", "survival_rate")}
    assert defaults == {"population": 20, "ga_steps": 4, "survival_rate": 0.5}


def test_networks_have_the_documented_shapes() -> None:
    g = torch.Generator().manual_seed(0)
    generator, discriminator = Generator(3, 12, g, 8, 4, 16, 2), Discriminator(3, 12, g, 16, 2)
    tasks = torch.tensor([0, 1, 2, 1])
    assert generator.logits(tasks, g).shape == (4, 12, 5)
    samples = generator.sample(tasks, g)
    assert samples.shape == (4, 12) and samples.min() >= 0 and samples.max() <= 4
    relaxed = generator.relaxed_sample(tasks, g, temperature=1.0)
    assert relaxed.shape == (4, 60)
    assert torch.allclose(relaxed.detach().reshape(4, 12, 5).sum(-1), torch.ones(4, 12))  # hard one-hots
    assert set(relaxed.detach().round().unique().tolist()) == {0.0, 1.0}
    assert discriminator(relaxed, tasks).shape == (4,)
    discriminator(relaxed, tasks).sum().backward()
    assert generator.body[0].weight.grad is not None  # straight-through gradient reaches G


def test_a_generation_is_50_evaluations_in_four_rounds_of_valid_new_designs(tmp_path: Path) -> None:
    done = run("robogan", TASKS, 0, 100, tmp_path / "s.sqlite", **SMALL)
    per_task = [sum(task == "Match-v0" for task, _ in batch) for batch in done.asked_codes()]
    assert per_task == [20, 10, 10, 10, 20, 10, 10, 10]
    assert done.summary.evaluations == {"Match-v0": 100, "Trap-v0": 100}
    assert done.optimizer.generation == 2 and done.optimizer.step == 0
    assert_only_valid_new_designs(done)
    assert all(np.isfinite(log.discriminator_loss) and np.isfinite(log.generator_loss) for log in done.optimizer.log)


@pytest.mark.slow
def test_a_budget_of_1000_is_20_generations(tmp_path: Path) -> None:
    done = run("robogan", ["Match-v0"], 0, 1000, tmp_path / "s.sqlite", **SMALL)
    assert done.summary.status == "finished" and done.optimizer.generation == 20


def test_survivors_are_the_best_half_and_offspring_are_their_mutants() -> None:
    optimizer = RoboGAN(SPACE, ["A"], seed=1, mutation_rate=0.04, **SMALL)
    proposals = optimizer.ask()
    fitness = np.arange(len(proposals), dtype=float)[::-1] % 7
    optimizer.tell([Result("A", c.design, f, True) for c, f in zip(proposals, fitness)])
    best = sorted(range(20), key=lambda i: (-fitness[i], i))[:10]
    assert [SPACE.encode(m.design) for m in optimizer.survivors["A"]] == [SPACE.encode(proposals[i].design) for i in best]
    offspring = optimizer.ask()
    assert len(offspring) == 10
    parents = np.stack([m.design for m in optimizer.survivors["A"]])
    for child in offspring:
        assert (parents != child.design).reshape(10, -1).sum(axis=1).min() <= 5
    optimizer.tell([Result("A", c.design, 100.0 + i, True) for i, c in enumerate(offspring)])
    assert [m.fitness for m in optimizer.survivors["A"]] == [109.0 - i for i in range(10)]  # elitist over the union


def test_invalid_failed_and_rejected_results_are_never_positives() -> None:
    optimizer = RoboGAN(SPACE, ["A"], seed=2, ga_steps=1, **SMALL)
    proposals = optimizer.ask()
    results = [Result("A", c.design, 1e9, False) for c in proposals[:5]]
    results += [Result("A", c.design, 1e9, True, {"error": "crashed"}) for c in proposals[5:8]]
    results += [Result("A", c.design, -1.0, False, {"rejected": "budget"}) for c in proposals[8:10]]
    results += [Result("A", c.design, float(i), True) for i, c in enumerate(proposals[10:])]
    optimizer.tell(results)
    assert optimizer.log[0].positive_fitness["A"] == pytest.approx(np.mean(range(10)))
    assert proposals[8].design not in optimizer.records.seen["A"]


def test_training_pulls_the_generator_towards_the_positives(tmp_path: Path) -> None:
    probe = torch.zeros(300, dtype=torch.long)

    def mean_fitness(optimizer: RoboGAN) -> float:
        samples = optimizer.generator.sample(probe, torch.Generator().manual_seed(0))
        return float(np.mean([MATCH.fitness(s.reshape(SPACE.shape), 0)[0] for s in samples]))

    before = mean_fitness(RoboGAN(SPACE, ["Match-v0"], seed=0))
    done = run("robogan", ["Match-v0"], 0, 250, tmp_path / "s.sqlite")
    assert mean_fitness(done.optimizer) > before + 2.0


def test_same_seed_and_results_give_identical_asks_and_another_seed_differs(tmp_path: Path) -> None:
    def asks(seed: int, name: str) -> list:
        torch.manual_seed(seed + 7)  # the global RNG must not matter
        return run("robogan", TASKS, seed, 60, tmp_path / name, **SMALL).asked_codes()

    first = asks(5, "a.sqlite")
    assert first == asks(5, "b.sqlite")
    assert first != asks(6, "c.sqlite")


def test_interrupted_and_resumed_run_equals_the_uninterrupted_one(tmp_path: Path) -> None:
    assert resumed_equals_uninterrupted("robogan", TASKS, 100, [75], tmp_path, **SMALL)


def test_one_task_and_any_design_shape_work(tmp_path: Path) -> None:
    done = run("robogan", ["Match-v0"], 0, 30, tmp_path / "s.sqlite", shape=(2, 9), population=6, **SMALL)
    assert done.summary.evaluations == {"Match-v0": 30} and done.optimizer.generation >= 2
