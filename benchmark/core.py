"""The basics every layer shares, declared once: materials, design shapes, actions, controllers, episodes.

The simulator (:mod:`morphbench.sim`), the tasks, the protocols, the harness and the optimizers
all import these from here; this module imports only the standard library and numpy, so
importing it pulls in nothing else of morphbench, no gymnasium, no torch.

* Materials: the cell ids :data:`EMPTY` 0, :data:`RIGID` 1, :data:`SOFT` 2, :data:`H_ACT` 3,
  :data:`V_ACT` 4 (:data:`MATERIALS`, :data:`ACTUATORS`, :data:`MATERIAL_NAMES`).
* Design shapes: :data:`DEFAULT_SHAPE`, :data:`MAX_SHAPE`, :func:`shape_problem` (why a shape is
  not one) and :func:`parse_shape` (``"5x5"`` to ``(5, 5)``), for ``bench run`` and ``bench show``.
* Actions: one command per actuator in [:data:`ACTION_LOW`, :data:`ACTION_HIGH`] (target edge
  length over rest length), its centre and half-width.
* Controllers: the :data:`Controller` type (observation, step) -> actions, and
  :class:`SineGait`, the open-loop sinusoidal gait of the ``sine`` and ``sine-es`` protocols and
  of the tasks' hand-made examples.
* Episodes: :func:`run_episode` plays one episode of an environment (anything with gymnasium's
  ``reset(seed=...)`` and ``step(action)``) with a controller, for the protocols, the examples
  and ``bench show`` alike; :class:`Episode` is its outcome.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

EMPTY, RIGID, SOFT, H_ACT, V_ACT = 0, 1, 2, 3, 4
MATERIALS: tuple[int, ...] = (EMPTY, RIGID, SOFT, H_ACT, V_ACT)
"""Every material id, in order."""
MATERIAL_NAMES: dict[int, str] = {
    EMPTY: "empty",
    RIGID: "rigid",
    SOFT: "soft",
    H_ACT: "horizontal actuator",
    V_ACT: "vertical actuator",
}
ACTUATORS: tuple[int, ...] = (H_ACT, V_ACT)
"""The actuated materials: one action each, row-major top-down over the design."""

DEFAULT_SHAPE: tuple[int, int] = (5, 5)
"""The design shape of a run that names none."""
MAX_SHAPE: tuple[int, int] = (10, 10)
"""The largest design shape, per side. Sampling draws cells independently and keeps valid
designs; at 10 x 10 about 1 draw in 200 is valid (5 x 5: 1 in 7), beyond it the share halves
with every row or column added, so larger spaces cannot be sampled in reasonable time."""

ACTION_LOW = 0.6
"""Smallest actuator command: target edge length as a fraction of rest length."""
ACTION_HIGH = 1.6
"""Largest actuator command."""
ACTION_CENTRE = 0.5 * (ACTION_LOW + ACTION_HIGH)
"""Mid-point of the action range (1.1): a gait's default centre."""
ACTION_HALF_RANGE = 0.5 * (ACTION_HIGH - ACTION_LOW)
"""Half the action range (0.5): a gait's default amplitude, a sinusoid spanning the full range."""

Controller = Callable[[np.ndarray, int], np.ndarray]
"""A controller maps (observation, control step counted from 0) to the action array."""


def shape_problem(shape: Sequence[int]) -> str | None:
    """Why ``shape`` is not a design shape (two sizes from 1 up to :data:`MAX_SHAPE`), or ``None``."""
    if len(shape) != 2 or min(shape) < 1:
        return f"design shape must be two positive integers, got {tuple(shape)}"
    if shape[0] > MAX_SHAPE[0] or shape[1] > MAX_SHAPE[1]:
        return (f"design shape {shape[0]}x{shape[1]} is larger than the largest, {MAX_SHAPE[0]}x{MAX_SHAPE[1]} "
                "(random valid designs of larger shapes are too rare to sample)")
    return None


def parse_shape(text: str) -> tuple[int, int]:
    """``"5x5"`` (or ``"5X5"``) to ``(5, 5)``; the size limit is :func:`shape_problem`'s to check.

    Raises:
        ValueError: ``text`` is not ``ROWSxCOLS`` with two positive whole numbers.
    """
    rows, sep, cols = text.strip().lower().partition("x")
    if not sep or not rows.isdigit() or not cols.isdigit() or int(rows) < 1 or int(cols) < 1:
        raise ValueError(f"design shape must look like 5x5, got {text!r}")
    return int(rows), int(cols)


@dataclass(frozen=True)
class SineGait:
    """An open-loop gait: one sinusoid per actuator with shared period, amplitude and centre::

        action_i(t) = clip(centre + amplitude * sin(2 pi t / period + phase_i), ACTION_LOW, ACTION_HIGH)

    An amplitude above :data:`ACTION_HALF_RANGE` saturates at the ends of the action range (a
    squarer wave). Actuators are ordered as the environments order their actions: row-major,
    top row first.

    Attributes:
        period: the period in control (environment) steps, > 0.
        amplitude: the sinusoid's amplitude in action units (0.5 spans the whole range).
        centre: the sinusoid's mean in action units.
        phases: per-actuator phase offsets in radians, shape ``(n_actuators,)``.
    """

    period: float
    amplitude: float
    centre: float
    phases: tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "_phase_array", np.asarray(self.phases, np.float64))  # once, not per step

    def action(self, step: int) -> np.ndarray:
        """The actions at control step ``step`` (0-based), float32, shape ``(n_actuators,)``."""
        angle = 2.0 * math.pi * step / self.period + self._phase_array
        values = self.centre + self.amplitude * np.sin(angle)
        return np.clip(values, ACTION_LOW, ACTION_HIGH).astype(np.float32)

    def __call__(self, observation: np.ndarray, step: int) -> np.ndarray:
        """Controller interface: open loop, so ``observation`` is ignored."""
        return self.action(step)

    def to_info(self) -> dict[str, Any]:
        """The gait as JSON data (the inverse of :meth:`from_info`)."""
        data = asdict(self)
        data["phases"] = [float(phase) for phase in self.phases]
        return data

    @classmethod
    def from_info(cls, data: dict[str, Any]) -> SineGait:
        """Rebuild a gait recorded with :meth:`to_info`."""
        return cls(
            period=float(data["period"]),
            amplitude=float(data["amplitude"]),
            centre=float(data["centre"]),
            phases=tuple(float(phase) for phase in data["phases"]),
        )


@dataclass(frozen=True)
class Episode:
    """The outcome of one episode.

    Attributes:
        episode_return: the sum of the rewards.
        length: the number of environment steps taken.
        terminated: the episode ended by the task (goal reached, fell over, simulator unstable)
            rather than by its time limit.
        unstable: the simulator reported an instability (the episode then ends with the task's
            penalty included in the return).
        actions: the actions sent to the environment, float32 ``(length, n_actuators)``, when
            the episode was asked to keep them; else ``None``.
        truncated: the environment's time limit ended the episode.
        info: the ``info`` of the last step (empty when no step was taken).
    """

    episode_return: float
    length: int
    terminated: bool
    unstable: bool
    actions: np.ndarray | None = field(default=None, repr=False, compare=False)
    truncated: bool = False
    info: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def to_info(self) -> dict[str, Any]:
        """The episode as JSON data for an evaluation's ``info``."""
        return {
            "episode_return": self.episode_return,
            "episode_length": self.length,
            "terminated": self.terminated,
            "unstable": self.unstable,
        }


def run_episode(
    env: Any,
    controller: Controller,
    seed: int,
    max_steps: int | None = None,
    keep_actions: bool = False,
    watch: Callable[[int], None] | None = None,
) -> Episode:
    """Play one episode of ``env`` from ``env.reset(seed=seed)`` with ``controller``.

    The episode ends when the environment terminates or truncates it, or after ``max_steps``
    steps (the task's time limit, a guard that keeps the cost bound of every protocol; ``None``:
    no guard). With ``keep_actions`` the episode keeps every action it sent
    (:attr:`Episode.actions`). ``watch``, if given, is called with the steps taken so far after
    the reset (0) and after every step, e.g. to render frames.
    """
    observation, _ = env.reset(seed=int(seed))
    limit = math.inf if max_steps is None else max_steps
    total = 0.0
    terminated = truncated = unstable = False
    steps = 0
    info: dict[str, Any] = {}
    kept: list[np.ndarray] = []
    if watch is not None:
        watch(0)
    while steps < limit and not (terminated or truncated):
        action = controller(observation, steps)
        if keep_actions:
            kept.append(np.asarray(action, dtype=np.float32))
        observation, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        unstable = unstable or bool(info.get("unstable", False))
        steps += 1
        if watch is not None:
            watch(steps)
    actions = np.stack(kept) if kept else None
    return Episode(
        episode_return=total, length=steps, terminated=bool(terminated), unstable=unstable, actions=actions,
        truncated=bool(truncated), info=info,
    )
