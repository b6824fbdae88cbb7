"""Replaying a recorded action sequence open loop (surrogate rollouts and ``keep_actions`` artifacts).

The episode loop itself is :func:`morphbench.core.run_episode` (re-exported here with
:class:`~morphbench.core.Episode`): one definition for the protocols, the tasks' examples and
``bench show``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphbench.core import Episode, run_episode

__all__ = ["Episode", "OpenLoopActions", "run_episode"]


@dataclass(frozen=True)
class OpenLoopActions:
    """A controller that plays a recorded action sequence: row ``t`` at control step ``t``.

    Attributes:
        actions: float32 ``(steps, n_actuators)``; the episode must not outlast it (give
            :func:`run_episode` ``max_steps=len(actions)``).
    """

    actions: np.ndarray

    def __call__(self, observation: np.ndarray, step: int) -> np.ndarray:
        """Open loop: ``observation`` is ignored."""
        return self.actions[step]
