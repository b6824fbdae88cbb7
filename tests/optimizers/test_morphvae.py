"""MorphVAE-H and MorphVAE-B: the model, continuous natural selection, the schedules,
rebalancing, the ask/tell contract, determinism and resume, and that it beats random search."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from morphbench.api import Result
from morphbench.design import DesignSpace
from morphbench.optimizers._morphvae_common import one_hot_designs
from morphbench.optimizers._morphvae_model import (
    MorphVAEModel,
    categorical_nll,
    gaussian_kl,
)
from morphbench.optimizers._morphvae_rebalance import propose_population
from morphbench.optimizers._generative_diagnostics import effective_sample_size_share
from morphbench.optimizers._morphvae_schedule import (
    RANK,
    RAW,
    REFERENCE_SPREAD,
    SELECTIONS,
    STANDARDISED,
    batch_size,
    exploration_quota,
    max_similarity,
    selection_probabilities,
    selection_scores,
    updates_per_generation,
)
from morphbench.optimizers.morphvae import MorphVAEB, MorphVAEH
from morphbench.params import ParameterError
from morphbench.registry import OPTIMIZERS
from morphbench.store import RunStore
from tests.optimizers._harness import (
    beats_random,
    resumed_equals_uninterrupted,
    run,
)

SMALL = {"hidden_size": 32, "latent_size": 16, "embed_size": 16, "updates_first": 5, "updates_last": 10}
"""A small, quickly trained network for contract tests (the algorithm is unchanged)."""
FAST_LEARNER = {"hidden_size": 64, "latent_size": 32, "embed_size": 32, "learning_rate": 1e-3, "updates_first": 20, "updates_last": 60}
"""A smaller, faster-learning network (the paper's tau) so 200 evaluations suffice in a default test."""


def make_model(num_tasks: int = 3, num_cells: int = 25, seed: int = 0) -> MorphVAEModel:
    return MorphVAEModel(num_tasks, num_cells, torch.Generator().manual_seed(seed), 16, 32, 3, 8)


# the model --------------------------------------------------------------------------------------


def test_model_outputs_have_the_documented_shapes() -> None:
    model = make_model(num_tasks=3, num_cells=12)
    tasks = torch.tensor([0, 2, 1, 2])
    mean, log_scale = model.prior(tasks)
    assert mean.shape == log_scale.shape == (4, 16)
    designs = one_hot_designs(np.random.default_rng(0).integers(0, 5, (4, 3, 4)))
    assert designs.shape == (4, 60)
    q_mean, q_log_scale = model.posterior(designs)
    assert q_mean.shape == q_log_scale.shape == (4, 16)
    assert model.decode(q_mean).shape == (4, 12, 5)
    samples = model.sample(tasks, torch.Generator().manual_seed(1))
    assert samples.shape == (4, 12) and samples.min() >= 0 and samples.max() <= 4


def test_initial_weights_are_those_of_the_released_code() -> None:
    # custom_mlp.py: hidden layers' weights and biases normal_(0, 0.001); output layers and the
    # task embedding (VAE.py's emb_y = MLP([3, 128]), an output layer only) PyTorch's default.
    model = MorphVAEModel(6, 25, torch.Generator().manual_seed(0))
    hidden = [m for body in (model.prior_body, model.decoder_body, model.posterior_body) for m in body if isinstance(m, torch.nn.Linear)]
    assert len(hidden) == 9
    weights = torch.cat([layer.weight.detach().flatten() for layer in hidden])
    biases = torch.cat([layer.bias.detach().flatten() for layer in hidden])
    assert abs(float(weights.mean())) < 1e-5 and float(weights.std()) == pytest.approx(0.001, rel=0.02)
    assert abs(float(biases.mean())) < 1e-4 and float(biases.std()) == pytest.approx(0.001, rel=0.1)
    bound = 1 / math.sqrt(6)  # U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for the 6-task embedding
    for tensor in (model.embed.weight.detach(), model.embed.bias.detach()):
        assert float(tensor.abs().max()) <= bound and float(tensor.std()) == pytest.approx(bound / math.sqrt(3), rel=0.15)
    for head in (model.decoder_logits, model.prior_mean, model.posterior_log_scale):
        weight = head.weight.detach()
        assert float(weight.abs().max()) <= 1 / math.sqrt(128) and float(weight.std()) > 0.04


def test_task_embeddings_start_far_apart() -> None:
    model = MorphVAEModel(6, 25, torch.Generator().manual_seed(0))
    embeddings = model.embed(model.task_input(torch.arange(6)))
    assert torch.cdist(embeddings, embeddings)[~torch.eye(6, dtype=torch.bool)].min() > 1.0


def test_negative_elbo_equals_the_hand_computed_value_on_known_inputs() -> None:
    model = make_model(num_tasks=2, num_cells=4)
    with torch.no_grad():
        for layer in (model.decoder_logits, model.posterior_mean, model.posterior_log_scale, model.prior_mean, model.prior_log_scale):
            layer.weight.zero_()
        model.decoder_logits.bias.zero_()  # every cell uniform over 5 materials
        model.posterior_mean.bias.fill_(1.0)
        model.posterior_log_scale.bias.fill_(math.log(0.5))
        model.prior_mean.bias.zero_()
        model.prior_log_scale.bias.zero_()  # p(h | y) = N(0, I)
    designs = one_hot_designs(np.array([[[0, 1], [2, 3]], [[4, 4], [0, 0]]]))
    terms = model.negative_elbo(designs, torch.tensor([0, 1]), torch.Generator().manual_seed(0))
    reconstruction = 2 * 4 * math.log(5)
    kl_per_dim = -math.log(0.5) + 0.5 * (0.25 + 1.0 - 1.0)  # KL(N(1, 0.5^2) || N(0, 1))
    assert terms.reconstruction.item() == pytest.approx(reconstruction, rel=1e-6)
    assert terms.kl.item() == pytest.approx(2 * 16 * kl_per_dim, rel=1e-6)
    assert terms.loss.item() == pytest.approx(reconstruction + 2 * 16 * kl_per_dim, rel=1e-6)


def test_gaussian_kl_matches_torch_distributions() -> None:
    g = torch.Generator().manual_seed(3)
    q_mean, q_log, p_mean, p_log = (torch.randn(5, 7, generator=g) for _ in range(4))
    expected = torch.distributions.kl_divergence(
        torch.distributions.Normal(q_mean, q_log.exp()), torch.distributions.Normal(p_mean, p_log.exp())
    ).sum(-1)
    assert torch.allclose(gaussian_kl(q_mean, q_log, p_mean, p_log), expected, atol=1e-5)


def test_categorical_nll_equals_cross_entropy_even_for_large_logits() -> None:
    logits = torch.randn(6, 25, 5, generator=torch.Generator().manual_seed(0)) * 50
    targets = torch.randint(0, 5, (6, 25), generator=torch.Generator().manual_seed(1))
    one_hot = torch.nn.functional.one_hot(targets, 5).float()
    expected = torch.nn.functional.cross_entropy(logits.reshape(-1, 5), targets.reshape(-1), reduction="sum")
    assert categorical_nll(logits, one_hot).item() == pytest.approx(expected.item(), rel=1e-5)


def test_training_on_one_design_makes_the_model_generate_it() -> None:
    model = make_model(num_tasks=1, num_cells=6)
    target = np.array([[3, 1, 0], [2, 4, 1]])
    batch = one_hot_designs(np.repeat(target[None], 20, axis=0))
    adam = torch.optim.Adam(model.parameters(), lr=1e-2)
    g = torch.Generator().manual_seed(0)
    for _ in range(150):
        loss = model.negative_elbo(batch, torch.zeros(20, dtype=torch.long), g).loss
        adam.zero_grad()
        loss.backward()
        adam.step()
    samples = model.sample(torch.zeros(50, dtype=torch.long), g)
    assert (samples == target.reshape(1, -1)).all(axis=1).mean() > 0.8


# continuous natural selection and schedules -----------------------------------------------------


def test_selection_distribution_is_the_softmax_of_tau_times_fitness() -> None:
    fitness = np.array([0.3, -1.2, 2.5, 0.0])
    tau = 1.5
    expected = np.exp(tau * fitness) / np.exp(tau * fitness).sum()
    np.testing.assert_allclose(selection_probabilities(fitness, tau), expected, rtol=1e-12)


@pytest.mark.parametrize(
    "fitness",
    [[1e6, 1e6 - 1, -1e6], [-1e9, -1e9, -1e9], [1e308, -1e308, 0.0], [-1e4, 5.0, -1e4], [3.0]],
)
def test_selection_stays_finite_on_extreme_fitness_and_penalties(fitness: list[float]) -> None:
    p = selection_probabilities(np.array(fitness), 1.5)
    assert np.isfinite(p).all() and p.min() >= 0 and p.sum() == pytest.approx(1.0)
    assert p.argmax() == int(np.argmax(fitness))


def test_selection_handles_non_finite_fitness_and_zero_temperature() -> None:
    np.testing.assert_allclose(selection_probabilities(np.array([np.nan, 1.0, -np.inf]), 1.5), [0, 1, 0])
    np.testing.assert_allclose(selection_probabilities(np.array([np.inf, 1.0, np.inf]), 1.5), [0.5, 0, 0.5])
    np.testing.assert_allclose(selection_probabilities(np.array([np.nan, np.nan]), 1.5), [0.5, 0.5])
    np.testing.assert_allclose(selection_probabilities(np.array([4.0, -3.0]), 0.0), [0.5, 0.5])
    with pytest.raises(ValueError, match="empty pool"):
        selection_probabilities(np.array([]), 1.0)


@pytest.mark.parametrize("selection", [STANDARDISED, RANK])
def test_scale_free_selection_is_unchanged_by_the_fitness_scale_and_offset(selection: str) -> None:
    fitness = np.random.default_rng(0).gamma(2.0, 1.0, 40)
    expected = selection_probabilities(fitness, 1.5, selection)
    for scale, offset in [(0.01, 0.0), (100.0, -7.0), (0.3, 1e4)]:
        np.testing.assert_allclose(selection_probabilities(scale * fitness + offset, 1.5, selection), expected, rtol=1e-9)
    raw_small = selection_probabilities(0.01 * fitness, 1.5, RAW)
    assert effective_sample_size_share(raw_small) > 0.99, "raw selection on a small scale is uniform"
    assert effective_sample_size_share(expected) < 0.6


def test_on_the_reference_spread_standardised_selection_is_the_papers_selection() -> None:
    z = np.random.default_rng(1).normal(size=2000)
    fitness = 4.0 + REFERENCE_SPREAD * (z - z.mean()) / z.std()  # sd exactly the reference spread
    for tau in (1.5, 0.7):
        paper = selection_probabilities(fitness, tau, RAW)
        np.testing.assert_allclose(selection_probabilities(fitness, tau, STANDARDISED), paper, rtol=1e-9)
    tau = 1.0 / REFERENCE_SPREAD  # ESS share exp(-(tau x sd)^2) = 0.37 on a normal pool
    rank, paper = selection_probabilities(fitness, tau, RANK), selection_probabilities(fitness, tau, RAW)
    assert effective_sample_size_share(paper) == pytest.approx(math.exp(-1.0), rel=0.1)
    assert effective_sample_size_share(rank) == pytest.approx(math.exp(-1.0), rel=0.1)


def test_rank_selection_is_blind_to_an_outlier_that_standardised_selection_is_not() -> None:
    fitness = np.linspace(0.0, 1.0, 30)
    dropped = fitness.copy()
    dropped[0] = -600.0  # a Carrier-v0 package that fell off the world
    rank_before, rank_after = (selection_probabilities(f, 1.5, RANK) for f in (fitness, dropped))
    np.testing.assert_allclose(rank_after, rank_before, rtol=1e-12)
    standardised = selection_probabilities(dropped, 1.5, STANDARDISED)
    assert effective_sample_size_share(standardised[1:] / standardised[1:].sum()) > 0.99


@pytest.mark.parametrize("selection", SELECTIONS)
def test_every_selection_orders_designs_by_fitness_and_handles_ties_and_non_finite_values(selection: str) -> None:
    fitness = np.array([0.5, 2.0, np.nan, 2.0, -np.inf, 1.0])
    p = selection_probabilities(fitness, 0.7, selection)
    assert p.sum() == pytest.approx(1.0) and p[2] == p[4] == 0.0
    assert p[1] == p[3] > p[5] > p[0] > 0.0
    np.testing.assert_allclose(selection_probabilities(np.array([3.0, 3.0]), 1.5, selection), [0.5, 0.5])
    np.testing.assert_allclose(selection_probabilities(np.array([3.0]), 1.5, selection), [1.0])


def test_an_unknown_selection_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="unknown selection 'softmax'"):
        selection_scores(np.array([1.0, 2.0]), "softmax")
    with pytest.raises(ParameterError, match="selection"):
        MorphVAEH(SPACE, ["A"], 0, selection="softmax")


def test_updates_per_generation_rise_from_50_to_250() -> None:
    assert [updates_per_generation(t, 40) for t in (0, 1, 20, 38, 39)] == [50, 55, 152, 244, 250]
    assert [int(50 + 200 * t / 39) for t in range(40)] == [updates_per_generation(t, 40) for t in range(40)]
    assert updates_per_generation(45, 40) == 250  # beyond the plan: the final value
    assert updates_per_generation(0, 1) == 250  # T = 1 is its own last generation


def test_batch_size_is_half_the_pool_capped_at_50() -> None:
    assert [batch_size(k) for k in (0, 1, 2, 3, 25, 99, 100, 101, 1000)] == [0, 0, 1, 1, 12, 49, 50, 50, 50]


def test_exploration_quota_falls_from_half_the_population_to_zero() -> None:
    quotas = [exploration_quota(t, 40, 25) for t in range(40)]
    assert quotas[0] == 13 and quotas[-1] == 0
    assert quotas == [math.ceil(25 * 0.5 * (39 - t) / 39) for t in range(40)]
    assert all(a >= b for a, b in itertools.pairwise(quotas))
    assert exploration_quota(0, 1, 25) == 0


def test_similarity_is_the_fraction_of_equal_cells() -> None:
    pool = np.array([[[0, 1], [2, 3]], [[4, 4], [4, 4]]])
    samples = np.array([[[0, 1], [2, 4]], [[1, 1], [1, 1]], [[4, 4], [4, 4]]])
    np.testing.assert_allclose(max_similarity(samples, pool), [0.75, 0.25, 1.0])
    np.testing.assert_allclose(max_similarity(samples, pool[:0]), [0, 0, 0])


# rebalancing ------------------------------------------------------------------------------------

SPACE = DesignSpace()


def random_sampler(seed: int):
    rng = np.random.default_rng(seed)
    return lambda k: rng.integers(0, 5, (k, 5, 5))


def propose(sampler, population, quota, pool, exclude=None, max_queries=16, fallback_queries=1000):
    return propose_population(
        SPACE, sampler, population, quota, pool, 0.75, set() if exclude is None else exclude, max_queries,
        fallback_queries, np.random.default_rng(3),
    )


def test_rebalancing_meets_the_exploration_quota_from_model_samples() -> None:
    pool = SPACE.sample(np.random.default_rng(1), 50)
    rng = np.random.default_rng(2)

    def sampler(k: int) -> np.ndarray:  # every other sample a one-cell mutant of a pooled design
        samples = rng.integers(0, 5, (k, 5, 5))
        near = pool[rng.integers(0, len(pool), k)].copy()
        near[:, 0, 0] = rng.integers(0, 5, k)
        samples[::2] = near[::2]
        return samples

    proposal = propose(sampler, 25, 13, pool)
    assert proposal.exploration == 13 and proposal.exploitation == 12
    assert proposal.random_exploration == proposal.fallback == proposal.random_fallback == 0
    similarity = max_similarity(np.stack(proposal.designs), pool)
    assert (similarity[:13] < 0.75).all()
    assert len({SPACE.encode(d) for d in proposal.designs}) == 25
    assert all(SPACE.is_valid(d) for d in proposal.designs)


def test_unmet_exploration_quota_is_filled_with_random_designs() -> None:
    pool = SPACE.sample(np.random.default_rng(1), 30)
    near_pool = np.random.default_rng(4)

    def sampler(k: int) -> np.ndarray:  # mutants of pooled designs: similar, never exploration
        picks = pool[near_pool.integers(0, len(pool), k)].copy()
        picks[:, 0, 0] = near_pool.integers(0, 5, k)
        return picks

    proposal = propose(sampler, 10, 5, pool, max_queries=4)
    assert proposal.queries == 4
    assert proposal.exploration == 0 and proposal.random_exploration == 5
    assert proposal.exploitation + proposal.fallback == 5
    assert len({SPACE.encode(d) for d in proposal.designs}) == 10


def test_unmet_exploitation_quota_is_filled_by_querying_the_model_again() -> None:
    # An empty pool makes every sample an exploration sample: the exploitation quota can only be
    # met by the released code's re-queries, which take any valid sample.
    proposal = propose(random_sampler(5), 10, 3, SPACE.sample(np.random.default_rng(0), 0))
    assert proposal.queries == 16
    assert proposal.exploration == 3 and proposal.exploitation == 0
    assert proposal.fallback == 7 and proposal.fallback_queries >= 1 and proposal.random_fallback == 0
    assert len({SPACE.encode(d) for d in proposal.designs}) == 10


def test_surplus_exploration_samples_of_the_first_queries_are_discarded() -> None:
    samples = SPACE.sample(np.random.default_rng(6), 40)
    queue = iter(np.split(samples, 4))
    proposal = propose(lambda k: next(queue), 10, 3, SPACE.sample(np.random.default_rng(0), 0), max_queries=1)
    first = {SPACE.encode(d) for d in samples[:10]}
    assert proposal.exploration == 3 and proposal.fallback == 7
    assert not first & {SPACE.encode(d) for d in proposal.designs[3:]}, "the fallback draws anew"


def test_a_model_producing_only_known_or_invalid_designs_falls_back_to_random_valid_new_designs() -> None:
    known = SPACE.sample(np.random.default_rng(0), 1)[0]
    invalid = np.zeros((5, 5), dtype=np.int64)

    def sampler(k: int) -> np.ndarray:
        return np.stack([known, invalid] * k)[:k]

    proposal = propose(sampler, 6, 0, known[None], exclude={SPACE.encode(known)}, fallback_queries=20)
    assert proposal.fallback_queries == 20 and proposal.random_fallback == 6 and len(proposal.designs) == 6
    assert SPACE.encode(known) not in {SPACE.encode(d) for d in proposal.designs}
    assert all(SPACE.is_valid(d) for d in proposal.designs)


# the optimizer ----------------------------------------------------------------------------------

TASKS = ["Match-v0", "Trap-v0"]


def test_variants_are_registered_with_the_papers_defaults() -> None:
    assert OPTIMIZERS.get("morphvae-h") is MorphVAEH and OPTIMIZERS.get("morphvae-b") is MorphVAEB
    assert MorphVAEH.multitask and MorphVAEB.multitask
    h, b = MorphVAEH.parameters, MorphVAEB.parameters
    assert (h["tau"].default, h["rebalance"].default) == (1.5, False)
    assert (b["tau"].default, b["rebalance"].default) == (0.7, True)
    assert b["similarity_threshold"].default == 0.75 and b["exploration_share"].default == 0.5
    assert (h["population"].default, h["learning_rate"].default, h["adam_beta1"].default) == (25, 1e-4, 0.95)
    assert (h["updates_first"].default, h["updates_last"].default, h["max_queries"].default) == (50, 250, 16)
    # ours, by measurement (docs/fidelity.md): rank selection at the paper preset's spread, no repeats in a run
    assert h["selection"].default == b["selection"].default == RANK
    assert h["selection_spread"].default == b["selection_spread"].default == REFERENCE_SPREAD
    assert h["novelty"].default == b["novelty"].default == "run"
    assert MorphVAEH(SPACE, ["A"], 0).planned_generations == 40  # 1000 / 25
    assert MorphVAEH(SPACE, ["A"], 0, budget=200).planned_generations == 8
    with pytest.raises(ParameterError, match="unknown parameter 'temperature'"):
        MorphVAEH(SPACE, ["A"], 0, temperature=1.0)


@pytest.mark.parametrize("variant", ["morphvae-h", "morphvae-b"])
def test_every_generation_asks_p_valid_designs_per_task_unique_within_it(variant: str, tmp_path: Path) -> None:
    done = run(variant, TASKS, 1, 60, tmp_path / "s.sqlite", shape=(4, 6), population=10, **SMALL)
    assert done.summary.status == "finished" and done.summary.evaluations == {"Match-v0": 60, "Trap-v0": 60}
    for batch in done.asked_codes():
        assert [task for task, _ in batch] == sorted(task for task, _ in batch)
        assert {task: sum(t == task for t, _ in batch) for task in TASKS} == {"Match-v0": 10, "Trap-v0": 10}
        assert len(set(batch)) == 20
        assert all(done.space.is_valid(done.space.decode(code)) for _, code in batch)
    log = done.optimizer.log
    assert all(entry.updates == 5 + (10 - 5) * entry.generation // 5 for entry in log if entry.generation < 6)


def test_under_the_released_novelty_rule_a_design_of_an_earlier_generation_is_proposed_again(tmp_path: Path) -> None:
    # 1 x 2 designs: 16 valid ones, so the untrained model soon proposes earlier designs again.
    again = run("morphvae-h", ["Match-v0"], 0, 16, tmp_path / "g.sqlite", shape=(1, 2), population=8,
                novelty="generation", **SMALL)
    assert again.cached() > 0, "repeats of earlier generations are asked and answered from the records"
    for told in again.watch.tells:
        assert len({again.space.encode(r.design) for r in told}) == len(told), "unique within a generation"
    valid_told = sum(r.valid for told in again.watch.tells for r in told)
    assert again.optimizer.records.pool_size("Match-v0") == valid_told
    never = run("morphvae-h", ["Match-v0"], 0, 16, tmp_path / "r.sqlite", shape=(1, 2), population=8, **SMALL)  # default
    assert never.cached() == 0 and never.summary.generations == 2


def test_rebalanced_generations_meet_the_exploration_quota(tmp_path: Path) -> None:
    done = run("morphvae-b", TASKS, 0, 48, tmp_path / "s.sqlite", population=12, **SMALL)
    log = done.optimizer.log
    assert [entry.exploration_quota for entry in log] == [0, 4, 2, 0]  # generation 0: no quota (released code)
    stored = {(d.generation, d.task): d.data for d in done.diagnostics if d.task is not None}
    assert set(stored) == {(g, task) for g in range(4) for task in TASKS}
    assert all(stored[g, task].items() >= log[g].proposals[task].items() for g, task in stored), "fallbacks recorded in the run"
    assert all("fallback" in data and "random_fallback" in data for data in stored.values())
    for entry in log:
        for counts in entry.proposals.values():
            assert counts["exploration"] + counts["random_exploration"] == entry.exploration_quota
            parts = ("exploration", "exploitation", "random_exploration", "fallback", "random_fallback")
            assert sum(counts[k] for k in parts) == 12


def test_once_the_model_can_exploit_rebalancing_takes_exploitation_samples_at_the_stated_share(tmp_path: Path) -> None:
    done = run("morphvae-b", ["Match-v0"], 0, 120, tmp_path / "s.sqlite", population=10, selection=RANK, **FAST_LEARNER)
    log = done.optimizer.log
    assert [entry.exploration_quota for entry in log[:12]] == [0, 5, 5, 4, 4, 3, 3, 2, 2, 1, 1, 0]
    late = [entry for entry in log if entry.generation >= 6]
    assert late, "the run reached the second half of its schedule"
    for entry in late:  # model samples fill the exploitation share: no fallback needed
        counts = entry.proposals["Match-v0"]
        assert counts["exploitation"] == 10 - entry.exploration_quota
        assert counts["exploration"] + counts["random_exploration"] == entry.exploration_quota
        assert counts["fallback"] == counts["random_fallback"] == 0
    assert sum(entry.proposals["Match-v0"]["exploration"] for entry in late) > 0, "exploration from the model too"


def test_one_task_and_any_design_shape_work(tmp_path: Path) -> None:
    done = run("morphvae-h", ["Match-v0"], 0, 24, tmp_path / "s.sqlite", shape=(3, 7), population=8, **SMALL)
    assert done.summary.evaluations == {"Match-v0": 24}
    assert done.optimizer.model.num_tasks == 1 and done.optimizer.log[-1].batch_sizes == {"Match-v0": 12}


def test_penalties_and_failed_evaluations_never_give_nan_and_are_not_trained_on() -> None:
    optimizer = MorphVAEH(SPACE, ["A"], seed=0, population=10, budget=20, **SMALL)
    candidates = optimizer.ask()
    results = [
        Result(c.task, c.design, -1e30 if i % 2 else 1e6 * i, valid=i % 3 != 0, info={"error": "boom"} if i == 4 else {})
        for i, c in enumerate(candidates)
    ]
    optimizer.tell(results)
    assert optimizer.records.pool_size("A") == 5  # 10 minus 4 invalid minus 1 failed
    assert math.isfinite(optimizer.log[-1].mean_loss)
    assert all(torch.isfinite(p).all() for p in optimizer.model.parameters())
    assert len(optimizer.ask()) == 10


def test_results_for_unknown_tasks_and_double_asks_are_refused() -> None:
    optimizer = MorphVAEH(SPACE, ["A"], seed=0, population=4, **SMALL)
    candidates = optimizer.ask()
    with pytest.raises(RuntimeError, match="before tell"):
        optimizer.ask()
    with pytest.raises(ValueError, match="unknown task 'B'"):
        optimizer.tell([Result("B", candidates[0].design, 1.0, True)])


def test_same_seed_and_results_give_identical_asks_and_another_seed_differs(tmp_path: Path) -> None:
    def asks(seed: int, name: str) -> list:
        torch.manual_seed(seed + 99)  # the global RNG must not matter
        return run("morphvae-b", TASKS, seed, 40, tmp_path / name, population=10, **SMALL).asked_codes()

    first = asks(3, "a.sqlite")
    assert first == asks(3, "b.sqlite")
    assert first != asks(4, "c.sqlite")


def test_torch_thread_count_is_restored_after_ask_and_tell() -> None:
    before = torch.get_num_threads()
    optimizer = MorphVAEH(SPACE, ["A"], seed=0, population=4, **SMALL)
    optimizer.tell([Result(c.task, c.design, 1.0, True) for c in optimizer.ask()])
    assert torch.get_num_threads() == before


def test_interrupted_and_resumed_run_equals_the_uninterrupted_one(tmp_path: Path) -> None:
    assert resumed_equals_uninterrupted("morphvae-b", TASKS, 50, [37], tmp_path, population=10, **SMALL)


def test_morphvae_h_with_a_small_fast_network_beats_random_search_at_equal_budget(tmp_path: Path) -> None:
    assert beats_random("morphvae-h", "Match-v0", 200, [0, 1, 2, 3, 4], "best", tmp_path, **FAST_LEARNER) < 0.01


def test_each_generation_records_the_models_diagnostics_in_the_store(tmp_path: Path) -> None:
    done = run("morphvae-h", TASKS, 0, 40, tmp_path / "s.sqlite", population=10, **SMALL)
    with RunStore(tmp_path / "s.sqlite", readonly=True) as store:
        diagnostics = store.diagnostics(done.summary.run_id)
    generations = {d.generation for d in diagnostics}
    assert generations == set(range(done.summary.generations))
    for entry in diagnostics:
        if entry.task is None:
            assert entry.data["prior_mean_distance"] >= 0.0
            assert entry.data["train_kl"] >= 0.0 and entry.data["train_updates"] > 0
        else:
            assert 0.0 < entry.data["selection_ess_share"] <= 1.0
            assert 0.0 <= entry.data["sample_entropy"] <= math.log(5) + 1e-9
            assert entry.data["hamming_to_best"] is None or 0.0 <= entry.data["hamming_to_best"] <= 25.0
    first = [d for d in diagnostics if d.generation == 0 and d.task == "Match-v0"][0].data
    assert first["hamming_to_best"] is None, "generation 0 has no best design yet"
