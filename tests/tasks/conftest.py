"""Shared designs and a scripted stand-in for the simulator, for exact reward tests."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from morphbench.sim import Instability

BIPED = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])
"""The simulator issue's biped: 36 points, 22 actuators."""
DESIGNS = {
    "biped": BIPED,
    "mixed": np.array([[1, 2, 3, 4, 1], [4, 0, 0, 0, 4], [3, 0, 0, 0, 3], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0]]),
    "single": np.array([[0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [0, 0, 4, 0, 0], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0]]),
    "rect": np.array([[3, 3, 3], [2, 1, 2]]),
}
"""Designs of different shapes and sizes for the space and checker tests."""


class ScriptedSimulation:
    """Stands in for :class:`morphbench.sim.Simulation` with states set by the test.

    Bodies are given as rest point arrays; :meth:`move` schedules what the next :meth:`step`
    does to a body (a translation, a rotation to a given orientation, an instability), so a test
    knows exactly the displacement the environment sees. The orientation is a rigid rotation of
    the body's starting shape about its centre of mass, so the environment measures it from the
    points as it does with the real simulator.
    """

    def __init__(self, bodies: dict[str, np.ndarray]) -> None:
        self._points = {name: np.array(points, dtype=np.float64) for name, points in bodies.items()}
        self._velocity = {name: np.zeros(2) for name in bodies}
        self._shape = {name: points - points.mean(axis=0) for name, points in self._points.items()}
        self._pending: list[tuple[str, np.ndarray, float | None]] = []
        self._unstable_next = False
        self.steps = 0

    def move(self, body: str, dx: float = 0.0, dy: float = 0.0, orientation: float | None = None) -> None:
        """On the next step, translate ``body`` by ``(dx, dy)`` (and turn it to ``orientation``,
        radians counter-clockwise from its starting shape)."""
        self._pending.append((body, np.array([dx, dy]), orientation))

    def place(self, body: str, com: tuple[float, float]) -> None:
        """Move ``body`` now so that its centre of mass is at ``com``."""
        self._points[body] += np.asarray(com) - self.com(body)

    def fail_next_step(self) -> None:
        """Make the next step report an instability."""
        self._unstable_next = True

    def step(self, actions: np.ndarray) -> Instability | None:
        self.steps += 1
        if self._unstable_next:
            return Instability(step=self.steps, time=0.01 * self.steps, body="robot", reason="scripted")
        for name in self._velocity:
            self._velocity[name] = np.zeros(2)
        for body, shift, orientation in self._pending:
            if orientation is not None:
                cos, sin = math.cos(orientation), math.sin(orientation)
                self._points[body] = self.com(body) + self._shape[body] @ np.array([[cos, sin], [-sin, cos]])
            self._points[body] += shift
            self._velocity[body] = shift / 0.01
        self._pending.clear()
        return None

    def com(self, body: str) -> np.ndarray:
        return self._points[body].mean(axis=0)

    def com_velocity(self, body: str) -> np.ndarray:
        return self._velocity[body].copy()

    def n_points(self, body: str) -> int:
        return len(self._points[body])

    def positions(self, body: str | None = None) -> np.ndarray:
        if body is None:  # every body, in world order, as the simulator does
            return np.concatenate(list(self._points.values()))
        return self._points[body].copy()

    def velocities(self, body: str | None = None) -> np.ndarray:
        names = list(self._points) if body is None else [body]
        return np.concatenate([np.tile(self._velocity[name], (len(self._points[name]), 1)) for name in names])

    def state(self) -> np.ndarray:
        return np.concatenate([self.positions(), self.velocities()], axis=1)

    def orientation_reference(self, body: str) -> np.ndarray:
        return self._shape[body].T.copy()


def _script(env) -> ScriptedSimulation:  # type: ignore[no-untyped-def]
    base = env.unwrapped
    bodies = {name: base.sim.positions(name) for name in base.sim.body_names}
    scripted = ScriptedSimulation(bodies)
    base.sim = scripted
    base._read()
    base._track()
    return scripted


@pytest.fixture
def script() -> Callable[..., ScriptedSimulation]:
    """``script(env)`` replaces the (unwrapped, reset) environment's simulator by a scripted one
    in the same state and returns it."""
    return _script


@pytest.fixture
def biped() -> np.ndarray:
    """A fresh copy of the biped design."""
    return BIPED.copy()


@pytest.fixture
def designs() -> dict[str, np.ndarray]:
    """Designs of several shapes and sizes by name."""
    return {name: design.copy() for name, design in DESIGNS.items()}
