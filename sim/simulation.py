"""The simulation: a :class:`~morphbench.sim.world.World` turned into a pymunk space and stepped.

Every voxel corner is a pymunk point body (mass :data:`POINT_MASS`, no rotation); surface points
carry a contact circle. Edges and diagonals are ``DampedSpring`` constraints; every edge (and
a rigid voxel's diagonals) also has a ``SlideJoint`` holding its length within the limits.
Terrain is a set of static segments. State is read in one batch call after every control step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymunk

from morphbench.sim.constants import (
    ACTION_RANGE,
    CONTACT_CORRECTION,
    CONTACT_RADIUS,
    CONTACT_SLOP,
    CONTROL_DT,
    DAMPING_RATIO,
    DEFORMATION_CHECK_INTERVAL,
    DIAGONAL_INSTABILITY_STRAIN,
    GRAVITY,
    INSTABILITY_STRAIN,
    LIMIT_CORRECTION,
    LINEAR_DRAG,
    MAX_MAGNITUDE,
    POINT_MASS,
    SHAPE_FRICTION,
    SOFT_EDGE_STIFFNESS,
    SOLVER_ITERATIONS,
    SUBSTEP_DT,
    TERRAIN_CLEARANCE,
    VOXEL,
)
from morphbench.sim.lattice import Lattice, build_lattice
from morphbench.sim.measures import centred_offsets, rotation_angle
from morphbench.sim.stepping import DeformationBounds, make_stepper
from morphbench.sim.terrain import terrain_segments
from morphbench.sim.world import World

_LIMIT_BIAS = (1.0 - LIMIT_CORRECTION) ** (1.0 / SUBSTEP_DT)
_CONTACT_BIAS = (1.0 - CONTACT_CORRECTION) ** (1.0 / SUBSTEP_DT)
_SPACE_DAMPING = math.exp(-LINEAR_DRAG)
_REDUCED_MASS = POINT_MASS / 2.0
"""Reduced mass of two points joined by a spring: sets its critical damping."""


@dataclass(frozen=True)
class Instability:
    """Why and when a simulation stopped being trustworthy.

    Attributes:
        step: control step (1-based) after which it was detected.
        time: simulated time at detection (s).
        body: name of the first body found unstable.
        reason: what was found, e.g. ``"non-finite state"``, ``"edge strain 1.71 beyond [0.5, 1.6]"``.
    """

    step: int
    time: float
    body: str
    reason: str


@dataclass(frozen=True, eq=False)
class _BodySlice:
    name: str
    lattice: Lattice
    points: slice
    actions: slice
    origin: np.ndarray  # world position of the grid's bottom-left corner


class Simulation:
    """A soft-voxel world stepped at a fixed control rate.

    Args:
        world: the scene (bodies and terrain).

    The command vector of :meth:`step` holds one value per actuator voxel of every body, bodies
    in world order, each body's actuators row-major top-down (a world usually has one actuated
    body, the robot). State arrays list each body's points in row-major top-down corner order
    (see :mod:`morphbench.sim.lattice`); all positions are world units, velocities world units
    per second.

    Attributes:
        world: the scene this simulation was built from.
        action_size: length of the command vector (actuators of all bodies).
        n_points_total: number of points of all bodies (rows of ``positions()``).
    """

    def __init__(self, world: World) -> None:
        if not isinstance(world, World):
            raise TypeError(f"Simulation needs a World, got {type(world).__name__}")
        self.world = world
        slices: list[_BodySlice] = []
        point_start = action_start = 0
        for body in world.bodies:
            lattice = build_lattice(body.materials)
            origin = np.array(body.origin, dtype=np.float64) * VOXEL
            slices.append(
                _BodySlice(
                    body.name,
                    lattice,
                    slice(point_start, point_start + lattice.n_points),
                    slice(action_start, action_start + lattice.n_actuators),
                    origin,
                )
            )
            point_start += lattice.n_points
            action_start += lattice.n_actuators
        self._bodies = tuple(slices)
        self._by_name = {s.name: s for s in slices}
        self.n_points_total = point_start
        self.action_size = action_start
        self._command = np.zeros(action_start)
        """The last commands, clipped (a buffer reused by every step)."""
        self._gather_springs()
        self._segments = terrain_segments(
            world.terrain_cells(), inset_x=CONTACT_RADIUS, inset_y=CONTACT_RADIUS - TERRAIN_CLEARANCE
        )
        # every body starts the terrain clearance above its grid placement, so a body placed on
        # the terrain starts in resting contact with it instead of overlapping it
        lift = np.array([0.0, TERRAIN_CLEARANCE])
        self._initial_positions = np.concatenate([s.origin + lift + s.lattice.rest * VOXEL for s in slices])
        self._reference = {s.name: centred_offsets(self._initial_positions[s.points]) for s in slices}
        # construction inputs as Python rows, converted once for every reset
        surface = np.concatenate([s.lattice.surface for s in slices])
        self._point_rows = list(zip(self._initial_positions.tolist(), surface.tolist()))
        self._spring_rows = list(
            zip(
                self._spring_pairs.tolist(),
                self._spring_rest.tolist(),
                self._spring_stiffness.tolist(),
                self._spring_damping.tolist(),
                self._spring_limits.tolist(),
            )
        )
        self._pristine = False
        self.reset()

    # ------------------------------------------------------------------ construction
    def _gather_springs(self) -> None:
        """Global spring arrays: every body's edges (bodies in order), then every body's diagonals."""
        edge_parts: list[dict[str, np.ndarray]] = []
        diagonal_parts: list[dict[str, np.ndarray]] = []
        edge_start = 0
        driven, drive_blocks = [], []
        for number, s in enumerate(self._bodies):
            lat = s.lattice
            for part, rows, bounds in (
                (edge_parts, slice(0, lat.n_edges), INSTABILITY_STRAIN),
                (diagonal_parts, slice(lat.n_edges, None), DIAGONAL_INSTABILITY_STRAIN),
            ):
                count = len(lat.springs[rows])
                part.append(
                    dict(
                        pairs=lat.springs[rows] + s.points.start,
                        rest=lat.rest_lengths[rows] * VOXEL,
                        ratio=lat.stiffness_ratio[rows],
                        limits=lat.limits[rows],
                        bounds=np.tile(bounds, (count, 1)),
                        body=np.full(count, number),
                    )
                )
            driven.append(lat.driven + edge_start)
            drive_blocks.append(lat.drive)
            edge_start += lat.n_edges
        self._n_edges = edge_start
        merged = {key: np.concatenate([p[key] for p in edge_parts + diagonal_parts]) for key in edge_parts[0]}
        self._spring_pairs = merged["pairs"].astype(np.int64)
        self._spring_rest = merged["rest"]
        self._spring_stiffness = SOFT_EDGE_STIFFNESS * merged["ratio"]
        self._spring_damping = DAMPING_RATIO * 2.0 * np.sqrt(self._spring_stiffness * _REDUCED_MASS)
        self._spring_limits = merged["limits"]
        self._spring_body = merged["body"]
        self._voxel_body = np.concatenate([np.full(len(s.lattice.voxels), i) for i, s in enumerate(self._bodies)])
        # row i of this matrix maps point positions to (points[b] - points[a]) / rest of spring i;
        # diagonal rows come per voxel as bottom-left -> top-right, then bottom-right -> top-left
        difference = np.zeros((len(self._spring_pairs), self.n_points_total))
        rows = np.arange(len(self._spring_pairs))
        difference[rows, self._spring_pairs[:, 1]] += 1.0 / self._spring_rest
        difference[rows, self._spring_pairs[:, 0]] -= 1.0 / self._spring_rest
        self._strain_matrix = difference
        self._strain_low_sq = merged["bounds"][:, 0] ** 2
        self._strain_high_sq = merged["bounds"][:, 1] ** 2
        self._bounds = DeformationBounds(
            np.ascontiguousarray(self._spring_pairs),
            1.0 / self._spring_rest,
            self._strain_low_sq,
            self._strain_high_sq,
            self._n_edges,
        )
        self._driven = np.concatenate(driven).astype(np.int64)
        drive = np.zeros((len(self._driven), self.action_size))
        row = col = 0
        for block in drive_blocks:
            drive[row : row + block.shape[0], col : col + block.shape[1]] = block
            row += block.shape[0]
            col += block.shape[1]
        # command -> target rest length (world units) of every driven edge
        self._drive_lengths = drive * self._spring_rest[self._driven][:, None]
        self._mean_weights = {s.name: np.full(s.lattice.n_points, 1.0 / s.lattice.n_points) for s in self._bodies}

    def _build_space(self) -> None:
        space = pymunk.Space()
        space.gravity = (0.0, -GRAVITY)
        space.iterations = SOLVER_ITERATIONS
        space.collision_slop = CONTACT_SLOP
        space.collision_bias = _CONTACT_BIAS
        space.damping = _SPACE_DAMPING
        objects: list[object] = []
        points: list[pymunk.Body] = []
        for (x, y), on_surface in self._point_rows:
            point = pymunk.Body(POINT_MASS, math.inf)
            point.position = (x, y)
            points.append(point)
            objects.append(point)
            if on_surface:
                circle = pymunk.Circle(point, CONTACT_RADIUS)
                circle.friction = SHAPE_FRICTION
                objects.append(circle)
        springs: list[pymunk.DampedSpring] = []
        for (a, b), rest, k, c, (low, high) in self._spring_rows:
            spring = pymunk.DampedSpring(points[a], points[b], (0.0, 0.0), (0.0, 0.0), rest, k, c)
            springs.append(spring)
            objects.append(spring)
            limit = pymunk.SlideJoint(points[a], points[b], (0.0, 0.0), (0.0, 0.0), low * rest, high * rest)
            limit.error_bias = _LIMIT_BIAS
            objects.append(limit)
        for (x0, y0), (x1, y1) in self._segments.tolist():
            segment = pymunk.Segment(space.static_body, (x0, y0), (x1, y1), 0.0)
            segment.friction = SHAPE_FRICTION
            objects.append(segment)
        space.add(*objects)
        self._space = space
        self._points = points
        self._springs = springs
        self._stepper = make_stepper(space, points, [springs[i] for i in self._driven.tolist()], self._bounds)
        self._pristine = True
        """Nothing has stepped or been handed the space since this build: it is a fresh build."""

    # ------------------------------------------------------------------ stepping
    def reset(self) -> None:
        """Return to the initial state of the world (bit-identical to a fresh build).

        A simulation still as built (no step, its :attr:`space` never handed out) is kept as it
        is: an environment resets right after building its simulation, and building the world is
        a sixth of a `sine` evaluation.
        """
        if not self._pristine:
            self._build_space()
        self._steps = 0
        self._instability: Instability | None = None
        self._after_read(self._stepper.read())

    def step(self, actions: Sequence[float] | np.ndarray | None = None) -> Instability | None:
        """Advance one control step (:data:`CONTROL_DT` seconds, :data:`SUBSTEPS` pymunk steps).

        Args:
            actions: ``(action_size,)`` commands, one per actuator (see the class docstring);
                each is the target length of the actuator's driven edges as a fraction of rest
                length, clipped to [0.6, 1.6]. Targets persist: ``None`` keeps the current ones
                (the rest lengths until a first command).

        Returns:
            ``None`` while the simulation is stable, else the :class:`Instability` found (also
            kept in :attr:`instability`); once unstable, further steps do nothing.

        Raises:
            ValueError: wrong length, non-numeric or NaN commands.
        """
        self._pristine = False
        set_lengths = actions is not None
        if set_lengths:
            self._set_targets(actions)
        if self._instability is not None:
            if set_lengths and not self._stepper.set_lengths():
                self._refuse_nan()
            return self._instability
        finite = self._stepper.advance(set_lengths)
        if finite is None:
            self._refuse_nan()
        self._steps += 1
        self._after_read(finite)
        return self._instability

    def _set_targets(self, actions: Sequence[float] | np.ndarray) -> None:
        """Validate and clip the commands, and write the driven edges' target lengths into the
        stepper's :attr:`~morphbench.sim.stepping.Stepper.lengths` (set by the next advance)."""
        try:
            command = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise ValueError(f"actions must be numbers: {error}") from None
        if command.shape != (self.action_size,):
            raise ValueError(f"expected {self.action_size} actions (one per actuator), got shape {command.shape}")
        clipped = self._command  # in place: NaN stays NaN
        np.minimum(np.maximum(command, ACTION_RANGE[0], out=clipped), ACTION_RANGE[1], out=clipped)
        np.matmul(self._drive_lengths, self._command, out=self._stepper.lengths)

    def _refuse_nan(self) -> None:
        """Every actuator drives an edge, so a NaN command gives a NaN target: name the command."""
        raise ValueError(f"actions contain NaN at index {int(np.argmax(np.isnan(self._command)))}")

    def _after_read(self, finite: bool) -> None:
        """Take the stepper's new state and look for an instability in it: finiteness (which
        the stepper reports) after every step, deformation every few steps, where the exact test
        runs unless the stepper's pre-check finds the state clearly sound."""
        self._state = self._stepper.state()
        if self._instability is None:
            if not finite:
                self._instability = self._diagnose(self._state)
            elif self._steps % DEFORMATION_CHECK_INTERVAL == 0 and not self._stepper.clearly_sound():
                self._instability = self._check(self._state)

    def _check(self, state: np.ndarray) -> Instability | None:
        """Find an instability in a finite state: magnitude, strains and voxel orientation; every
        test is written so that NaN fails it.

        Args:
            state: ``(n_points, 4)`` positions and velocities, all finite.
        """
        if not np.abs(state).max() <= MAX_MAGNITUDE:
            return self._diagnose(state)
        strains = self._strain_matrix @ state[:, :2]
        strain_sq = np.einsum("ij,ij->i", strains, strains)
        in_bounds = ((strain_sq - self._strain_low_sq) * (self._strain_high_sq - strain_sq)).min() >= 0.0
        diagonals = strains[self._n_edges :].reshape(-1, 4)  # per voxel: d1x, d1y, d2x, d2y
        area = diagonals[:, 0] * diagonals[:, 3] - diagonals[:, 1] * diagonals[:, 2]
        if in_bounds and area.min() > 0.0:
            return None
        return self._diagnose(state)

    def _diagnose(self, state: np.ndarray) -> Instability:
        """Name the first failed test of :meth:`_check` (off the hot path)."""
        with np.errstate(all="ignore"):  # the state may hold inf, NaN or near-overflow values
            return self._name_failure(state)

    def _name_failure(self, state: np.ndarray) -> Instability:
        finite = np.isfinite(state).all(axis=1)
        if not finite.all():
            return self._report(self._body_of_point(int(np.argmin(finite))), "non-finite state")
        magnitude = np.abs(state).max(axis=1)
        if magnitude.max() > MAX_MAGNITUDE:
            worst = int(np.argmax(magnitude))
            return self._report(self._body_of_point(worst), f"state value {magnitude[worst]:.3g} beyond {MAX_MAGNITUDE:g}")
        strains = self._strain_matrix @ state[:, :2]
        strain_sq = np.einsum("ij,ij->i", strains, strains)
        broken = (strain_sq < self._strain_low_sq) | (strain_sq > self._strain_high_sq)
        if broken.any():
            spring = int(np.argmax(broken))
            kind = "edge" if spring < self._n_edges else "diagonal"
            low, high = math.sqrt(self._strain_low_sq[spring]), math.sqrt(self._strain_high_sq[spring])
            return self._report(
                self._bodies[self._spring_body[spring]].name,
                f"{kind} strain {math.sqrt(strain_sq[spring]):.3g} beyond [{low:.3g}, {high:.3g}]",
            )
        diagonals = strains[self._n_edges :].reshape(-1, 4)
        area = diagonals[:, 0] * diagonals[:, 3] - diagonals[:, 1] * diagonals[:, 2]
        voxel = int(np.argmin(area))
        if not area[voxel] > 0.0:
            return self._report(self._bodies[self._voxel_body[voxel]].name, "a voxel turned inside out")
        return self._report(self._bodies[0].name, "failed the stability checks")  # not reached

    def _body_of_point(self, point: int) -> str:
        for s in self._bodies:
            if s.points.start <= point < s.points.stop:
                return s.name
        raise IndexError(point)

    def _report(self, body: str, reason: str) -> Instability:
        return Instability(step=self._steps, time=self.time, body=body, reason=reason)

    # ------------------------------------------------------------------ state access
    @property
    def time(self) -> float:
        """Simulated time since the last reset (s)."""
        return self._steps * CONTROL_DT

    @property
    def steps(self) -> int:
        """Control steps since the last reset."""
        return self._steps

    @property
    def instability(self) -> Instability | None:
        """The first instability found since the last reset, or ``None``."""
        return self._instability

    @property
    def unstable(self) -> bool:
        """True once an instability has been found (until :meth:`reset`)."""
        return self._instability is not None

    @property
    def body_names(self) -> tuple[str, ...]:
        """Names of the bodies in world order."""
        return tuple(s.name for s in self._bodies)

    def _slice(self, body: str) -> _BodySlice:
        try:
            return self._by_name[body]
        except KeyError:
            raise KeyError(f"no body {body!r}; bodies are {list(self._by_name)}") from None

    def lattice(self, body: str) -> Lattice:
        """The :class:`Lattice` (topology, rest geometry, materials) of a body."""
        return self._slice(body).lattice

    def n_points(self, body: str) -> int:
        """Number of point masses of a body."""
        return self._slice(body).lattice.n_points

    def n_actuators(self, body: str) -> int:
        """Number of actuators (commands) of a body."""
        return self._slice(body).lattice.n_actuators

    def action_slice(self, body: str) -> slice:
        """Where a body's commands sit in the vector given to :meth:`step`."""
        return self._slice(body).actions

    def edge_targets(self, body: str) -> np.ndarray:
        """Current target length of each edge of a body as a fraction of its rest length,
        ``(n_edges,)`` in :attr:`Lattice.edges` order (1.0 for edges no actuator drives).
        Reads every spring: for inspection, not for the hot path."""
        s = self._slice(body)
        start = sum(other.lattice.n_edges for other in self._bodies[: self._bodies.index(s)])
        rows = range(start, start + s.lattice.n_edges)
        return np.array([self._springs[i].rest_length / self._spring_rest[i] for i in rows])

    def state(self) -> np.ndarray:
        """Every point's position and velocity, ``(n_points_total, 4)``: x, y (world units), vx, vy
        (world units / s); points in body order (see :meth:`n_points`).

        The simulator's own read-only array, without a copy: every step and reset makes a new
        one, so an array read earlier keeps the state it had.
        """
        return self._state

    def positions(self, body: str | None = None) -> np.ndarray:
        """Point positions, ``(n_points, 2)`` world units, a copy; all bodies when ``body`` is None."""
        if body is None:
            return self._state[:, :2].copy()
        return self._state[self._slice(body).points, :2].copy()

    def velocities(self, body: str | None = None) -> np.ndarray:
        """Point velocities, ``(n_points, 2)`` world units / s, a copy; all bodies when ``body`` is None."""
        if body is None:
            return self._state[:, 2:].copy()
        return self._state[self._slice(body).points, 2:].copy()

    def com(self, body: str) -> np.ndarray:
        """Centre of mass (mean of the points, all of equal mass), ``(2,)`` world units."""
        points = self._slice(body).points
        return self._mean_weights[body] @ self._state[points, :2]

    def com_velocity(self, body: str) -> np.ndarray:
        """Velocity of the centre of mass, ``(2,)`` world units / s."""
        points = self._slice(body).points
        return self._mean_weights[body] @ self._state[points, 2:]

    def orientation(self, body: str) -> float:
        """Rotation of a body since the start, radians in [0, 2 pi), counter-clockwise (upright
        0, on its left side pi / 2, on its right side 3 pi / 2); see :func:`rotation_angle`."""
        return rotation_angle(self._reference[body], self._state[self._slice(body).points, :2])

    def orientation_reference(self, body: str) -> np.ndarray:
        """The reference :meth:`orientation` compares a body's points with: its initial offsets
        from its centre of mass, ``(2, n_points)`` (a copy; see :func:`centred_offsets`)."""
        return self._reference[self._slice(body).name].copy()

    def voxel_polygons(self, body: str) -> np.ndarray:
        """Current corners of each voxel, ``(n_voxels, 4, 2)`` world units, counter-clockwise
        from the bottom-left (voxels row-major top-down, see :attr:`Lattice.voxel_materials`)."""
        s = self._slice(body)
        return self._state[s.points, :2][s.lattice.voxels]

    def terrain_cells(self) -> np.ndarray:
        """World cells ``(x, y)`` of every fixed voxel, ``(n, 2)`` int (for drawing)."""
        return self.world.terrain_cells()

    def terrain_segments(self) -> np.ndarray:
        """The contact segments of the terrain, ``(n, 2, 2)`` world units: side faces set back
        from the true surface by the contact radius, top and bottom faces by the contact radius
        less :data:`TERRAIN_CLEARANCE`."""
        return self._segments.copy()

    @property
    def space(self) -> pymunk.Space:
        """The underlying pymunk space (read-only use: for measurements and debugging)."""
        self._pristine = False
        return self._space
