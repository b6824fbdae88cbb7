"""Task worlds as data: one JSON file per world in this folder, read into a :class:`WorldSpec`.

A world file describes, in world cells (a cell is 0.1 x 0.1 world units, counted from the
bottom-left), everything of a task's scene except the robot's design::

    {
      "description": "one line",
      "terrain": [                                   # fixed voxels, any number of items
        {"type": "box", "cell": [x, y], "size": [width, height]},
        {"type": "columns", "cell": [x, y], "runs": [[width, height], ...]},
        {"type": "map", "cell": [x, y], "rows": ["#..#", "####"]}      # top row first
      ],
      "robot": [x, y],                               # world cell of the design's bottom-left cell
      "objects": [                                   # passive free bodies (optional)
        {"name": "package", "material": "soft", "cell": [x, y], "size": [width, height]}
      ],
      "random_offset": {"x": [low, high], "y": [low, high]},          # optional, inclusive
      "camera": {"size": [width, height], "track": ["robot", ...], "floor": 0}
    }

``columns`` fills column ``x + i`` from ``y`` up by the run's height, runs laid left to right.
Items (terrain or objects) marked ``"offset": true`` are shifted by one random integer offset
``(ox, oy)``, drawn uniformly from ``random_offset`` at every reset (Catcher's pegs and package).
Any item may carry a ``"name"`` (for documentation and error messages).

The camera frames ``size`` cells around the mean centre of mass of the tracked bodies; its view
never goes below the world y ``floor`` (in cells, default 0: the ground stays in the picture).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from morphbench.core import MATERIAL_NAMES
from morphbench.sim import Body, Terrain, World

ROBOT = "robot"
"""Name of the robot's body in every task world."""

_MATERIAL_IDS = {name: material for material, name in MATERIAL_NAMES.items()}
_TERRAIN_TYPES = ("box", "columns", "map")
_MAP_FILLED = "#"


class WorldFileError(ValueError):
    """A world file is malformed; the message names the file and the offending item."""


@dataclass(frozen=True)
class Placed:
    """One item of a world file: a grid placed at a world cell.

    Attributes:
        name: the item's name (objects: their body name).
        cells: ``(rows, cols)`` grid, top row first: booleans for terrain, material ids for objects.
        cell: world cell ``(x, y)`` of the grid's bottom-left cell before any offset.
        offset: True when the item moves with the random offset.
    """

    name: str
    cells: np.ndarray
    cell: tuple[int, int]
    offset: bool = False

    def origin(self, offset: tuple[int, int]) -> tuple[int, int]:
        """The item's bottom-left world cell under the random ``offset``."""
        if not self.offset:
            return self.cell
        return self.cell[0] + offset[0], self.cell[1] + offset[1]


@dataclass(frozen=True)
class Camera:
    """How the renderer frames a world.

    Attributes:
        size: ``(width, height)`` of the view in cells.
        track: names of the bodies whose mean centre of mass the view is centred on.
        floor: the lowest world cell row the view may show (it never scrolls below it).
    """

    size: tuple[int, int]
    track: tuple[str, ...] = (ROBOT,)
    floor: int = 0


@dataclass(frozen=True)
class WorldSpec:
    """A task world read from a world file; :meth:`build` turns it into a simulator World.

    Attributes:
        name: the file's stem (e.g. ``"walker"``).
        description: one line about the scene.
        terrain: the fixed-voxel items.
        robot_cell: world cell ``(x, y)`` of the robot design's bottom-left cell.
        objects: the passive bodies, in world order after the robot.
        offset_range: inclusive ``((x_low, x_high), (y_low, y_high))`` of the random offset, or
            ``None`` when the world has no randomness.
        camera: the renderer's framing.
    """

    name: str
    description: str
    terrain: tuple[Placed, ...]
    robot_cell: tuple[int, int]
    objects: tuple[Placed, ...] = ()
    offset_range: tuple[tuple[int, int], tuple[int, int]] | None = None
    camera: Camera = field(default_factory=lambda: Camera((40, 20)))

    @property
    def offsets(self) -> list[tuple[int, int]]:
        """Every possible random offset (just ``(0, 0)`` for a world without randomness)."""
        if self.offset_range is None:
            return [(0, 0)]
        (x_low, x_high), (y_low, y_high) = self.offset_range
        return [(x, y) for x in range(x_low, x_high + 1) for y in range(y_low, y_high + 1)]

    def draw_offset(self, rng: np.random.Generator) -> tuple[int, int]:
        """One random offset drawn uniformly from :attr:`offset_range` with ``rng``."""
        if self.offset_range is None:
            return (0, 0)
        (x_low, x_high), (y_low, y_high) = self.offset_range
        return int(rng.integers(x_low, x_high + 1)), int(rng.integers(y_low, y_high + 1))

    def build(self, design: np.ndarray, offset: tuple[int, int] = (0, 0)) -> World:
        """The simulator world with ``design`` as the robot, items shifted by ``offset``.

        Raises:
            ValueError: the robot overlaps the terrain or an object (the simulator's message).
        """
        bodies = [Body(ROBOT, np.asarray(design), self.robot_cell)]
        bodies += [Body(item.name, item.cells, item.origin(offset)) for item in self.objects]
        terrain = tuple(Terrain(item.cells, item.origin(offset)) for item in self.terrain)
        return World(bodies=tuple(bodies), terrain=terrain)


def _pair(value: Any, what: str) -> tuple[int, int]:
    if not (isinstance(value, Sequence) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
        raise WorldFileError(f"{what} must be two integers, got {value!r}")
    return int(value[0]), int(value[1])


def _size(value: Any, what: str) -> tuple[int, int]:
    width, height = _pair(value, what)
    if width < 1 or height < 1:
        raise WorldFileError(f"{what} must be positive, got {value!r}")
    return width, height


def _terrain_grid(item: Mapping[str, Any], what: str) -> np.ndarray:
    kind = item.get("type")
    if kind == "box":
        width, height = _size(item.get("size"), f"{what} size")
        return np.ones((height, width), dtype=bool)
    if kind == "columns":
        runs = item.get("runs")
        if not isinstance(runs, Sequence) or not runs:
            raise WorldFileError(f"{what} runs must be a non-empty list of [width, height]")
        heights = np.concatenate([np.full(w, h) for w, h in (_size(run, f"{what} run") for run in runs)])
        return np.arange(int(heights.max()))[::-1, None] < heights[None, :]
    if kind == "map":
        rows = item.get("rows")
        if not isinstance(rows, Sequence) or not rows or not all(isinstance(r, str) for r in rows):
            raise WorldFileError(f"{what} rows must be a non-empty list of strings")
        if len({len(row) for row in rows}) != 1:
            raise WorldFileError(f"{what} rows must all have the same length")
        grid = np.array([[char == _MAP_FILLED for char in row] for row in rows], dtype=bool)
        if not grid.any():
            raise WorldFileError(f"{what} map has no '{_MAP_FILLED}' cell")
        return grid
    raise WorldFileError(f"{what} has type {kind!r}; terrain types are {', '.join(_TERRAIN_TYPES)}")


def _object(item: Mapping[str, Any], what: str) -> Placed:
    name = item.get("name")
    if not isinstance(name, str) or not name or name == ROBOT:
        raise WorldFileError(f"{what} needs a name other than {ROBOT!r}, got {name!r}")
    material = item.get("material")
    if material not in _MATERIAL_IDS or _MATERIAL_IDS[material] == 0:
        raise WorldFileError(f"{what} material must be one of {sorted(set(_MATERIAL_IDS) - {'empty'})}, got {material!r}")
    width, height = _size(item.get("size"), f"{what} size")
    cells = np.full((height, width), _MATERIAL_IDS[material], dtype=np.int64)
    return Placed(name, cells, _pair(item.get("cell"), f"{what} cell"), bool(item.get("offset", False)))


def parse_world(data: Mapping[str, Any], name: str) -> WorldSpec:
    """Read the parsed JSON of a world file (see the module docstring) into a :class:`WorldSpec`.

    Raises:
        WorldFileError: naming ``name`` and the offending item.
    """
    where = f"world {name!r}"
    if not isinstance(data, Mapping):
        raise WorldFileError(f"{where}: the file must hold a JSON object")
    terrain_items = data.get("terrain")
    if not isinstance(terrain_items, Sequence) or not terrain_items:
        raise WorldFileError(f"{where}: 'terrain' must be a non-empty list")
    terrain = []
    for number, item in enumerate(terrain_items):
        what = f"{where} terrain item {number} ({item.get('name', item.get('type'))})"
        cells = _terrain_grid(item, what)
        terrain.append(Placed(str(item.get("name", f"terrain {number}")), cells, _pair(item.get("cell"), f"{what} cell"), bool(item.get("offset", False))))
    objects = tuple(_object(item, f"{where} object {number}") for number, item in enumerate(data.get("objects", [])))
    offset_range = None
    if "random_offset" in data:
        spec = data["random_offset"]
        offset_range = (_pair(spec.get("x"), f"{where} random_offset x"), _pair(spec.get("y"), f"{where} random_offset y"))
        if any(low > high for low, high in offset_range):
            raise WorldFileError(f"{where}: random_offset ranges must be [low, high] with low <= high")
    camera_data = data.get("camera", {})
    track = tuple(camera_data.get("track", [ROBOT]))
    known = {ROBOT} | {item.name for item in objects}
    if not track or not set(track) <= known:
        raise WorldFileError(f"{where}: camera track must name bodies of the world ({sorted(known)}), got {list(track)}")
    camera = Camera(_size(camera_data.get("size", [40, 20]), f"{where} camera size"), track, int(camera_data.get("floor", 0)))
    return WorldSpec(
        name=name,
        description=str(data.get("description", "")),
        terrain=tuple(terrain),
        robot_cell=_pair(data.get("robot"), f"{where} robot"),
        objects=objects,
        offset_range=offset_range,
        camera=camera,
    )


def read_world(path: str | Path) -> WorldSpec:
    """Read a world file from any path (for third-party tasks)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise WorldFileError(f"cannot read world file {path}: {error}") from None
    return parse_world(data, path.stem)


@lru_cache(maxsize=None)
def load_world(name: str) -> WorldSpec:
    """The built-in world ``name`` (a JSON file of this package, e.g. ``"walker"``)."""
    source = resources.files(__name__).joinpath(f"{name}.json")
    if not source.is_file():
        known = sorted(p.name[: -len(".json")] for p in resources.files(__name__).iterdir() if p.name.endswith(".json"))
        raise WorldFileError(f"no built-in world {name!r}; worlds are {', '.join(known)}")
    return parse_world(json.loads(source.read_text()), name)
