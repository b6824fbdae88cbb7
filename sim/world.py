"""The declarative description of a scene: terrain and voxel bodies, placed on the world grid.

World cell ``(x, y)``, counted from the bottom-left, spans ``[0.1 x, 0.1 x + 0.1] x [0.1 y,
0.1 y + 0.1]``. Grids (terrain maps and material grids) are given like designs: row 0 is the
TOP row. Each grid is placed with its bottom-left cell at a world cell ``origin``.

These descriptions are immutable; they hold arrays, so they compare and hash by identity.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from morphbench.core import ACTUATORS, EMPTY, MATERIALS, RIGID, SOFT
from scipy import ndimage

_FOUR_CONNECTED = ndimage.generate_binary_structure(2, 1)


def _as_origin(origin: Sequence[int], what: str) -> tuple[int, int]:
    values = tuple(origin)
    if len(values) != 2 or not all(isinstance(v, (int, np.integer)) for v in values):
        raise ValueError(f"{what} origin must be two integers (world cell x, y), got {origin!r}")
    return int(values[0]), int(values[1])


@dataclass(frozen=True, eq=False)
class Terrain:
    """Fixed voxels (material 5 in Evolution Gym): they never move.

    Attributes:
        cells: boolean array ``(rows, cols)``, True where a fixed voxel is; row 0 is the top.
        origin: world cell ``(x, y)`` of the grid's bottom-left cell.
    """

    cells: np.ndarray
    origin: tuple[int, int] = (0, 0)

    def __post_init__(self) -> None:
        cells = np.asarray(self.cells)
        if cells.ndim != 2 or min(cells.shape) < 1:
            raise ValueError(f"terrain cells must be a non-empty 2-D array, got shape {cells.shape}")
        if cells.dtype != np.bool_:
            if not np.isin(cells, (0, 1)).all():
                raise ValueError("terrain cells must be boolean (or 0/1)")
            cells = cells.astype(bool)
        cells = cells.copy()
        cells.setflags(write=False)
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "origin", _as_origin(self.origin, "terrain"))

    def world_cells(self) -> np.ndarray:
        """World cells ``(x, y)`` of every fixed voxel, shape ``(n, 2)``, int, row-major top-down."""
        rows, cols = np.nonzero(self.cells)
        height = self.cells.shape[0]
        return np.stack([self.origin[0] + cols, self.origin[1] + (height - 1 - rows)], axis=1)


@dataclass(frozen=True, eq=False)
class Body:
    """A free voxel body: the robot, or a passive object such as the 3 x 2 soft package.

    Attributes:
        name: unique name of the body in its world (e.g. ``"robot"``, ``"package"``).
        materials: integer array ``(rows, cols)`` of material ids 0..4, row 0 the top row;
            non-empty cells must be 4-connected. Actuator voxels (3, 4) are driven by
            :meth:`Simulation.step`; a passive object is made of RIGID and SOFT voxels only.
        origin: world cell ``(x, y)`` of the grid's bottom-left cell.
    """

    name: str
    materials: np.ndarray
    origin: tuple[int, int] = (0, 0)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"body name must be a non-empty string, got {self.name!r}")
        materials = np.asarray(self.materials)
        if materials.ndim != 2 or min(materials.shape) < 1:
            raise ValueError(f"body {self.name!r}: materials must be a non-empty 2-D array, got shape {materials.shape}")
        if not (np.issubdtype(materials.dtype, np.integer) or materials.dtype == np.bool_):
            raise ValueError(f"body {self.name!r}: materials must be integers, got dtype {materials.dtype}")
        if not np.isin(materials, MATERIALS).all():
            raise ValueError(f"body {self.name!r}: materials must be ids {MATERIALS}")
        filled = materials != EMPTY
        if not filled.any():
            raise ValueError(f"body {self.name!r} has no voxels")
        _, parts = ndimage.label(filled, structure=_FOUR_CONNECTED)
        if parts > 1:
            raise ValueError(f"body {self.name!r} is disconnected: {parts} separate 4-connected parts")
        materials = materials.astype(np.int64)
        materials.setflags(write=False)
        object.__setattr__(self, "materials", materials)
        object.__setattr__(self, "origin", _as_origin(self.origin, f"body {self.name!r}"))

    @property
    def n_actuators(self) -> int:
        """Number of actuator voxels (materials 3 and 4)."""
        return int(np.isin(self.materials, ACTUATORS).sum())


def package(name: str = "package", origin: Sequence[int] = (0, 0), shape: tuple[int, int] = (2, 3)) -> Body:
    """The soft box of the manipulation tasks: ``shape`` = (rows, cols), SOFT voxels (3 x 2 wide x tall)."""
    return Body(name, np.full(shape, SOFT, dtype=np.int64), tuple(origin))


def rigid_block(name: str, origin: Sequence[int], shape: tuple[int, int]) -> Body:
    """A block of RIGID voxels of ``shape`` = (rows, cols)."""
    return Body(name, np.full(shape, RIGID, dtype=np.int64), tuple(origin))


@dataclass(frozen=True, eq=False)
class World:
    """Everything a :class:`~morphbench.sim.Simulation` is built from.

    Attributes:
        bodies: the free bodies, in a fixed order (the order of their points in the state and
            of their actuators in a command vector).
        terrain: fixed voxel maps (several maps may be given, e.g. ground and pegs; they may
            overlap).
    """

    bodies: tuple[Body, ...]
    terrain: tuple[Terrain, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        bodies = tuple(self.bodies)
        terrain = tuple(self.terrain) if not isinstance(self.terrain, Terrain) else (self.terrain,)
        if not bodies:
            raise ValueError("a world needs at least one body")
        for item in bodies:
            if not isinstance(item, Body):
                raise TypeError(f"world bodies must be Body instances, got {type(item).__name__}")
        for item in terrain:
            if not isinstance(item, Terrain):
                raise TypeError(f"world terrain must be Terrain instances, got {type(item).__name__}")
        names = [b.name for b in bodies]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"body names must be unique, repeated: {duplicates}")
        object.__setattr__(self, "bodies", bodies)
        object.__setattr__(self, "terrain", terrain)
        self._check_overlaps()

    def _check_overlaps(self) -> None:
        occupied: dict[tuple[int, int], str] = {}
        for item in self.terrain:
            for x, y in item.world_cells().tolist():
                occupied[(x, y)] = "terrain"
        for body in self.bodies:
            rows, cols = np.nonzero(body.materials != EMPTY)
            height = body.materials.shape[0]
            for x, y in zip((body.origin[0] + cols).tolist(), (body.origin[1] + height - 1 - rows).tolist()):
                other = occupied.get((x, y))
                if other is not None:
                    raise ValueError(f"body {body.name!r} overlaps {other} at world cell ({x}, {y})")
                occupied[(x, y)] = f"body {body.name!r}"

    def terrain_cells(self) -> np.ndarray:
        """Sorted unique world cells ``(x, y)`` of all fixed voxels, shape ``(n, 2)``."""
        if not self.terrain:
            return np.zeros((0, 2), dtype=np.int64)
        cells = np.concatenate([t.world_cells() for t in self.terrain])
        return np.unique(cells, axis=0)

    def body(self, name: str) -> Body:
        """The body called ``name``; ``KeyError`` naming the known bodies otherwise."""
        for item in self.bodies:
            if item.name == name:
                return item
        raise KeyError(f"no body {name!r}; bodies are {[b.name for b in self.bodies]}")


def flat_ground(width: int, height: int = 1, origin: Sequence[int] = (0, 0)) -> Terrain:
    """A solid rectangle of fixed voxels ``width`` x ``height`` cells (Walker's ground is 100 x 1)."""
    return Terrain(np.ones((height, width), dtype=bool), tuple(origin))


def terrain_from_heights(heights: Sequence[int], origin: Sequence[int] = (0, 0)) -> Terrain:
    """Terrain whose column ``i`` is filled from the bottom up to ``heights[i]`` cells (>= 0)."""
    heights = np.asarray(heights, dtype=np.int64)
    if heights.ndim != 1 or heights.size == 0 or (heights < 0).any():
        raise ValueError("heights must be a non-empty sequence of non-negative integers")
    top = max(int(heights.max()), 1)
    levels = np.arange(top)[::-1, None]
    return Terrain(levels < heights[None, :], tuple(origin))
