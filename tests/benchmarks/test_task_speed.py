"""Environment steps per second of each robot task with the biped, against the raw simulator.

Run with ``pytest tests/benchmarks/test_task_speed.py --benchmark-only -m ''``. Each benchmark
plays :data:`STEPS` steps of random actions (the same for the env and the raw simulator) from a
reset; ``extra_info["steps_per_second"]`` is from the fastest round (the machine's speed drifts;
the fastest round is the least disturbed). The gymnasium layer (observation, reward, time
limit, ``info``) should add at most 15 % to the raw simulator step: ``layer-<task>`` times the
layer alone and records it as a share of the raw step in ``extra_info["percent_of_raw_step"]``
(against the best of :data:`ROUNDS` raw rounds timed in the same test); ``env-<task>`` records
the end-to-end comparison in ``extra_info["percent_over_raw_step"]``: the median, over
:data:`PAIRS` pairs of an environment round and a raw-simulator round timed back to back, of
their ratio, so that a change in the machine's speed affects both rounds of a pair alike
(resets not timed).
"""

from __future__ import annotations

import statistics
import timeit

import numpy as np
import pytest

from morphbench.sim import Simulation
from morphbench.tasks import ROBOT_TASKS

BIPED = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
STEPS = 200
"""Steps per timed round: within every task's episode, so no reset is timed."""
ROUNDS = 5
PAIRS = 30
"""Environment and raw-simulator rounds timed back to back for the end-to-end comparison."""


def _timed_round(play, reset) -> float:  # type: ignore[no-untyped-def]
    """Seconds of one round of ``play`` after ``reset`` (the reset not timed)."""
    return timeit.timeit(play, setup=reset, number=1)


def _player(step, actions: np.ndarray):  # type: ignore[no-untyped-def]
    """One round: ``step`` (an environment's or a simulator's) called with each row of ``actions``."""

    def play() -> None:
        for action in actions:
            step(action)

    return play


def _actions() -> np.ndarray:
    return np.random.default_rng(0).uniform(0.6, 1.6, (STEPS, 22)).astype(np.float32)


@pytest.mark.parametrize("name", list(ROBOT_TASKS))
def test_env_steps_per_second(benchmark, name: str) -> None:
    env = ROBOT_TASKS[name].make_env(BIPED)
    actions = _actions()

    def setup() -> tuple[tuple, dict]:
        env.reset(seed=0)
        return (), {}

    play = _player(env.step, actions)
    sim = Simulation(env.unwrapped.sim.world)
    play_raw = _player(sim.step, actions)

    benchmark.group = name
    benchmark.name = f"env-{name}"
    benchmark.pedantic(play, setup=setup, rounds=ROUNDS, iterations=1)
    benchmark.extra_info["steps_per_second"] = STEPS / benchmark.stats.stats.min
    ratios = [_timed_round(play, setup) / _timed_round(play_raw, sim.reset) for _ in range(PAIRS)]
    benchmark.extra_info["percent_over_raw_step"] = 100 * (statistics.median(ratios) - 1)


@pytest.mark.parametrize("name", list(ROBOT_TASKS))
def test_raw_simulator_steps_per_second(benchmark, name: str) -> None:
    sim = Simulation(ROBOT_TASKS[name].env_class(BIPED).sim.world)
    actions = _actions()

    def setup() -> tuple[tuple, dict]:
        sim.reset()
        return (), {}

    benchmark.group = name
    benchmark.name = f"sim-{name}"
    benchmark.pedantic(_player(sim.step, actions), setup=setup, rounds=ROUNDS, iterations=1)
    benchmark.extra_info["steps_per_second"] = STEPS / benchmark.stats.stats.min


@pytest.mark.parametrize("name", list(ROBOT_TASKS))
def test_gymnasium_layer_cost_per_step(benchmark, name: str) -> None:
    """What the environment adds to each simulator step (reward, observation, time limit, info),
    timed without the simulator step itself: compare with ``sim-<task>`` / STEPS."""
    env = ROBOT_TASKS[name].make_env(BIPED)
    actions = _actions()
    raw = Simulation(env.unwrapped.sim.world)
    raw_round = min(_timed_round(_player(raw.step, actions), raw.reset) for _ in range(ROUNDS))
    env.reset(seed=0)
    for action in actions[:20]:
        env.step(action)
    # the simulator with its step removed (an instance attribute shadows the method): the
    # environment's own work is all that remains
    env.unwrapped.sim.step = lambda actions: None

    benchmark.group = name
    benchmark.name = f"layer-{name}"
    benchmark.pedantic(_player(env.step, actions), rounds=ROUNDS * 4, iterations=1)
    benchmark.extra_info["microseconds_per_step"] = 1e6 * benchmark.stats.stats.min / STEPS
    benchmark.extra_info["percent_of_raw_step"] = 100 * benchmark.stats.stats.min / raw_round
