"""The harness's rollout service: surrogate rollouts for optimizers, counted but never charged.

:class:`SurrogateRollouts` implements :class:`~morphbench.rollouts.RolloutService` for one run.
It plays an open-loop action sequence on a design in the task's environment, in this process,
from ``env.reset(seed=evaluation seed of (run seed, task, design))``: a pure function of the
run seed and its arguments, so a resumed run that replays its generations gets the same
rollouts. It counts the environment steps it simulates; the harness takes the count of each
generation (:meth:`SurrogateRollouts.take_steps`) and records it with the run
(``RunStore.record_surrogate_rollouts``). :func:`bind_rollouts` hands the service to an optimizer
that asks for it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from morphbench.api import Optimizer
from morphbench.core import run_episode
from morphbench.design import DesignSpace, actuator_count
from morphbench.evaluation import evaluation_seed
from morphbench.protocols._rollout import OpenLoopActions
from morphbench.rollouts import Rollout, RolloutService
from morphbench.tasks.spec import EnvTask, TaskSpec

class SurrogateRollouts(RolloutService):
    """Surrogate rollouts of one run.

    Args:
        run_seed: the run seed (rollout reset seeds derive from it).
        space: the run's design space.
        tasks: the run's tasks by name.
    """

    def __init__(self, run_seed: int, space: DesignSpace, tasks: Mapping[str, TaskSpec]) -> None:
        self.run_seed = int(run_seed)
        self.space = space
        self.tasks = dict(tasks)
        self.pending_steps = 0
        """Environment steps simulated since the last :meth:`take_steps`."""
        self.rollout_count = 0
        """Rollouts played since the last :meth:`take_steps`."""
        self._last: tuple[tuple[str, str], Any] | None = None

    def can_roll_out(self, task: str) -> bool:
        """True when ``task`` is a task of this run with an environment."""
        return isinstance(self.tasks.get(task), EnvTask)

    def _env_task(self, task: str) -> EnvTask:
        if task not in self.tasks:
            raise ValueError(f"rollout: {task!r} is not a task of this run ({', '.join(self.tasks)})")
        if not self.can_roll_out(task):
            raise ValueError(f"rollout: task {task!r} has no environment (a synthetic task); check can_roll_out first")
        spec = self.tasks[task]
        assert isinstance(spec, EnvTask)
        return spec

    def action_width(self, task: str, design: np.ndarray) -> int:
        """The number of actuator voxels of ``design`` (its action columns)."""
        self._env_task(task)
        return actuator_count(design)

    def rollout(self, task: str, design: np.ndarray, actions: np.ndarray) -> Rollout:
        """Play ``actions`` open loop on ``design``; see :class:`~morphbench.rollouts.RolloutService`."""
        spec = self._env_task(task)
        problem = self.space.validate(design) or spec.check(np.asarray(design))
        if problem is not None:
            raise ValueError(f"rollout: invalid design for {task}: {problem}")
        body = np.asarray(design, dtype=np.int64)
        sequence = np.asarray(actions, dtype=np.float32)
        width = self.action_width(task, body)
        if sequence.ndim != 2 or sequence.shape[1] != width or len(sequence) == 0:
            raise ValueError(
                f"rollout: actions must have shape (steps >= 1, {width}) for this design, got {sequence.shape}"
            )
        code = self.space.encode(body)
        episode = run_episode(self._env(spec, code, body), OpenLoopActions(sequence), evaluation_seed(self.run_seed, task, code), len(sequence))
        self.pending_steps += episode.length
        self.rollout_count += 1
        return Rollout(total_reward=episode.episode_return, steps=episode.length, terminated=episode.terminated)

    def _env(self, spec: EnvTask, code: str, body: np.ndarray) -> Any:
        """The environment of the last design rolled out when it is ``body`` again, else a new one.

        Every rollout starts from ``reset(seed=...)``, so a reused environment plays exactly as a
        fresh one (as ``sine-es`` relies on); reuse saves building the world for the error
        estimate's replays of one design.
        """
        key = (spec.name, code)
        if self._last is None or self._last[0] != key:
            if self._last is not None:
                self._last[1].close()
            self._last = (key, spec.make_env(body))
        return self._last[1]

    def take_steps(self) -> tuple[int, int]:
        """(steps, rollouts) since the last call, and reset both counts to zero."""
        taken = (self.pending_steps, self.rollout_count)
        self.pending_steps = self.rollout_count = 0
        return taken


def bind_rollouts(optimizer: Optimizer, run_seed: int, space: DesignSpace, tasks: Mapping[str, TaskSpec]) -> SurrogateRollouts | None:
    """Give ``optimizer`` a rollout service when it asks for one (``uses_rollouts``); return it."""
    if not type(optimizer).uses_rollouts:
        return None
    service = SurrogateRollouts(run_seed, space, tasks)
    optimizer.rollouts = service
    return service
