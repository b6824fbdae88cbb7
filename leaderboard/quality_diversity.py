"""Quality-diversity measures of the designs a run found, on descriptors that need no simulation.

Each valid, successful design is placed by two morphology descriptors, both read off its voxel
grid alone:

size
    the share of the grid's cells that hold a voxel (``filled / cells``, in (0, 1]);
actuation
    the share of the body's voxels that are actuators, horizontal or vertical (in [0, 1]).

Together they separate small from large bodies and passive from muscular ones, the two axes
along which the optimizers' designs differ most visibly (a rigid frame, a blob of actuators).

The archive is a fixed grid of :data:`ARCHIVE_BINS` equal cells over ``[0, 1] x [0, 1]``, the same
for every task and method (a design on a cell's upper edge goes to the cell above, the value 1 to
the last cell), as a MAP-Elites ``GridArchive`` of pyribs or QDax with those ranges. A cell's elite
is the best fitness among the designs in it. Following pyribs' conventions (``ArchiveBase``'s
``qd_score_offset``: the offset is *subtracted* from every objective before summing, so that
filling a cell never lowers the score):

- **QD-score** = sum over filled cells of (elite fitness - offset), where the offset is fixed per
  task and the same for every method: the worst fitness of a valid, successful evaluation that
  any run of the comparison reached on the task (stated in every table);
- **coverage** = filled cells / all cells. Not every cell can be filled (a 5 x 5 grid has 25
  sizes), so coverage compares methods, not a method with a maximum of 1.

The unit is the run: each run's archive gives one QD-score and one coverage, and a method's
entries are their mean over runs with a bootstrap interval. The heat map of a method pools the
archives of its runs (each cell's best over every run) to show where it searched.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphbench.core import ACTUATORS as ACTUATOR_MATERIALS  # horizontal and vertical actuators

ARCHIVE_BINS: tuple[int, int] = (10, 10)
"""Cells of the archive along (size, actuation)."""
DESCRIPTORS: tuple[str, str] = ("size (share of cells filled)", "actuation (share of voxels that are actuators)")


@dataclass
class Archive:
    """The elites of a set of designs on the descriptor grid.

    Attributes:
        elites: ``ARCHIVE_BINS`` best fitness per cell, NaN where empty (row: size bin, column:
            actuation bin).
    """

    elites: np.ndarray

    @property
    def filled(self) -> int:
        """Cells holding an elite."""
        return int(np.isfinite(self.elites).sum())

    def coverage(self) -> float:
        """Share of the archive's cells that hold an elite."""
        return self.filled / self.elites.size

    def qd_score(self, offset: float) -> float:
        """Sum over filled cells of (elite fitness - ``offset``)."""
        filled = self.elites[np.isfinite(self.elites)]
        return float((filled - offset).sum())


def descriptors(designs: np.ndarray) -> np.ndarray:
    """``(n, 2)`` size and actuation of ``(n, cells)`` designs (material ids; 0 is empty)."""
    designs = np.asarray(designs)
    filled = (designs > 0).sum(axis=1)
    actuators = np.isin(designs, ACTUATOR_MATERIALS).sum(axis=1)
    size = filled / designs.shape[1]
    actuation = np.divide(actuators, filled, out=np.zeros(len(designs)), where=filled > 0)
    return np.stack([size, actuation], axis=1)


def cells_of(points: np.ndarray, bins: tuple[int, int] = ARCHIVE_BINS) -> np.ndarray:
    """``(n, 2)`` archive cell of each descriptor point in ``[0, 1]^2``."""
    scaled = np.floor(np.asarray(points) * np.asarray(bins)).astype(np.int64)
    return np.clip(scaled, 0, np.asarray(bins) - 1)


def archive_of(designs: np.ndarray, fitness: np.ndarray, bins: tuple[int, int] = ARCHIVE_BINS) -> Archive:
    """The archive of designs with their fitness (best per cell)."""
    elites = np.full(bins, -np.inf)
    if len(designs):
        cells = cells_of(descriptors(designs), bins)
        np.maximum.at(elites, (cells[:, 0], cells[:, 1]), np.asarray(fitness, dtype=np.float64))
    elites[np.isneginf(elites)] = np.nan
    return Archive(elites)


def pooled_archive(archives: list[Archive]) -> Archive:
    """Each cell's best over several archives."""
    stacked = np.stack([a.elites for a in archives])
    present = np.isfinite(stacked).any(axis=0)
    best = np.where(present, np.nanmax(np.where(np.isfinite(stacked), stacked, -np.inf), axis=0), np.nan)
    return Archive(best)
