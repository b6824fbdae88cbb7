"""The protocols on the real robot tasks Walker-v0 and Catcher-v0 (simulator and all)."""

from __future__ import annotations

import numpy as np
import pytest

from morphbench.design import DesignSpace
from morphbench.protocols._rollout import run_episode
from morphbench.protocols.ppo import PPOProtocol
from morphbench.protocols.sine import SineProtocol
from morphbench.protocols.sine_es import SineESProtocol
from morphbench.registry import TASKS


@pytest.fixture(scope="module")
def walker():
    return TASKS.get("Walker-v0")


@pytest.fixture(scope="module")
def catcher():
    return TASKS.get("Catcher-v0")


@pytest.fixture(scope="module")
def robots() -> np.ndarray:
    """Six valid random 5 x 5 designs."""
    return DesignSpace().sample(np.random.default_rng(42), 6)


def test_sine_es_beats_sine_on_most_walkers(walker, robots):
    wins = 0
    for index, design in enumerate(robots):
        fixed = SineProtocol().evaluate(walker, design, index).fitness
        tuned = SineESProtocol(rollouts=12).evaluate(walker, design, index).fitness
        assert tuned >= fixed
        wins += tuned > fixed + 0.05
    assert wins >= 4


def test_best_walker_gait_replays_in_a_fresh_environment(walker, robots):
    protocol = SineESProtocol(rollouts=10)
    evaluation = protocol.evaluate(walker, robots[1], 7)
    env = walker.make_env(robots[1])
    episode = run_episode(env, protocol.controller(robots[1], evaluation), 7, walker.max_episode_steps)
    assert episode.episode_return == evaluation.fitness


def test_catcher_episode_depends_on_the_seed_only(catcher, robots):
    protocol = SineProtocol()
    first, again = protocol.evaluate(catcher, robots[0], 5), protocol.evaluate(catcher, robots[0], 5)
    assert first.fitness == again.fitness
    assert protocol.evaluate(catcher, robots[0], 6).fitness != first.fitness  # the package's pegs move
    assert first.info["episode_length"] == catcher.max_episode_steps


BIPED = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
"""A two-legged walker of horizontal actuators (the simulator's documentation example)."""


@pytest.mark.slow
def test_ppo_teaches_a_biped_to_walk(walker):
    evaluation = PPOProtocol(steps=65_536, eval_interval=16).evaluate(walker, BIPED, 3)
    returns = [point["return"] for point in evaluation.info["evaluations"]]
    assert abs(returns[0]) < 0.5  # after 16 updates it still stands roughly where it started
    assert evaluation.fitness > returns[0] + 1.5  # then walks over 1.5 units (15 voxels) forward
    assert evaluation.fitness > SineProtocol().evaluate(walker, BIPED, 3).fitness + 1.5
