"""Every task is solvable in principle: each example earns clearly more than standing still."""

from __future__ import annotations

import pytest

from morphbench.tasks.examples import load_examples, play, standing_still
from morphbench.tasks import ROBOT_TASKS

CLEAR_MARGIN = 0.5
"""An example must beat standing still by at least this much return (world units)."""


@pytest.fixture
def examples():  # type: ignore[no-untyped-def]
    return load_examples()


def test_every_task_has_an_example(examples) -> None:
    assert set(examples) == set(ROBOT_TASKS)


@pytest.mark.parametrize("name", list(ROBOT_TASKS))
def test_example_beats_standing_still(name: str, examples) -> None:
    example = examples[name]
    outcome = play(example)
    baseline = play(example, standing_still(example.design))
    assert not outcome.unstable
    assert outcome.episode_return >= example.min_return
    assert outcome.episode_return >= baseline.episode_return + CLEAR_MARGIN


def test_walker_reaches_its_goal(examples) -> None:
    outcome = play(examples["Walker-v0"])
    assert outcome.goal_reached and outcome.robot_com[0] > 9.9


def test_pusher_reaches_its_goal(examples) -> None:
    outcome = play(examples["Pusher-v0"])
    assert outcome.goal_reached and outcome.package_com[0] > outcome.robot_com[0]


def test_climber_rises(examples) -> None:
    outcome = play(examples["Climber-v0"])
    assert outcome.robot_com[1] > 0.35 + 0.3  # three voxels above where it started


def test_carrier_keeps_the_package_on(examples) -> None:
    outcome = play(examples["Carrier-v0"])
    assert outcome.package_com[1] > 0.5  # still on the robot, never below the drop threshold
    assert outcome.robot_com[0] > 3.0


def test_catcher_example_beats_standing_still_over_the_random_offsets(examples) -> None:
    example = examples["Catcher-v0"]
    seeds = range(8)  # eight random package-and-peg offsets
    gait = sum(play(example, seed=seed).episode_return for seed in seeds) / len(seeds)
    standing = sum(play(example, standing_still(example.design), seed=seed).episode_return for seed in seeds) / len(seeds)
    assert gait >= standing + CLEAR_MARGIN


def test_upstepper_climbs_onto_the_steps(examples) -> None:
    outcome = play(examples["UpStepper-v0"])
    assert outcome.robot_com[0] > 2.9 and outcome.robot_com[1] > 0.35 + 0.2  # two steps up at least
