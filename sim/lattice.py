"""The mass-spring lattice of one voxel body: points, edges, diagonals, voxels, actuation map.

Pure numpy, no physics engine: :class:`Lattice` is what :class:`~morphbench.sim.Simulation`
turns into pymunk objects, and what the tests inspect.

Point order: the corner lattice of an ``(H, W)`` grid has ``(H + 1) x (W + 1)`` corners; corner
``(k, c)`` is on corner row ``k`` (0 = top) and column ``c`` (0 = left). A body's points are the
corners of its non-empty voxels, in row-major top-down order (top row left to right, then the
next row down), matching the row-major top-down order of designs and actuators.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphbench.core import EMPTY, H_ACT, RIGID, V_ACT

from morphbench.sim.constants import (
    DIAGONAL_LIMITS,
    DIAGONAL_STIFFNESS_RATIO,
    EDGE_LIMITS,
    EDGE_STIFFNESS_RATIO,
    RIGID_LIMITS,
)


@dataclass(frozen=True, eq=False)
class Lattice:
    """Topology and rest geometry of one voxel body, in voxel units relative to its grid.

    Attributes:
        materials: the ``(H, W)`` material grid (row 0 on top).
        rest: rest positions of the points, ``(n_points, 2)``, voxel units, origin at the
            grid's bottom-left corner, y up.
        surface: ``(n_points,)`` bool, True for points on the body's outline (they get contact
            shapes).
        voxels: ``(n_voxels, 4)`` point indices of each voxel's corners, counter-clockwise from
            the bottom-left: bottom-left, bottom-right, top-right, top-left. Voxels are in
            row-major top-down order.
        voxel_materials: ``(n_voxels,)`` material id of each voxel.
        voxel_cells: ``(n_voxels, 2)`` grid ``(row, col)`` of each voxel.
        springs: ``(n_springs, 2)`` point indices of every spring: first the edges (each shared
            edge once), then two diagonals per voxel.
        n_edges: number of edge springs (the first ``n_edges`` rows of ``springs``).
        rest_lengths: ``(n_springs,)`` rest length of each spring, voxel units.
        stiffness_ratio: ``(n_springs,)`` stiffness relative to a soft edge; an edge shared by
            two voxels takes the mean of their edge ratios.
        limits: ``(n_springs, 2)`` lower and upper length limits as fractions of rest length
            (edges :data:`EDGE_LIMITS`, diagonals :data:`DIAGONAL_LIMITS`, both
            :data:`RIGID_LIMITS` where a rigid voxel is involved).
        actuators: ``(n_actuators,)`` voxel index of each actuator, row-major top-down.
        driven: indices (into ``springs``) of the edges some actuator drives.
        drive: ``(len(driven), n_actuators)`` averaging matrix: row ``e`` holds ``1 / m`` for
            each of the ``m`` actuators driving edge ``driven[e]``.
    """

    materials: np.ndarray
    rest: np.ndarray
    surface: np.ndarray
    voxels: np.ndarray
    voxel_materials: np.ndarray
    voxel_cells: np.ndarray
    springs: np.ndarray
    n_edges: int
    rest_lengths: np.ndarray
    stiffness_ratio: np.ndarray
    limits: np.ndarray
    actuators: np.ndarray
    driven: np.ndarray
    drive: np.ndarray

    @property
    def n_points(self) -> int:
        """Number of point masses."""
        return int(self.rest.shape[0])

    @property
    def n_actuators(self) -> int:
        """Number of actuator voxels (one command each)."""
        return int(self.actuators.shape[0])

    @property
    def edges(self) -> np.ndarray:
        """``(n_edges, 2)`` point indices of the voxel edges (each shared edge once)."""
        return self.springs[: self.n_edges]


def build_lattice(materials: np.ndarray) -> Lattice:
    """Compute the :class:`Lattice` of a material grid (row 0 on top, ids 0..4)."""
    grid = np.asarray(materials, dtype=np.int64)
    height, width = grid.shape
    filled = grid != EMPTY
    padded = np.zeros((height + 2, width + 2), dtype=bool)
    padded[1:-1, 1:-1] = filled
    # corner (k, c) touches cells (k-1, c-1), (k-1, c), (k, c-1), (k, c) -> padded (k..k+1, c..c+1)
    touching = padded[:-1, :-1].astype(int) + padded[:-1, 1:] + padded[1:, :-1] + padded[1:, 1:]
    exists = touching > 0
    index = np.full(exists.shape, -1, dtype=np.int64)
    index[exists] = np.arange(int(exists.sum()))
    corner_rows, corner_cols = np.nonzero(exists)
    rest = np.stack([corner_cols, height - corner_rows], axis=1).astype(np.float64)
    surface = touching[exists] < 4

    voxel_rows, voxel_cols = np.nonzero(filled)
    voxel_materials = grid[voxel_rows, voxel_cols]
    bottom_left = index[voxel_rows + 1, voxel_cols]
    bottom_right = index[voxel_rows + 1, voxel_cols + 1]
    top_right = index[voxel_rows, voxel_cols + 1]
    top_left = index[voxel_rows, voxel_cols]
    voxels = np.stack([bottom_left, bottom_right, top_right, top_left], axis=1)

    edge_ids: dict[tuple[int, int], int] = {}
    edge_voxels: list[list[int]] = []
    voxel_edge_ids = np.zeros((len(voxels), 4), dtype=np.int64)  # bottom, top, left, right edge
    for v, (bl, br, tr, tl) in enumerate(voxels.tolist()):
        for side, pair in enumerate(((bl, br), (tl, tr), (bl, tl), (br, tr))):
            key = (min(pair), max(pair))
            if key not in edge_ids:
                edge_ids[key] = len(edge_voxels)
                edge_voxels.append([])
            edge_voxels[edge_ids[key]].append(v)
            voxel_edge_ids[v, side] = edge_ids[key]
    edge_pairs = np.array(sorted(edge_ids, key=edge_ids.__getitem__), dtype=np.int64).reshape(-1, 2)
    n_edges = len(edge_pairs)
    edge_ratio = np.array([np.mean([EDGE_STIFFNESS_RATIO[voxel_materials[v]] for v in vs]) for vs in edge_voxels])
    edge_rigid = np.array([any(voxel_materials[v] == RIGID for v in vs) for vs in edge_voxels], dtype=bool)
    edge_limits = np.where(edge_rigid[:, None], RIGID_LIMITS, EDGE_LIMITS)

    diagonal_pairs = np.stack([voxels[:, [0, 2]], voxels[:, [1, 3]]], axis=1).reshape(-1, 2)
    diagonal_ratio = np.repeat([DIAGONAL_STIFFNESS_RATIO[m] for m in voxel_materials.tolist()], 2)
    diagonal_rigid = np.repeat(voxel_materials == RIGID, 2)
    diagonal_limits = np.where(diagonal_rigid[:, None], RIGID_LIMITS, DIAGONAL_LIMITS)

    springs = np.concatenate([edge_pairs, diagonal_pairs]).astype(np.int64)
    rest_lengths = np.linalg.norm(rest[springs[:, 0]] - rest[springs[:, 1]], axis=1)
    stiffness_ratio = np.concatenate([edge_ratio, diagonal_ratio])
    limits = np.concatenate([edge_limits, diagonal_limits]).astype(np.float64)

    actuators = np.nonzero((voxel_materials == H_ACT) | (voxel_materials == V_ACT))[0]
    drivers: dict[int, list[int]] = {}
    for a, v in enumerate(actuators.tolist()):
        sides = (0, 1) if voxel_materials[v] == H_ACT else (2, 3)
        for side in sides:
            drivers.setdefault(int(voxel_edge_ids[v, side]), []).append(a)
    driven = np.array(sorted(drivers), dtype=np.int64)
    drive = np.zeros((len(driven), len(actuators)))
    for row, edge in enumerate(driven.tolist()):
        drive[row, drivers[edge]] = 1.0 / len(drivers[edge])
    arrays = dict(
        materials=grid,
        rest=rest,
        surface=surface,
        voxels=voxels,
        voxel_materials=voxel_materials,
        voxel_cells=np.stack([voxel_rows, voxel_cols], axis=1),
        springs=springs,
        rest_lengths=rest_lengths,
        stiffness_ratio=stiffness_ratio,
        limits=limits,
        actuators=actuators,
        driven=driven,
        drive=drive,
    )
    for value in arrays.values():
        value.setflags(write=False)
    return Lattice(n_edges=n_edges, **arrays)
