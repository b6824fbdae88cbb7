"""Open-loop action sequences for optimizers: the ``actions.npz`` artifact and the rollout service.

Two capabilities an optimizer may use without importing the simulator, a task or the harness:

* **Executed actions.** A protocol asked to keep them (its ``keep_actions`` parameter, which
  the harness sets for an optimizer whose :attr:`~morphbench.api.Optimizer.protocol_options`
  ask for it) stores the actions of the evaluation's deterministic rollout as the artifact
  :data:`ACTIONS_ARTIFACT`: an ``.npz`` holding one float32 array ``actions`` of shape
  ``(steps, n_actuators)``, columns in action order (actuator voxels row-major, top row first).
  :func:`encode_actions` writes it and :func:`decode_actions` reads it back; the harness puts
  every artifact of an evaluation into the :class:`~morphbench.api.Result` it tells.
* **Surrogate rollouts.** An optimizer that sets ``uses_rollouts = True`` gets a
  :class:`RolloutService` in its ``rollouts`` attribute (bound by the harness before the first
  ask). :meth:`RolloutService.rollout` plays a given action sequence open loop on a given
  design in a task's environment. Rollouts are not evaluations: they are never charged to the
  budget, but every simulator step they take is counted and recorded with the run (the store's
  ``surrogate_steps`` and the per-generation diagnostics), so the leaderboard can show what a
  method spent on the simulator besides its evaluations.
"""

from __future__ import annotations

import io
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

ACTIONS_ARTIFACT = "actions.npz"
"""Artifact name of an evaluation's executed actions."""
ACTIONS_KEY = "actions"
"""The array's name inside :data:`ACTIONS_ARTIFACT`."""
KEEP_ACTIONS = "keep_actions"
"""The protocol parameter that makes an evaluation keep :data:`ACTIONS_ARTIFACT`."""


def encode_actions(actions: np.ndarray) -> bytes:
    """The ``.npz`` bytes of an action sequence ``(steps, n_actuators)`` (stored as float32),
    compressed: an open-loop gait repeats with its period, and AIEA keeps one per evaluation."""
    array = np.asarray(actions, dtype=np.float32)
    if array.ndim != 2:
        raise ValueError(f"actions must be a 2-D array (steps, n_actuators), got shape {array.shape}")
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **{ACTIONS_KEY: array})
    return buffer.getvalue()


def decode_actions(data: bytes) -> np.ndarray:
    """The action sequence stored by :func:`encode_actions` (float32, ``(steps, n_actuators)``)."""
    with np.load(io.BytesIO(data), allow_pickle=False) as archive:
        return np.asarray(archive[ACTIONS_KEY], dtype=np.float32)


@dataclass(frozen=True)
class Rollout:
    """What one surrogate rollout produced.

    Attributes:
        total_reward: the sum of the rewards (the task's instability penalty included).
        steps: environment steps simulated (at most the sequence's length and the task's
            time limit).
        terminated: the task ended the episode before the sequence ran out.
    """

    total_reward: float
    steps: int
    terminated: bool


class RolloutService(ABC):
    """Open-loop rollouts of given actions on given designs, outside the budget but counted.

    Every rollout of ``design`` on ``task`` starts from ``env.reset(seed=s)`` where ``s`` is the
    evaluation seed of that (run seed, task, design), so a rollout is a pure function of its
    arguments and a run that replays its rollouts gets the same values.
    """

    @abstractmethod
    def can_roll_out(self, task: str) -> bool:
        """True when ``task`` has an environment (robot tasks); False for synthetic tasks."""

    @abstractmethod
    def action_width(self, task: str, design: np.ndarray) -> int:
        """How many action columns ``design`` takes on ``task`` (its actuator voxels)."""

    @abstractmethod
    def rollout(self, task: str, design: np.ndarray, actions: np.ndarray) -> Rollout:
        """Play ``actions`` (``(steps, action_width)``, row ``t`` at control step ``t``) on ``design``.

        The episode ends when the task ends it or when the sequence runs out.

        Raises:
            ValueError: the task has no environment, the design is invalid, or the actions do
                not have the design's width.
        """
