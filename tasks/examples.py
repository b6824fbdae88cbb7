"""Hand-made designs with simple periodic gaits that solve each task (data in examples.json).

For each robot task ``examples.json`` holds a hand-made design and an open-loop sinusoidal gait
(one period, centre and amplitude, one phase per actuator) tuned offline with CMA-ES on our
simulator (:mod:`morphbench.tasks.tune_examples`), and what the pair achieves against standing
still: the Walker reaches its goal bonus, the Climber rises, the Carrier keeps its package on,
the UpStepper climbs steps, the Catcher gets closer to its package, the Pusher pushes its package
ahead of it to its goal bonus (docs/tasks.md gives the figures). The tests in
tests/tasks/test_examples.py check the claims.

    from morphbench.tasks.examples import load_examples, play

    example = load_examples()["Walker-v0"]
    outcome = play(example)          # one episode from reset(seed=0)
    print(outcome.episode_return, outcome.goal_reached)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import gymnasium
import numpy as np

from morphbench.core import ACTION_CENTRE, ACTION_HALF_RANGE, Controller, SineGait, run_episode
from morphbench.design import actuator_count
from morphbench.tasks.robot_tasks import ROBOT_TASKS

PeriodicGait = SineGait
"""The examples' gait: :class:`morphbench.core.SineGait` (under the name it had here before)."""
GAIT_CENTRE, GAIT_AMPLITUDE = ACTION_CENTRE, ACTION_HALF_RANGE
"""A gait's default centre (1.1) and amplitude (0.5): :data:`morphbench.core.ACTION_CENTRE`
and :data:`~morphbench.core.ACTION_HALF_RANGE`, for an entry of the data file without them."""
STANDING_ACTION = 1.0
"""The command of "standing still": every actuator at its rest length."""

EXAMPLES_FILE = Path(__file__).with_name("examples.json")
"""The examples' data file (package data)."""

__all__ = [
    "EXAMPLES_FILE", "GAIT_AMPLITUDE", "GAIT_CENTRE", "STANDING_ACTION", "Controller", "Example", "Outcome",
    "PeriodicGait", "load_examples", "play", "standing_still",
]


@dataclass(frozen=True)
class Example:
    """A design and a gait for one task, with what they achieve.

    Attributes:
        task: registry name of the task.
        design: the design, ``(rows, cols)`` int.
        gait: the periodic gait.
        claim: what the pair achieves, in words.
        min_return: the episode return (from ``reset(seed=0)``) it reaches at least.
    """

    task: str
    design: np.ndarray
    gait: SineGait
    claim: str
    min_return: float


@dataclass(frozen=True)
class Outcome:
    """What one episode of an example did.

    Attributes:
        episode_return: the sum of the rewards.
        length: steps taken.
        goal_reached: the task's goal bonus was paid.
        unstable: the simulator became unstable.
        robot_com: the robot's final centre of mass ``(x, y)``.
        package_com: the package's final centre of mass, or ``None`` without a package.
    """

    episode_return: float
    length: int
    goal_reached: bool
    unstable: bool
    robot_com: tuple[float, float]
    package_com: tuple[float, float] | None


@lru_cache(maxsize=4)
def load_examples(path: Path = EXAMPLES_FILE) -> dict[str, Example]:
    """The examples of ``path`` (default the package's ``examples.json``) by task name."""
    data = json.loads(Path(path).read_text())
    examples = {}
    for entry in data:
        gait = SineGait(
            period=float(entry["period"]),
            amplitude=float(entry.get("amplitude", GAIT_AMPLITUDE)),
            centre=float(entry.get("centre", GAIT_CENTRE)),
            phases=tuple(float(p) for p in entry["phases"]),
        )
        design = np.array(entry["design"], dtype=np.int64)
        examples[entry["task"]] = Example(entry["task"], design, gait, entry["claim"], float(entry["min_return"]))
    return examples


def play(example: Example, controller: Controller | None = None, seed: int = 0, env: gymnasium.Env | None = None) -> Outcome:
    """One episode of ``example.task`` with the example's design and ``controller`` (default its
    gait; ``standing_still(example.design)`` for the baseline) from ``reset(seed=seed)``.

    ``env`` reuses an environment of the example's task and design (it is not closed).
    """
    controller = controller or example.gait
    own = env is None
    env = ROBOT_TASKS[example.task].make_env(example.design) if env is None else env
    episode = run_episode(env, controller, seed)
    sim = env.unwrapped.sim
    package = tuple(sim.com("package").tolist()) if "package" in sim.body_names else None
    if own:
        env.close()
    return Outcome(
        episode_return=episode.episode_return,
        length=episode.length,
        goal_reached=bool(episode.info.get("goal_reached", False)),
        unstable=episode.unstable,
        robot_com=tuple(sim.com("robot").tolist()),
        package_com=package,
    )


def standing_still(design: np.ndarray) -> Controller:
    """The baseline controller for ``design``: every actuator held at rest length (1.0)."""
    action = np.full(actuator_count(design), STANDING_ACTION, np.float32)
    return lambda observation, step: action
