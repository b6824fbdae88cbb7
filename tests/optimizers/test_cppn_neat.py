"""CPPN-NEAT as Evolution Gym runs it: neat.cfg's settings, brand-new genomes for rejected ones,
40 generations of 25 new designs per 1000 evaluations."""

from __future__ import annotations

import random
from pathlib import Path

import neat
import numpy as np
import pytest

from morphbench.api import Result
from morphbench.design import H_ACT, DesignSpace
from morphbench.optimizers.cppn_neat import (
    CPPNNEAT,
    ExactSpawnReproduction,
    cppn_inputs,
    genome_design,
)
from morphbench.params import ParameterError
from morphbench.registry import OPTIMIZERS
from morphbench.synthetic import MATCH
from tests.optimizers._harness import (
    assert_only_valid_new_designs,
    beats_random,
    resumed_equals_uninterrupted,
    run,
    used_up_space_run,
)


def tell_match(optimizer: CPPNNEAT) -> int:
    """Ask one generation, tell its Match-v0 fitnesses; return how many designs were asked."""
    batch = optimizer.ask()
    optimizer.tell([Result(c.task, c.design, MATCH.fitness(c.design, 0)[0], True) for c in batch])
    return len(batch)


def test_cppn_neat_is_registered_under_its_name() -> None:
    assert OPTIMIZERS.get("cppn-neat") is CPPNNEAT


def test_the_genome_settings_are_those_of_evolution_gyms_neat_cfg() -> None:
    config = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=0).config
    genome = config.genome_config
    assert (genome.num_inputs, genome.num_outputs, genome.num_hidden) == (3, 5, 1)
    assert (genome.initial_connection, genome.connection_fraction) == ("partial_direct", 0.5)
    assert genome.feed_forward and genome.activation_default == "sigmoid"
    assert genome.conn_add_prob == genome.conn_delete_prob == genome.node_add_prob == genome.node_delete_prob == 0.2
    assert (genome.weight_init_mean, genome.weight_init_stdev, genome.bias_init_mean, genome.bias_init_stdev) == (0, 1, 0, 1)
    assert (genome.weight_mutate_rate, genome.bias_mutate_rate) == (0.8, 0.7)
    assert genome.weight_mutate_power == genome.bias_mutate_power == 0.5
    assert genome.weight_replace_rate == genome.bias_replace_rate == 0.1
    assert genome.weight_max_value == genome.bias_max_value == -genome.weight_min_value == 30
    assert (genome.compatibility_disjoint_coefficient, genome.compatibility_weight_coefficient) == (1.0, 0.6)
    assert config.species_set_config.compatibility_threshold == 3.0
    assert config.pop_size == 25


def test_stagnation_and_reproduction_are_the_defaults_neat_cfg_leaves_them_at() -> None:
    # neat.cfg's [DefaultStagnation] and [DefaultReproduction] are empty: the defaults of the
    # neat-python fork Evolution Gym pins (yunshengtian/neat-python@2762ab6) apply.
    config = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=0).config
    stagnation, reproduction = config.stagnation_config, config.reproduction_config
    assert (stagnation.species_fitness_func, stagnation.max_stagnation, stagnation.species_elitism) == ("mean", 15, 0)
    assert (reproduction.elitism, reproduction.survival_threshold, reproduction.min_species_size) == (0, 0.2, 2)


def test_a_new_genome_has_each_possible_connection_with_probability_one_half() -> None:
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=0, population=300)
    possible = 3 * 1 + 1 * 5 + 3 * 5  # input-hidden, hidden-output, direct input-output
    counts = [len(genome.connections) for genome in optimizer.population.values()]
    assert np.mean(counts) / possible == pytest.approx(0.5, abs=0.03)


def test_cppn_inputs_are_row_column_and_distance_from_the_centre() -> None:
    inputs = cppn_inputs((4, 5))
    assert inputs.shape == (20, 3)
    assert inputs[1].tolist() == [0.0, 1.0, pytest.approx(np.hypot(1.5, 1.0))]  # row 0, column 1
    assert inputs[5].tolist() == [1.0, 0.0, pytest.approx(np.hypot(0.5, 2.0))]  # row 1, column 0
    assert inputs[7].tolist() == [1.0, 2.0, pytest.approx(0.5)]


def test_the_argmax_of_the_five_outputs_picks_each_cells_material() -> None:
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=0)
    genome = next(iter(optimizer.population.values()))
    for connection in genome.connections.values():
        connection.weight = 0.0
    for key in range(5):
        genome.nodes[key].bias = 5.0 if key == H_ACT else -5.0
    design = genome_design(genome, optimizer.config, optimizer.inputs, (5, 5))
    assert (design == H_ACT).all()


def test_rejected_offspring_are_replaced_by_brand_new_random_genomes() -> None:
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=1)
    tell_match(optimizer)
    offspring = dict(optimizer.population)
    ancestors = optimizer.reproduction.ancestors
    assert all(ancestors[key] for key in offspring), "the next generation are children of two parents"
    seen = set(optimizer.archive.proposed.codes)
    accepted: list[int] = []
    for key, genome in offspring.items():
        code = optimizer.space.encode(genome_design(genome, optimizer.config, optimizer.inputs, (5, 5)))
        if optimizer.space.is_valid(optimizer.space.decode(code)) and code not in seen:
            accepted.append(key)
            seen.add(code)
    assert len(accepted) < 25, "this seed's offspring include repeated designs"
    optimizer.ask()
    assert optimizer.asked[: len(accepted)] == accepted
    replacements = optimizer.asked[len(accepted):]
    assert len(replacements) == 25 - len(accepted)
    assert all(ancestors[key] == () and key not in offspring for key in replacements), "fresh genomes, not re-mutated children"


def test_every_generation_is_25_new_valid_designs(tmp_path: Path) -> None:
    done = run("cppn-neat", ["Match-v0"], 0, 100, tmp_path / "s.sqlite")
    assert done.charged_per_generation() == [25] * 4
    assert_only_valid_new_designs(done)


@pytest.mark.slow
def test_a_budget_of_1000_is_40_generations_of_25_new_designs(tmp_path: Path) -> None:
    done = run("cppn-neat", ["Match-v0"], 0, 1000, tmp_path / "s.sqlite")
    assert done.summary.status == "finished"
    assert done.summary.generations == 40
    assert done.charged_per_generation() == [25] * 40
    assert_only_valid_new_designs(done)


def test_the_global_random_generator_is_neither_used_nor_disturbed() -> None:
    random.seed(7)
    expected = [random.random() for _ in range(3)]
    random.seed(7)
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=2)
    tell_match(optimizer)
    tell_match(optimizer)
    assert [random.random() for _ in range(3)] == expected


def test_a_seed_fixes_the_run_whatever_the_global_random_state(tmp_path: Path) -> None:
    random.seed(1)
    first = run("cppn-neat", ["Match-v0"], 3, 100, tmp_path / "a.sqlite")
    random.seed(2)
    again = run("cppn-neat", ["Match-v0"], 3, 100, tmp_path / "b.sqlite")
    other = run("cppn-neat", ["Match-v0"], 4, 100, tmp_path / "c.sqlite")
    assert first.asked_codes() == again.asked_codes()
    assert first.asked_codes() != other.asked_codes()


@pytest.mark.parametrize(
    ("params", "problem"),
    [
        ({"population": 1}, "'population' must be >="),
        ({"survival_threshold": 1.5}, "'survival_threshold' must be <="),
        ({"tries": 0}, "'tries' must be >="),
        ({"initial_connection": "full"}, "'initial_connection' must be one of"),
        ({"activation": "tanh"}, "unknown parameter 'activation'"),
    ],
)
def test_bad_parameters_are_refused_by_name(params: dict, problem: str) -> None:
    with pytest.raises(ParameterError, match=problem):
        CPPNNEAT(DesignSpace(), ["Match-v0"], 0, **params)


def test_every_parameter_is_documented() -> None:
    assert all(param.doc for param in CPPNNEAT.parameters.values())


def test_parameters_reach_neat_python() -> None:
    optimizer = CPPNNEAT(
        DesignSpace(), ["Match-v0"], 0, population=30, compatibility_threshold=2.5, conn_prob=0.3,
        initial_connection="full_nodirect", elitism=2, species_fitness="max",
    )
    assert optimizer.config.pop_size == len(optimizer.population) == 30
    assert optimizer.config.species_set_config.compatibility_threshold == 2.5
    assert optimizer.config.genome_config.conn_add_prob == optimizer.config.genome_config.conn_delete_prob == 0.3
    assert optimizer.config.genome_config.initial_connection == "full_nodirect"
    assert optimizer.config.reproduction_config.elitism == 2
    assert optimizer.config.stagnation_config.species_fitness_func == "max"


def test_with_elitism_the_elites_keep_their_fitness_and_are_not_asked_again() -> None:
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=1, elitism=2)
    assert tell_match(optimizer) == 25
    assert tell_match(optimizer) < 25


def test_a_low_compatibility_threshold_cannot_make_more_species_than_the_population_feeds() -> None:
    # Plain neat-python 2.0 fails here ("population size 25 is less than num_species * min_species_size").
    optimizer = CPPNNEAT(DesignSpace(), ["Match-v0"], seed=0, compatibility_threshold=0.5)
    for _ in range(3):
        tell_match(optimizer)
    assert optimizer.species.raised > 0
    assert len(optimizer.species.species) <= 25 // 2
    assert optimizer.config.species_set_config.compatibility_threshold == 0.5


def test_the_harness_charges_exactly_the_budget_and_a_killed_run_resumes_identically(tmp_path: Path) -> None:
    assert resumed_equals_uninterrupted("cppn-neat", ["Match-v0"], 90, [9, 40], tmp_path)


def test_a_used_up_design_space_ends_the_run_as_stalled_not_failed(tmp_path: Path) -> None:
    summary = used_up_space_run("cppn-neat", tmp_path / "s.sqlite", tries=5, population=10)
    assert summary.status == "stalled", summary.reason
    assert summary.evaluations == {"Match-v0": 16}


@pytest.mark.slow
def test_cppn_neat_beats_random_search_on_match_at_a_budget_of_1000(tmp_path: Path) -> None:
    assert beats_random("cppn-neat", "Match-v0", 1000, list(range(10)), "best", tmp_path) < 0.01


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="a finding, not a requirement (issue 13 withdrew issue 6's): with Evolution Gym's settings "
    "CPPN-NEAT's best of 1000 on Trap-v0 over seeds 0-9 averages 3.82 against random search's 3.86 "
    "(one-sided rank-sum p = 0.23); on Match-v0 it is 5.60 against 5.16 (p = 0.008)",
)
def test_cppn_neat_beats_random_search_on_the_deceptive_trap_at_a_budget_of_1000(tmp_path: Path) -> None:
    assert beats_random("cppn-neat", "Trap-v0", 1000, list(range(10)), "best", tmp_path) < 0.01


def test_spawn_counts_add_up_where_neat_python_2_gives_up_and_match_it_elsewhere() -> None:
    adjust = ExactSpawnReproduction._adjust_spawn_exact
    assert adjust(None, [12, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2], 25, 2) == [3] + [2] * 11  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match="could not match pop_size"):
        neat.DefaultReproduction._adjust_spawn_exact(None, [12, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2, 2], 25, 2)  # type: ignore[arg-type]
    rng = random.Random(0)
    for _ in range(300):
        amounts = [rng.randint(2, 9) for _ in range(rng.randint(1, 12))]
        try:
            expected = neat.DefaultReproduction._adjust_spawn_exact(None, list(amounts), 25, 2)  # type: ignore[arg-type]
        except RuntimeError:
            continue
        assert adjust(None, amounts, 25, 2) == expected  # type: ignore[arg-type]
