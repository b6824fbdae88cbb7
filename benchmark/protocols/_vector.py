"""A synchronous vector environment that reports only the info of episodes that end.

Gymnasium's ``SyncVectorEnv`` merges every sub-environment's ``info`` dict into arrays at every
step. The robot tasks return three flags per step, and that merging cost about 7 us per
environment step (a tenth of a simulator step) inside PPO, which needs the info of ending
episodes only. :class:`EpisodeEndVectorEnv` steps its sub-environments in lockstep in this
process like ``SyncVectorEnv`` in same-step autoreset mode and returns, as ``infos``, the
gymnasium-style ``final_info`` of the sub-environments whose episode ended on that step
(``{}`` on every other step).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space


class EpisodeEndVectorEnv(VectorEnv):
    """``len(env_fns)`` environments stepped in lockstep, each reset as soon as its episode ends.

    Args:
        env_fns: functions that build the sub-environments (all with the same spaces; Box
            observations).

    Semantics follow gymnasium's ``SyncVectorEnv(env_fns, copy=False,
    autoreset_mode=AutoresetMode.SAME_STEP)``: ``reset(seed=s)`` resets sub-environment ``k``
    with seed ``s + k``; when a sub-environment's episode ends, the returned observation is the
    first of its next episode (reset without a seed, continuing its random generator) and
    ``infos["final_info"]`` holds its last info (arrays plus ``_key`` masks, as gymnasium
    merges them), ``infos["_final_info"]`` marks which sub-environments ended. The returned
    arrays are this object's buffers, overwritten by the next step (copy them to keep them).
    """

    def __init__(self, env_fns: Sequence[Callable[[], gymnasium.Env]]) -> None:
        self.envs = [make() for make in env_fns]
        self.num_envs = len(self.envs)
        first = self.envs[0]
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, self.num_envs)
        self.action_space = batch_space(first.action_space, self.num_envs)
        self._observations = np.zeros(self.observation_space.shape, self.observation_space.dtype)
        self._rewards = np.zeros(self.num_envs, np.float64)
        self._terminations = np.zeros(self.num_envs, np.bool_)
        self._truncations = np.zeros(self.num_envs, np.bool_)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-environment (``k`` with seed ``seed + k``); infos are not merged (``{}``)."""
        for k, env in enumerate(self.envs):
            self._observations[k], _ = env.reset(seed=None if seed is None else seed + k, options=options)
        return self._observations, {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-environment with its row of ``actions``; reset those whose episode ended."""
        ended: list[tuple[int, dict[str, Any]]] = []
        for k, (env, action) in enumerate(zip(self.envs, actions)):
            observation, reward, terminated, truncated, info = env.step(action)
            self._rewards[k], self._terminations[k], self._truncations[k] = reward, terminated, truncated
            if terminated or truncated:
                ended.append((k, info))
                observation, _ = env.reset()
            self._observations[k] = observation
        infos: dict[str, Any] = {}
        if ended:
            final: dict[str, Any] = {}
            mask = np.zeros(self.num_envs, np.bool_)
            for k, info in ended:
                final = self._add_info(final, info, k)
                mask[k] = True
            infos = {"final_info": final, "_final_info": mask}
        return self._observations, self._rewards, self._terminations, self._truncations, infos

    def close_extras(self, **kwargs: Any) -> None:
        """Close every sub-environment."""
        for env in self.envs:
            env.close()
