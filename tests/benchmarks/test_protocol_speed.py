"""Speed of the evaluation protocols on the robot tasks, one core.

Run (pinned to one core, benchmarks only; process CPU time is less disturbed by other work on
a shared machine than wall time)::

    taskset -c 1 pytest tests/benchmarks/test_protocol_speed.py --benchmark-only -m '' \
        --benchmark-timer time.process_time --benchmark-columns=min,mean,rounds

* ``test_seconds_per_evaluation``: one full evaluation with each protocol's defaults (PPO with
  :data:`PPO_STEPS` training steps; its cost scales linearly with ``steps``).
* ``test_ppo_against_its_environment``: PPO training with the defaults and with the paper
  preset, with the CPU time its environments spend measured inside the run; ``extra_info``
  holds both step rates and the overhead ratio (PPO's own time per unit of its environments'
  time; target at most 0.5 at the paper preset). (The environment's cost depends on the
  actions, so random actions are no fair baseline: on Walker-v0 they step about 25 % faster
  than PPO's.)
* ``test_ppo_seconds_per_65536_steps``: one evaluation with ``ppo``'s defaults (65 536 steps).
* ``test_paper_preset_seconds_per_design``: one full ``ppo:preset=paper`` evaluation (1001
  updates, 512 512 training steps and up to 21 evaluation episodes, 2 to 6 minutes of CPU each);
  ``extra_info["table_cpu_hours"]`` projects the paper's full table (8 methods x 6 tasks x 3
  seeds x 1000 designs) at this task's cost.
"""

from __future__ import annotations

import time
from functools import partial

import gymnasium
import numpy as np
import pytest

from morphbench.design import DesignSpace
from morphbench.protocols.ars import ARSProtocol
from morphbench.protocols.ppo import PPOProtocol
from morphbench.protocols.sine import SineProtocol
from morphbench.protocols.sine_es import SineESProtocol
from morphbench.registry import TASKS

TASK_NAMES = ("Walker-v0", "Catcher-v0")
PPO_STEPS = 16 * 512
"""Sixteen PPO updates of 4 x 128 steps: enough that per-evaluation setup and the one evaluation
episode weigh little."""
SEED = 1234
ROUNDS = 3
"""Rounds of the PPO benchmark (each the same deterministic work)."""
PRESETS = ("none", "paper")
"""``ppo``'s defaults and the paper's evaluation."""
PAPER_TABLE_DESIGNS = 8 * 6 * 3 * 1000
"""Designs evaluated for the paper's full table: 8 methods x 6 tasks x 3 seeds x 1000 designs."""


@pytest.fixture(scope="module")
def design() -> np.ndarray:
    """A fixed random 5 x 5 design (the first of seed 0's sample)."""
    return DesignSpace().sample(np.random.default_rng(0), 1)[0]


PROTOCOLS = {
    "sine": SineProtocol,
    "sine-es": SineESProtocol,
    "ars": ARSProtocol,
    "ppo": partial(PPOProtocol, steps=PPO_STEPS),
}


@pytest.mark.parametrize("protocol", list(PROTOCOLS))
@pytest.mark.parametrize("task_name", TASK_NAMES)
def test_seconds_per_evaluation(benchmark, task_name, protocol, design):
    task = TASKS.get(task_name)
    instance = PROTOCOLS[protocol]()
    rounds = 5 if protocol == "sine" else 1
    evaluation = benchmark.pedantic(instance.evaluate, args=(task, design, SEED), rounds=rounds, iterations=1)
    benchmark.extra_info["cost_steps"] = instance.cost(task)
    benchmark.extra_info["fitness"] = evaluation.fitness


class TimedTask:
    """Stand-in for ``task`` whose environments add the CPU time of their work to :attr:`seconds`."""

    def __init__(self, task) -> None:
        self.task = task
        self.max_episode_steps = task.max_episode_steps
        self.seconds = 0.0

    def make_env(self, body: np.ndarray, render_mode: str | None = None):
        start = time.process_time()
        env = TimedEnv(self.task.make_env(body, render_mode), self)
        self.seconds += time.process_time() - start
        return env


class TimedEnv(gymnasium.Wrapper):
    """Adds the CPU time of ``step`` and ``reset`` to its :class:`TimedTask`'s clock."""

    def __init__(self, env: gymnasium.Env, clock: TimedTask) -> None:
        super().__init__(env)
        self.clock = clock

    def step(self, action):
        start = time.process_time()
        result = self.env.step(action)
        self.clock.seconds += time.process_time() - start
        return result

    def reset(self, **kwargs):
        start = time.process_time()
        result = self.env.reset(**kwargs)
        self.clock.seconds += time.process_time() - start
        return result


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("task_name", TASK_NAMES)
def test_ppo_against_its_environment(benchmark, task_name, preset, design):
    """PPO training (PPO_STEPS steps, one evaluation episode) against its environments' own time.

    The environments' CPU time inside the run (building, resets, steps) is measured by a
    wrapper; ``extra_info["overhead"]`` is PPO's bookkeeping and learning time per unit of it
    (target at most 0.5), ``ppo_own_seconds`` that time per evaluation, ``env_steps_per_second``
    the environments' own rate inside PPO and ``ppo_steps_per_second`` the rate PPO achieves.
    """
    task = TimedTask(TASKS.get(task_name))
    protocol = PPOProtocol(preset=preset, steps=PPO_STEPS, eval_interval=PPO_STEPS)
    protocol.evaluate(task, design, SEED)  # warm-up: torch's first calls in a process are slow
    task.seconds = 0.0
    evaluation = benchmark.pedantic(protocol.evaluate, args=(task, design, SEED), rounds=ROUNDS, iterations=1)
    steps = evaluation.info["env_steps"]
    total = benchmark.stats.stats.mean
    env = task.seconds / ROUNDS
    benchmark.extra_info["env_steps_per_second"] = steps / env
    benchmark.extra_info["ppo_steps_per_second"] = steps / total
    benchmark.extra_info["ppo_own_seconds"] = total - env
    benchmark.extra_info["overhead"] = (total - env) / env


@pytest.mark.parametrize("task_name", TASK_NAMES)
def test_ppo_seconds_per_65536_steps(benchmark, task_name, design):
    """One evaluation with ``ppo``'s defaults: 65 536 training steps and 3 evaluation episodes."""
    task = TASKS.get(task_name)
    PPOProtocol(steps=1024).evaluate(task, design, SEED)  # warm-up
    evaluation = benchmark.pedantic(PPOProtocol().evaluate, args=(task, design, SEED), rounds=1, iterations=1)
    benchmark.extra_info["env_steps"] = evaluation.info["env_steps"]


@pytest.mark.parametrize("task_name", TASK_NAMES)
def test_paper_preset_seconds_per_design(benchmark, task_name, design):
    """One design under ``ppo:preset=paper``, and the paper's full table projected at its cost."""
    task = TASKS.get(task_name)
    PPOProtocol(steps=1024).evaluate(task, design, SEED)  # warm-up
    protocol = PPOProtocol(preset="paper")
    evaluation = benchmark.pedantic(protocol.evaluate, args=(task, design, SEED), rounds=1, iterations=1)
    seconds = benchmark.stats.stats.mean
    benchmark.extra_info["env_steps"] = evaluation.info["env_steps"]
    benchmark.extra_info["seconds_per_1000_designs"] = 1000 * seconds
    benchmark.extra_info["table_cpu_hours"] = PAPER_TABLE_DESIGNS * seconds / 3600
