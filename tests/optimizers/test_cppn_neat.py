"""CPPN-NEAT: neat-python CPPNs painting designs, ask/tell around neat-python's generation loop."""

from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest

from morphbench.api import Result
from morphbench.design import H_ACT, DesignSpace
from morphbench.optimizers._neat_config import neat_config
from morphbench.optimizers.cppn_neat import CPPNNEAT, CPPNGenome, cppn_inputs, genome_design
from morphbench.params import ParameterError
from morphbench.registry import OPTIMIZERS
from morphbench.synthetic import MATCH, TRAP
from tests.optimizers._driver import (
    assert_only_valid_new_designs,
    beats_random,
    drive_new,
    resumed_equals_uninterrupted,
    used_up_space_run,
)


def tell_match(optimizer: CPPNNEAT) -> int:
    """Ask one generation, tell its Match-v0 fitnesses; return how many designs were asked."""
    batch = optimizer.ask()
    optimizer.tell([Result(c.task, c.design, MATCH.fitness(c.design, 0)[0], True) for c in batch])
    return len(batch)


def test_cppn_neat_is_registered_under_its_name() -> None:
    assert OPTIMIZERS.get("cppn-neat") is CPPNNEAT


def test_the_neat_settings_are_evolution_gyms() -> None:
    config = neat_config(CPPNGenome)
    genome = config.genome_config
    assert (genome.num_inputs, genome.num_outputs, genome.num_hidden) == (3, 5, 1)
    assert genome.feed_forward and genome.activation_default == "sigmoid"
    assert genome.conn_add_prob == genome.conn_delete_prob == genome.node_add_prob == genome.node_delete_prob == 0.2
    assert (genome.weight_init_mean, genome.weight_init_stdev, genome.bias_init_mean, genome.bias_init_stdev) == (0, 1, 0, 1)
    assert (genome.weight_mutate_rate, genome.bias_mutate_rate) == (0.8, 0.7)
    assert genome.weight_mutate_power == genome.bias_mutate_power == 0.5
    assert genome.weight_replace_rate == genome.bias_replace_rate == 0.1
    assert genome.weight_max_value == genome.bias_max_value == -genome.weight_min_value == 30
    assert (genome.compatibility_disjoint_coefficient, genome.compatibility_weight_coefficient) == (1.0, 0.6)
    assert config.species_set_config.compatibility_threshold == 3.0


def test_cppn_inputs_are_column_row_and_distance_from_the_centre() -> None:
    inputs = cppn_inputs((5, 5))
    assert inputs.shape == (25, 3)
    assert inputs[12].tolist() == [2.0, 2.0, 0.0]
    assert inputs[1].tolist() == [1.0, 0.0, pytest.approx(np.hypot(1, 2))]
    assert inputs[5].tolist() == [0.0, 1.0, pytest.approx(np.hypot(2, 1))]


def test_the_argmax_of_the_five_outputs_picks_each_cells_material() -> None:
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=0)
    genome = next(iter(optimizer.population.values()))
    for connection in genome.connections.values():
        connection.weight = 0.0
    for key in range(5):
        genome.nodes[key].bias = 5.0 if key == H_ACT else -5.0
    design = genome_design(genome, optimizer.config, optimizer.inputs, (5, 5))
    assert (design == H_ACT).all()


def test_only_valid_new_designs_are_asked_and_elites_are_not_asked_again() -> None:
    optimizer = CPPNNEAT(DesignSpace(), ["Trap-v0"], seed=1)
    assert tell_match(optimizer) == 25
    assert tell_match(optimizer) < 25, "neat-python's elites keep their fitness"
    run = drive_new(CPPNNEAT, TRAP, seed=1, budget=200)
    assert len(run.evaluations) == 200
    assert_only_valid_new_designs(run, DesignSpace())


def test_the_global_random_generator_is_neither_used_nor_disturbed() -> None:
    random.seed(7)
    expected = [random.random() for _ in range(3)]
    random.seed(7)
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=2)
    tell_match(optimizer)
    tell_match(optimizer)
    assert [random.random() for _ in range(3)] == expected


def test_a_seed_fixes_the_run_whatever_the_global_random_state() -> None:
    random.seed(1)
    first = drive_new(CPPNNEAT, MATCH, seed=3, budget=100)
    random.seed(2)
    again = drive_new(CPPNNEAT, MATCH, seed=3, budget=100)
    other = drive_new(CPPNNEAT, MATCH, seed=4, budget=100)
    assert first.asked == again.asked
    assert first.asked != other.asked


@pytest.mark.parametrize(
    ("params", "problem"),
    [
        ({"population": 1}, "'population' must be >="),
        ({"survival_threshold": 1.5}, "'survival_threshold' must be <="),
        ({"tries": 0}, "'tries' must be >="),
        ({"activation": "tanh"}, "unknown parameter 'activation'"),
    ],
)
def test_bad_parameters_are_refused_by_name(params: dict, problem: str) -> None:
    with pytest.raises(ParameterError, match=problem):
        CPPNNEAT(DesignSpace(), ["Match-v0"], 0, **params)


def test_every_parameter_is_documented() -> None:
    assert all(param.doc for param in CPPNNEAT.parameters.values())


def test_parameters_reach_neat_python() -> None:
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], 0, population=30, compatibility_threshold=2.5, conn_prob=0.3)
    assert optimizer.config.pop_size == len(optimizer.population) == 30
    assert optimizer.config.species_set_config.compatibility_threshold == 2.5
    assert optimizer.config.genome_config.conn_add_prob == optimizer.config.genome_config.conn_delete_prob == 0.3


def test_a_low_compatibility_threshold_cannot_make_more_species_than_the_population_feeds() -> None:
    # Plain neat-python fails here ("population size 25 is less than num_species * min_species_size").
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=0, compatibility_threshold=0.5)
    for _ in range(4):
        tell_match(optimizer)
    assert optimizer.species.raised > 0
    assert len(optimizer.species.species) <= 25 // 2
    assert optimizer.config.species_set_config.compatibility_threshold == 0.5


def test_the_harness_charges_exactly_the_budget_and_a_killed_run_resumes_identically(tmp_path: Path) -> None:
    assert resumed_equals_uninterrupted("cppn-neat", "Match-v0", 90, [9, 40], tmp_path)


def test_a_used_up_design_space_ends_the_run_as_stalled_not_failed(tmp_path: Path) -> None:
    summary = used_up_space_run("cppn-neat", tmp_path / "s.sqlite", tries=5, population=10)
    assert summary.status == "stalled", summary.reason
    assert summary.evaluations == {"Match-v0": 16}


@pytest.mark.slow
def test_cppn_neat_beats_random_search_on_match_at_a_budget_of_1000(tmp_path: Path) -> None:
    assert beats_random("cppn-neat", "Match-v0", 1000, [0, 1, 2, 3, 4, 5, 6, 7], "best", tmp_path) < 0.01


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="known limitation (issue 6 blocked on it): at Evolution Gym's settings (25 genomes, sigmoid "
    "CPPNs starting from one hidden node) CPPN-NEAT climbs slowly in 1000 evaluations: on Trap-v0 its "
    "best over 6 seeds averages 0.385 against random search's 0.381 (one-sided rank-sum p = 0.34; mean "
    "best-so-far p = 0.20), and a bilaterally symmetric target and decoy did not change that (p = 0.34); "
    "on Match-v0 it beats random search only narrowly (0.57 against 0.51; GA 0.95)",
)
def test_cppn_neat_beats_random_search_on_the_deceptive_trap_at_a_budget_of_1000(tmp_path: Path) -> None:
    assert beats_random("cppn-neat", "Trap-v0", 1000, [0, 1, 2, 3, 4, 5], "best", tmp_path) < 0.01
