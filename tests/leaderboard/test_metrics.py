"""Every metric against values computed by hand on small synthetic stores."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from morphbench.leaderboard.loading import load_stores
from morphbench.leaderboard.metrics import (
    FINAL_BEST,
    MEDIAN_FITNESS,
    analyse,
    best_so_far,
    diversity_metric,
    mean_pairwise_hamming,
    rank_methods,
    reach_metric,
    top_percent_mask,
)

ALL_ONES = "1" * 25


def design_with(changes: dict[int, str]) -> str:
    """All-rigid 5x5 design with some cells changed."""
    cells = list(ALL_ONES)
    for position, digit in changes.items():
        cells[position] = digit
    return "".join(cells)


def test_max_fitness_curve_is_the_running_best_mean_with_a_band_inside_the_runs_range(make_run, store_path):
    make_run("ga", {"Walker-v0": [1.0, 3.0, 2.0, 5.0]}, seed=0)
    make_run("ga", {"Walker-v0": [2.0, 2.0, 4.0, 4.0]}, seed=1)
    (result,) = analyse(load_stores([store_path]))
    ga = result.tasks["Walker-v0"].methods["ga"]
    np.testing.assert_allclose(ga.curves, [[1, 3, 3, 5], [2, 2, 4, 4]])
    np.testing.assert_allclose(ga.curve_mean, [1.5, 2.5, 3.5, 4.5])
    # A Student-t band over two runs would reach 1.5 +- 6.35; the bootstrap band of the mean stays
    # between the two runs' values, the range they attained.
    np.testing.assert_allclose(ga.curve_low, [1, 2, 3, 4])
    np.testing.assert_allclose(ga.curve_high, [2, 3, 4, 5])
    np.testing.assert_allclose(ga.final_best, [5.0, 4.0])
    assert ga.value(FINAL_BEST) == 4.5


def test_a_run_with_fewer_evaluations_than_the_budget_keeps_its_best(make_run, store_path):
    make_run("se", {"Walker-v0": [2.0, 1.0]}, budget=4, status="stalled")
    (result,) = analyse(load_stores([store_path]))
    np.testing.assert_allclose(result.tasks["Walker-v0"].methods["se"].curves, [[2, 2, 2, 2]])


def test_best_so_far_has_nan_before_the_first_evaluation(make_run, store_path):
    make_run("ga", {"Walker-v0": [1.0]}, budget=3, status="stalled")
    run = load_stores([store_path]).runs[0]
    curve = best_so_far(run.tasks["Walker-v0"], 3)
    assert curve.tolist() == [1.0, 1.0, 1.0]
    run.tasks["Walker-v0"].index[0] = 1
    assert np.isnan(best_so_far(run.tasks["Walker-v0"], 3)[0])


def test_fitness_distribution_pools_every_evaluation_including_invalid_ones(make_run, store_path):
    make_run("bo", {"Walker-v0": [1.0, -3.0, 2.0]}, seed=0, valid={"Walker-v0": [True, False, True]})
    make_run("bo", {"Walker-v0": [4.0, 5.0, 6.0]}, seed=1)
    (result,) = analyse(load_stores([store_path]))
    bo = result.tasks["Walker-v0"].methods["bo"]
    assert sorted(bo.fitness.tolist()) == [-3.0, 1.0, 2.0, 4.0, 5.0, 6.0]
    assert bo.n_invalid == 1
    assert bo.value(MEDIAN_FITNESS) == 3.0


def test_evaluations_to_reach_fractions_of_the_best_known_fitness(make_run, store_path):
    # best known 10 (bo), worst valid 0 (ga): thresholds 5, 9 and 10
    make_run("ga", {"Walker-v0": [0.0, 6.0, 6.0, 9.5]}, seed=0)
    make_run("ga", {"Walker-v0": [1.0, 2.0, 3.0, 4.0]}, seed=1)
    make_run("bo", {"Walker-v0": [5.0, 5.0, 10.0, 1.0]}, seed=0)
    (result,) = analyse(load_stores([store_path]), fractions=(0.5, 0.9, 1.0))
    task = result.tasks["Walker-v0"]
    assert task.thresholds == {0.5: 5.0, 0.9: 9.0, 1.0: 10.0}
    ga, bo = task.methods["ga"], task.methods["bo"]
    assert ga.reach[0.5].tolist() == [2.0, math.inf]
    assert ga.reach[0.9].tolist() == [4.0, math.inf]
    assert bo.reach[0.5].tolist() == [1.0] and bo.reach[1.0].tolist() == [3.0]
    assert ga.value(reach_metric(0.5)) == math.inf  # the median of 2 and never
    assert task.ranks[reach_metric(0.5)] == {"bo": 1.0, "ga": 2.0}


def test_reach_thresholds_hold_for_negative_fitness(make_run, store_path):
    make_run("ga", {"Catcher-v0": [-4.0, -2.0, -1.0]})
    (result,) = analyse(load_stores([store_path]), fractions=(0.5,))
    assert result.tasks["Catcher-v0"].thresholds == {0.5: -2.5}
    assert result.tasks["Catcher-v0"].methods["ga"].reach[0.5].tolist() == [2.0]


def test_mean_pairwise_hamming_by_hand():
    a = np.array([[0, 0, 0], [0, 1, 2], [3, 1, 2]])
    # distances: a0-a1 2, a0-a2 3, a1-a2 1 -> mean 2
    assert mean_pairwise_hamming(a) == pytest.approx(2.0)
    assert mean_pairwise_hamming(a[:1]) is None
    assert mean_pairwise_hamming(np.array([[1, 2], [1, 2]])) == 0.0


def test_top_percent_keeps_the_ceiling_and_ties_with_the_last():
    fitness = np.array([5.0, 1.0, 4.0, 4.0, 3.0, 2.0, 0.0, -1.0, -2.0, -3.0, -4.0])
    # 10 % of 11 is 1.1 -> the best 2 (5 and a 4), plus the other 4 tied with the last kept
    assert np.flatnonzero(top_percent_mask(fitness, 10)).tolist() == [0, 2, 3]
    assert np.flatnonzero(top_percent_mask(fitness, 100 / 11)).tolist() == [0]


def test_diversity_pools_every_method_and_keeps_the_top_percent(make_run, store_path):
    filler = [design_with({10 + i: "2"}) for i in range(8)]
    ga_designs = [design_with({0: "3"}), design_with({1: "4", 2: "4"}), *filler[:8]]
    bo_designs = [ALL_ONES, design_with({5: "2"}), *filler[:8], design_with({7: "3"})]
    make_run("ga", {"Walker-v0": [10.0, 9.0] + [0.0] * 8}, designs={"Walker-v0": ga_designs},
             budget=11, status="stalled")
    make_run("bo", {"Walker-v0": [9.5, 8.5] + [0.0] * 8 + [100.0]}, designs={"Walker-v0": bo_designs},
             valid={"Walker-v0": [True] * 10 + [False]})
    (result,) = analyse(load_stores([store_path]), top_percents=(20.0, 10.0))
    task = result.tasks["Walker-v0"]
    ga, bo = task.methods["ga"], task.methods["bo"]
    # 20 valid evaluations (the invalid one is not pooled): top 20 % = 10, 9.5, 9, 8.5
    assert ga.n_in_top == {20.0: 2, 10.0: 1} and bo.n_in_top == {20.0: 2, 10.0: 1}
    assert ga.diversity[20.0] == 3.0 and bo.diversity[20.0] == 1.0
    # top 10 % = 10 and 9.5: one design each, so diversity is not available
    assert ga.diversity[10.0] is None and bo.diversity[10.0] is None
    assert task.ranks[diversity_metric(20.0)] == {"bo": 2.0, "ga": 1.0}
    assert task.ranks[diversity_metric(10.0)] == {"bo": 1.5, "ga": 1.5}


def test_rank_methods_ties_and_missing_values():
    assert rank_methods({"a": 1.0, "b": 3.0, "c": 3.0, "d": None}, higher_is_better=True) == {
        "a": 3.0, "b": 1.5, "c": 1.5, "d": 4.0}
    assert rank_methods({"a": 1.0, "b": 3.0}, higher_is_better=False) == {"a": 1.0, "b": 2.0}


def test_average_ranks_over_tasks(make_run, store_path):
    make_run("ga", {"Walker-v0": [3.0], "Climber-v0": [1.0]})
    make_run("bo", {"Walker-v0": [2.0], "Climber-v0": [2.0]})
    make_run("se", {"Walker-v0": [1.0], "Climber-v0": [3.0]})
    (result,) = analyse(load_stores([store_path]))
    assert result.average_ranks[FINAL_BEST] == {"bo": 2.0, "ga": 2.0, "se": 2.0}
    assert result.tasks["Climber-v0"].ranks[FINAL_BEST] == {"bo": 2.0, "ga": 3.0, "se": 1.0}


def test_runs_with_different_protocol_budget_or_shape_are_never_ranked_together(make_run, store_path):
    make_run("ga", {"Walker-v0": [1.0, 2.0]})
    make_run("bo", {"Walker-v0": [1.0, 2.0]}, protocol="ppo")
    make_run("se", {"Walker-v0": [1.0, 2.0]}, budget=3, status="stalled")
    make_run("cppn-neat", {"Walker-v0": [1.0, 2.0]}, protocol_params={"steps": 10})
    make_run("random", {"Walker-v0": [1.0, 2.0]}, shape=(4, 4))
    results = analyse(load_stores([store_path]))
    assert sorted(list(r.methods) for r in results) == [["bo"], ["cppn-neat"], ["ga"], ["random"], ["se"]]


def test_one_optimizer_with_two_parameter_settings_is_two_methods(make_run, store_path):
    make_run("ga", {"Walker-v0": [1.0]}, optimizer_params={"rate": 0.1})
    make_run("ga", {"Walker-v0": [2.0]}, optimizer_params={"rate": 0.2})
    (result,) = analyse(load_stores([store_path]))
    assert list(result.methods) == ["ga (rate 0.1)", "ga (rate 0.2)"]


def test_a_multitask_optimizer_alone_and_sharing_tasks_are_two_methods(make_run, store_path):
    make_run("morphvae-h", {"Walker-v0": [1.0], "Climber-v0": [0.5]})
    make_run("morphvae-h", {"Walker-v0": [2.0]})
    (result,) = analyse(load_stores([store_path]))
    walker = result.tasks["Walker-v0"].methods
    assert set(walker) == {"morphvae-h (2 tasks)", "morphvae-h (1 task)"}
    assert walker["morphvae-h (1 task)"].final_best == [2.0]


def test_method_labels_stay_unique_against_look_alike_names():
    from morphbench.leaderboard.loading import Method
    from morphbench.leaderboard.metrics import method_labels

    methods = [Method("ga", "{}"), Method("ga", '{"rate":0.2}'), Method("ga (rate 0.2)", "{}")]
    assert list(method_labels(methods).values()) == ["ga (defaults)", "ga (rate 0.2)", "ga (rate 0.2) #2"]


def test_best_designs_are_distinct_valid_and_best_first(make_run, store_path):
    designs = [ALL_ONES, design_with({0: "3"}), design_with({0: "4"}), design_with({0: "2"})]
    make_run("ga", {"Walker-v0": [1.0, 5.0, 9.0, 3.0]}, designs={"Walker-v0": designs},
             valid={"Walker-v0": [True, True, False, True]})
    make_run("ga", {"Walker-v0": [5.0]}, seed=1, designs={"Walker-v0": [design_with({0: "3"})]},
             budget=4, status="stalled")
    (result,) = analyse(load_stores([store_path]))
    best = result.tasks["Walker-v0"].methods["ga"].best_designs
    assert [f for _, f, _ in best] == [5.0, 3.0, 1.0]
    assert best[0][0].tolist() == [3] + [1] * 24


@settings(max_examples=60, deadline=None)
@given(arrays(np.uint8, st.tuples(st.integers(0, 12), st.integers(1, 9)), elements=st.integers(0, 4)))
def test_mean_pairwise_hamming_equals_the_brute_force_mean(designs):
    n = designs.shape[0]
    pairs = [(designs[i] != designs[j]).sum() for i in range(n) for j in range(i + 1, n)]
    expected = None if n < 2 else float(np.mean(pairs))
    assert mean_pairwise_hamming(designs) == (None if expected is None else pytest.approx(expected))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-100, 100), min_size=1, max_size=60), st.floats(0.1, 100))
def test_top_percent_keeps_at_least_the_share_and_only_ties_beyond(values, percent):
    fitness = np.array(values)
    kept = top_percent_mask(fitness, percent)
    share = math.ceil(percent * fitness.size / 100 - 1e-9)
    assert kept.sum() >= share
    assert fitness[kept].min() >= fitness[~kept].max(initial=-np.inf)
    assert (fitness[kept] > fitness[kept].min()).sum() < share


def test_a_methods_selection_rule_is_named_in_its_label_even_without_sibling_variants():
    from morphbench.leaderboard.loading import Method
    from morphbench.leaderboard.metrics import method_labels

    alone = [Method("morphvae-h", '{"selection":"rank","tau":1.5}'), Method("ga", '{"rate":0.1}')]
    assert list(method_labels(alone).values()) == ["morphvae-h (selection rank)", "ga"]
    both = [Method("morphvae-h", '{"selection":"rank","tau":1.5}'), Method("morphvae-h", '{"selection":"raw","tau":1.5}')]
    assert list(method_labels(both).values()) == ["morphvae-h (selection rank)", "morphvae-h (selection raw)"]


def test_variants_are_labelled_by_the_parameters_that_differ_between_them():
    from morphbench.leaderboard.loading import Method
    from morphbench.leaderboard.metrics import method_labels

    variants = [Method("ga", '{"batch":25,"rate":0.1}'), Method("ga", '{"batch":25,"rate":0.5}'), Method("ga", '{"batch":25}')]
    assert list(method_labels(variants).values()) == ["ga (rate 0.1)", "ga (rate 0.5)", "ga (defaults)"]


def test_the_same_runs_get_the_same_intervals_whatever_else_the_table_holds(make_run, store_path, tmp_path):
    alone, crowded = tmp_path / "alone.sqlite", store_path
    for seed, values in enumerate([[1.0, 3.0], [2.0, 2.5], [0.5, 4.0], [1.5, 3.7], [2.2, 1.1], [0.2, 2.9]]):
        make_run("ga", {"Walker-v0": values}, seed=seed, path=alone, optimizer_params={"mutation_rate": 0.1})
        make_run("ga", {"Walker-v0": values}, seed=seed, path=crowded, optimizer_params={"mutation_rate": 0.1})
        make_run("ga", {"Walker-v0": [v + 1 for v in values]}, seed=seed, path=crowded,
                 optimizer_params={"mutation_rate": 0.5})
    (by_itself,) = analyse(load_stores([alone]))
    (beside_another,) = analyse(load_stores([crowded]))
    # Beside a second setting the method's label names its parameter; its intervals stay the runs' own.
    assert set(beside_another.methods) == {"ga (mutation_rate 0.1)", "ga (mutation_rate 0.5)"}
    ga = by_itself.tasks["Walker-v0"].methods["ga"]
    ga_again = beside_another.tasks["Walker-v0"].methods["ga (mutation_rate 0.1)"]
    assert ga.run_ids == ga_again.run_ids
    assert ga.final_iqm == ga_again.final_iqm
    assert ga.final_mean == ga_again.final_mean
    np.testing.assert_array_equal(ga.curve_low, ga_again.curve_low)
