"""The terrain sensor of the UpStepper observation, vectorised over columns.

All quantities are world units (a voxel is 0.1) and world units per second.
"""

from __future__ import annotations

import math

import numpy as np

from morphbench.sim import VOXEL

FLOOR_SIGHT = 5
"""The terrain sensor reads the columns within this many cells either side of the robot's COM
column (11 columns), as Evolution Gym's UpStepper observation does."""
FLOOR_CAP = 5 * VOXEL
"""Terrain heights are capped at 5 voxels (0.5 world units), as in Evolution Gym."""
_PADDING = 200
"""Columns of "no terrain" the floor sensor keeps either side of the terrain for fast lookups."""


class FloorSensor:
    """Heights of a point above the terrain surface of the columns around it.

    The surface of column ``c`` (cells ``[0.1 c, 0.1 c + 0.1]``) is the top of its highest fixed
    cell; a column with no fixed cell (beyond the world) has no surface and reads the cap.

    Args:
        terrain_cells: ``(n, 2)`` integer world cells ``(x, y)`` of the fixed voxels.
        sight: columns read either side of the point's column (``2 sight + 1`` in all).
        cap: heights are ``min(height, cap)``.
    """

    def __init__(self, terrain_cells: np.ndarray, sight: int = FLOOR_SIGHT, cap: float = FLOOR_CAP) -> None:
        cells = np.asarray(terrain_cells, dtype=np.int64).reshape(-1, 2)
        if len(cells) == 0:
            raise ValueError("a floor sensor needs terrain")
        self.sight = int(sight)
        self.cap = float(cap)
        # surfaces of the terrain's columns, padded with "no terrain" far enough either side that
        # a window almost always is one of :attr:`_windows` (the fast path of :meth:`heights`)
        self._first_column = int(cells[:, 0].min()) - _PADDING
        width = int(cells[:, 0].max()) - self._first_column + 1 + _PADDING
        tops = np.full(width, -np.inf)
        np.maximum.at(tops, cells[:, 0] - self._first_column, (cells[:, 1] + 1) * VOXEL)
        self._tops = tops
        self._offsets = np.arange(-self.sight, self.sight + 1)
        size = len(self._offsets)
        self._windows = [tops[start : start + size] for start in range(len(tops) - size + 1)]
        """Every run of ``2 sight + 1`` consecutive surfaces, by its first column (less
        :attr:`_first_column`): a list lookup is cheaper than slicing."""
        self._caps = np.full(size, self.cap)  # an array operand: cheaper than a scalar

    @property
    def size(self) -> int:
        """Number of heights read (``2 sight + 1``)."""
        return len(self._offsets)

    def surface(self, columns: np.ndarray) -> np.ndarray:
        """Surface height of each world column (``-inf`` where there is no terrain)."""
        index = np.asarray(columns) - self._first_column
        inside = (index >= 0) & (index < len(self._tops))
        return np.where(inside, self._tops[np.clip(index, 0, len(self._tops) - 1)], -np.inf)

    def heights(self, x: float, y: float, out: np.ndarray | None = None) -> np.ndarray:
        """``min(y - surface, cap)`` for the columns ``col(x) - sight .. col(x) + sight``.

        Args:
            x, y: world position of the point (Python floats are fastest).
            out: optional ``(2 sight + 1,)`` float64 array to write into.

        Returns:
            ``(2 sight + 1,)`` heights in world units, left to right; negative where the terrain
            surface is above the point.
        """
        start = math.floor(x / VOXEL) - self.sight - self._first_column
        if 0 <= start < len(self._windows):
            surface = self._windows[start]
        else:
            surface = self.surface(start + self._first_column + self.sight + self._offsets)
        out = np.subtract(y, surface, out=out)
        return np.minimum(out, self._caps, out=out)
