"""Observation components of the robot tasks, and the assembler that builds observations from them.

A task declares its observation as a tuple of components (``VoxelEnv.observation_layout``), in
the order Evolution Gym puts them:

* :class:`COMVelocity`: a body's centre-of-mass (COM) velocity, ``(vx, vy)``;
* :class:`COMOffset`: one body's COM minus another's, ``(dx, dy)``;
* :class:`RelativePositions`: a body's points minus a COM, all x then all y (Evolution Gym's
  ``relpos``), ``2 x n_points`` entries;
* :class:`Orientation`: a body's rotation since the start (radians, one entry);
* :class:`Computed`: entries the task writes itself at every step (e.g. UpStepper's terrain).

The first three are linear in the simulator's state, so :class:`ObservationAssembler` gets all
of them, with every body's COM and COM velocity and the sums orientations are computed from, in
one matrix product into a buffer made at construction; the observation is then one gather from
that buffer. Units are world units (a voxel is 0.1) and world units per second.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Union

import numpy as np

from morphbench.sim import rotation_from_products
from morphbench.tasks.worlds import ROBOT

STATE_COLUMNS = 4
"""Columns of the simulator's state: x, y, vx, vy."""
X, Y, VX, VY = range(STATE_COLUMNS)
"""The state's columns by name."""


@dataclass(frozen=True)
class COMVelocity:
    """The COM velocity of ``body``, ``(vx, vy)``."""

    name: str = "velocity"
    body: str = ROBOT


@dataclass(frozen=True)
class COMOffset:
    """The COM of ``body`` minus the COM of ``origin``, ``(dx, dy)``."""

    name: str
    body: str
    origin: str = ROBOT


@dataclass(frozen=True)
class RelativePositions:
    """The points of ``body`` minus the COM of ``origin``: all x, then all y (``2 x n_points``)."""

    name: str = "relpos"
    body: str = ROBOT
    origin: str = ROBOT


@dataclass(frozen=True)
class Orientation:
    """The rotation of ``body`` since the start, one entry: radians in ``[0, 2 pi)``,
    counter-clockwise (:func:`~morphbench.sim.rotation_angle`)."""

    name: str
    body: str = ROBOT


@dataclass(frozen=True)
class Computed:
    """``size`` entries the task writes at every step (``VoxelEnv._write_computed``)."""

    name: str
    size: int


Component = Union[COMVelocity, COMOffset, RelativePositions, Orientation, Computed]
"""Any observation component."""


class BodyGeometry(Protocol):
    """What the assembler needs to know of a simulation (:class:`~morphbench.sim.Simulation`)."""

    @property
    def body_names(self) -> list[str]: ...

    def n_points(self, body: str) -> int: ...

    def orientation_reference(self, body: str) -> np.ndarray: ...


class ObservationAssembler:
    """Turns the simulator's state into the task's measurements and observation, in a few numpy calls.

    Per step, :meth:`measure` takes the ``(n_points_total, 4)`` state and does one matrix product
    into a buffer made here; :meth:`observation` then gathers the observation from that buffer
    and from the computed entries (:attr:`computed`), as a new float32 array.

    Args:
        layout: the observation's components, in order.
        bodies: the simulation whose bodies the components name (its points in body order, the
            order of :attr:`BodyGeometry.body_names`).

    Raises:
        ValueError: a component names a body the world does not have, two components share a
            name, or a computed size is not positive.
    """

    def __init__(self, layout: tuple[Component, ...], bodies: BodyGeometry) -> None:
        names = list(bodies.body_names)
        self._check(layout, names)
        counts = [bodies.n_points(name) for name in names]
        starts = np.cumsum([0, *counts[:-1]]).tolist()
        points = {name: range(start, start + count) for name, start, count in zip(names, starts, counts)}
        self.n_bodies = len(names)
        self.oriented_bodies = tuple(part.body for part in layout if isinstance(part, Orientation))
        """Bodies whose orientation :meth:`measure` returns, in layout order."""
        # the product's rows: every body's COM (mean of its points), then two rows of orientation
        # sums per oriented body (what :meth:`measure` reads back), then the rows of the
        # observation's linear components
        com_of = {}
        for name, count in zip(names, counts):
            com_of[name] = np.zeros(sum(counts))
            com_of[name][points[name]] = 1.0 / count
        rows = list(com_of.values())
        for body in self.oriented_bodies:
            reference = np.zeros((2, sum(counts)))
            reference[:, points[body]] = bodies.orientation_reference(body)
            rows.extend(reference)
        n_measured = len(rows)
        # the buffer: the entries the task or :meth:`measure` write, then the product
        n_written = sum(part.size if isinstance(part, Computed) else 1 for part in layout if isinstance(part, (Orientation, Computed)))

        def entry(row: int, column: int) -> int:
            return n_written + row * STATE_COLUMNS + column

        written = 0
        entries: list[list[int]] = []  # per component, where its values lie in the buffer
        for part in layout:
            if isinstance(part, COMVelocity):
                row = names.index(part.body)
                entries.append([entry(row, VX), entry(row, VY)])
            elif isinstance(part, COMOffset):
                rows.append(com_of[part.body] - com_of[part.origin])
                entries.append([entry(len(rows) - 1, X), entry(len(rows) - 1, Y)])
            elif isinstance(part, RelativePositions):
                span = range(len(rows), len(rows) + len(points[part.body]))
                for point in points[part.body]:
                    rows.append(-com_of[part.origin])
                    rows[-1][point] += 1.0
                entries.append([entry(row, X) for row in span] + [entry(row, Y) for row in span])
            else:
                size = part.size if isinstance(part, Computed) else 1
                entries.append(list(range(written, written + size)))
                written += size
        self._matrix = np.array(rows)
        self._buffer = np.zeros(n_written + len(rows) * STATE_COLUMNS)
        self._product = self._buffer[n_written:].reshape(len(rows), STATE_COLUMNS)
        self._measured = self._product[:n_measured]
        self._gather = np.array([index for indices in entries for index in indices], dtype=np.intp)
        ends = np.cumsum([len(indices) for indices in entries]).tolist()
        self.slices = {part.name: slice(end - len(indices), end) for part, indices, end in zip(layout, entries, ends)}
        """Where each component lies in the observation, by name."""
        self.size = len(self._gather)
        """Entries of the observation."""
        self.computed = {
            part.name: self._buffer[indices[0] : indices[-1] + 1] for part, indices in zip(layout, entries) if isinstance(part, Computed)
        }
        """Writable views of the :class:`Computed` components, by name: the task writes them
        before :meth:`observation`."""
        orientation_entries = [indices[0] for part, indices in zip(layout, entries) if isinstance(part, Orientation)]
        self._orientation_slots = [(self.n_bodies + 2 * number, index) for number, index in enumerate(orientation_entries)]
        """Per observed orientation: the first of its two rows of sums in the product, and its
        entry in the buffer."""

    @staticmethod
    def _check(layout: tuple[Component, ...], bodies: list[str]) -> None:
        if not layout:
            raise ValueError("an observation needs at least one component")
        names = [part.name for part in layout]
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise ValueError(f"observation components must have distinct names, {repeated} repeat")
        for part in layout:
            for role in ("body", "origin"):
                body = getattr(part, role, None)
                if body is not None and body not in bodies:
                    raise ValueError(f"observation component {part.name!r} names {role} {body!r}, not a body of this world {bodies}")
            if isinstance(part, Computed) and part.size < 1:
                raise ValueError(f"computed observation component {part.name!r} needs a positive size, got {part.size}")

    def measure(self, state: np.ndarray) -> tuple[list[list[float]], list[float]]:
        """Measure ``state`` (``(n_points_total, 4)``: x, y, vx, vy of every point, in body order)
        and keep what the next :meth:`observation` gathers.

        Returns:
            ``(coms, orientations)``: every body's ``[x, y, vx, vy]`` of its COM, as Python
            floats (bodies in world order), and the orientation of each of
            :attr:`oriented_bodies` (radians in ``[0, 2 pi)``).
        """
        np.dot(self._matrix, state, out=self._product)
        measured = self._measured.tolist()
        orientations = []
        for row, entry in self._orientation_slots:
            (xx, xy, _, _), (yx, yy, _, _) = measured[row], measured[row + 1]
            angle = rotation_from_products(xx, xy, yx, yy)
            self._buffer[entry] = angle
            orientations.append(angle)
        return measured[: self.n_bodies], orientations

    def observation(self) -> np.ndarray:
        """The observation of the last :meth:`measure` and the computed entries, ``(size,)``
        float32, a new array."""
        return self._buffer.take(self._gather).astype(np.float32)
