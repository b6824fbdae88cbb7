"""The voxel design space: materials, validity, sampling, mutation and text encoding.

A design is a 2-D integer array of shape ``(rows, cols)``; row 0 is the top row. Each cell
holds one material id (:data:`EMPTY` ... :data:`V_ACT`). A design is *valid* when its
non-empty cells form one 4-connected component that contains at least one actuator.

Sampling and mutation follow Evolution Gym: every cell is drawn from the materials with
weights :data:`SAMPLE_WEIGHTS` (empty about 43 %), and mutation redraws each cell with
probability ``rate`` from the same weights, retrying until the child is valid and new.
"""

from __future__ import annotations

from collections.abc import Container, Iterable, Sequence

import numpy as np
from scipy import ndimage

from morphbench.core import (  # the materials and the shape limits are declared in morphbench.core
    ACTUATORS,
    DEFAULT_SHAPE,
    EMPTY,
    H_ACT,
    MATERIAL_NAMES,
    MATERIALS,
    MAX_SHAPE,
    RIGID,
    SOFT,
    V_ACT,
    shape_problem,
)

__all__ = [
    "ACTUATORS", "DEFAULT_SHAPE", "DESIGN_DTYPE", "EMPTY", "H_ACT", "MATERIALS", "MATERIAL_NAMES", "MAX_SHAPE",
    "MUTATION_TRIES", "RIGID", "SAMPLE_WEIGHTS", "SOFT", "V_ACT", "DesignSet", "DesignSpace", "InvalidDesignError",
    "InvalidShapeError", "actuator_count", "shape_problem", "valid_mask",
]

SAMPLE_WEIGHTS: tuple[float, ...] = (0.6, 0.2, 0.2, 0.2, 0.2)
"""Evolution Gym's per-cell weights for ids 0..4 in random sampling and mutation."""

DESIGN_DTYPE = np.int64
MUTATION_TRIES = 50
"""Evolution Gym retries a mutation up to this many times until the child is valid and new."""

_FOUR_CONNECTED = ndimage.generate_binary_structure(2, 1)
_SAMPLE_PROBABILITIES = np.asarray(SAMPLE_WEIGHTS) / np.sum(SAMPLE_WEIGHTS)


class InvalidDesignError(ValueError):
    """Raised when a design violates the design space; the message names the violation."""


class InvalidShapeError(InvalidDesignError):
    """Raised for a design shape outside ``1 x 1 .. MAX_SHAPE``; the message names the limit."""


class DesignSpace:
    """The set of valid voxel designs of one shape.

    Args:
        shape: ``(rows, cols)`` of every design, each at least 1. Default 5 x 5.

    Example:
        >>> space = DesignSpace()
        >>> design = space.sample(np.random.default_rng(0), 1)[0]
        >>> space.validate(design) is None
        True
        >>> space.decode(space.encode(design)).tolist() == design.tolist()
        True
    """

    def __init__(self, shape: Sequence[int] = DEFAULT_SHAPE) -> None:
        shape = tuple(int(s) for s in shape)
        problem = shape_problem(shape)
        if problem:
            raise InvalidShapeError(problem)
        self.shape: tuple[int, int] = (shape[0], shape[1])
        self.n_cells: int = shape[0] * shape[1]

    def __repr__(self) -> str:
        return f"DesignSpace(shape={self.shape})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, DesignSpace) and other.shape == self.shape

    def __hash__(self) -> int:
        return hash(self.shape)

    def validate(self, design: object) -> str | None:
        """Return ``None`` for a valid design, else a sentence naming its first violation.

        The checks run in this order: array-like, shape, NaN, integer dtype, values in 0..4,
        not empty, 4-connected, at least one actuator.
        """
        try:
            array = np.asarray(design)
        except (TypeError, ValueError) as error:
            return f"design is not an array: {error}"
        if array.dtype == object:
            return "design is not a numeric array"
        if array.shape != self.shape:
            return f"design has shape {array.shape}, expected {self.shape}"
        if np.issubdtype(array.dtype, np.floating) and np.isnan(array).any():
            row, col = np.argwhere(np.isnan(array))[0]
            return f"design contains NaN at row {row}, column {col}"
        if not (np.issubdtype(array.dtype, np.integer) or array.dtype == np.bool_):
            return f"design has dtype {array.dtype}, expected an integer type"
        out_of_range = (array < EMPTY) | (array > V_ACT)
        if out_of_range.any():
            row, col = np.argwhere(out_of_range)[0]
            return (
                f"design has value {array[row, col]} at row {row}, column {col}; "
                f"materials are {EMPTY}..{V_ACT}"
            )
        filled = array != EMPTY
        if not filled.any():
            return "design has no voxels"
        _, components = ndimage.label(filled, structure=_FOUR_CONNECTED)
        if components > 1:
            return f"design is disconnected: its voxels form {components} separate 4-connected parts"
        if not np.isin(array, ACTUATORS).any():
            return "design has no actuator (material 3 or 4)"
        return None

    def is_valid(self, design: object) -> bool:
        """True when :meth:`validate` finds no violation."""
        return self.validate(design) is None

    def check(self, design: object) -> np.ndarray:
        """Return the design as a ``DESIGN_DTYPE`` array, or raise :class:`InvalidDesignError`."""
        problem = self.validate(design)
        if problem is not None:
            raise InvalidDesignError(problem)
        return np.asarray(design, dtype=DESIGN_DTYPE)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Draw ``n`` valid designs, each cell from :data:`SAMPLE_WEIGHTS`, rejecting invalid ones.

        Returns:
            Array of shape ``(n, rows, cols)`` and dtype ``DESIGN_DTYPE``; designs may repeat.
        """
        if n < 0:
            raise ValueError(f"cannot sample a negative number of designs ({n})")
        accepted: list[np.ndarray] = []
        while len(accepted) < n:
            batch = rng.choice(len(MATERIALS), size=(max(n, 16), *self.shape), p=_SAMPLE_PROBABILITIES)
            accepted.extend(batch[valid_mask(batch)])
        return np.asarray(accepted[:n], dtype=DESIGN_DTYPE).reshape(n, *self.shape)

    def mutate(
        self,
        design: np.ndarray,
        rng: np.random.Generator,
        rate: float = 0.1,
        exclude: Container[str] = (),
        tries: int = MUTATION_TRIES,
    ) -> np.ndarray | None:
        """Mutate a copy of ``design`` as Evolution Gym does.

        Each cell is redrawn from :data:`SAMPLE_WEIGHTS` with probability ``rate`` (a redraw may
        give the same material). Up to ``tries`` attempts are made until the child is valid,
        differs from the parent and its encoding is not in ``exclude``.

        Returns:
            The child (shape ``(rows, cols)``), or ``None`` when every attempt failed.
        """
        if not 0.0 <= rate <= 1.0:
            raise ValueError(f"mutation rate must be in [0, 1], got {rate}")
        parent = np.asarray(design, dtype=DESIGN_DTYPE)
        parent_code = self.encode(parent)
        for _ in range(tries):
            redraw = rng.random(self.shape) < rate
            fresh = rng.choice(len(MATERIALS), size=self.shape, p=_SAMPLE_PROBABILITIES)
            child = np.where(redraw, fresh, parent).astype(DESIGN_DTYPE)
            code = self.encode(child)
            if code != parent_code and code not in exclude and self.validate(child) is None:
                return child
        return None

    def encode(self, design: np.ndarray) -> str:
        """Row-major digits of the design, e.g. ``"3333303330..."`` (one digit per cell)."""
        array = np.asarray(design)
        if array.shape != self.shape:
            raise InvalidDesignError(f"design has shape {array.shape}, expected {self.shape}")
        flat = array.reshape(-1)
        if not (np.issubdtype(flat.dtype, np.integer) or flat.dtype == np.bool_):
            raise InvalidDesignError(f"design has dtype {flat.dtype}, expected an integer type")
        if ((flat < EMPTY) | (flat > V_ACT)).any():
            raise InvalidDesignError(f"design has values outside {EMPTY}..{V_ACT}")
        return (flat.astype(np.uint8) + ord("0")).tobytes().decode("ascii")

    def decode(self, text: str) -> np.ndarray:
        """Inverse of :meth:`encode`: digits to an array of shape ``(rows, cols)``."""
        if not isinstance(text, str):
            raise InvalidDesignError(f"design text must be a string, got {type(text).__name__}")
        if len(text) != self.n_cells:
            raise InvalidDesignError(
                f"design text has {len(text)} digits, expected {self.n_cells} for shape {self.shape}"
            )
        codes = np.frombuffer(text.encode("ascii", errors="replace"), dtype=np.uint8)
        values = codes.astype(np.int64) - ord("0")
        bad = (values < EMPTY) | (values > V_ACT)
        if bad.any():
            position = int(np.argmax(bad))
            raise InvalidDesignError(
                f"design text has {text[position]!r} at position {position}; digits are {EMPTY}..{V_ACT}"
            )
        return values.reshape(self.shape).astype(DESIGN_DTYPE)


class DesignSet:
    """Designs of one space identified by their encoding, e.g. every design a run has proposed.

    The one bookkeeping of "seen" designs the optimizers share (so that none proposes a design
    twice): ``design in seen``, ``seen.add(design)`` (True when it was not in the set yet),
    ``seen.update(designs)``, ``len(seen)`` and ``seen.copy()``. :attr:`codes` holds the
    encodings (:meth:`DesignSpace.encode`), e.g. for :meth:`DesignSpace.mutate`'s ``exclude``.

    Args:
        space: the designs' space (its :meth:`~DesignSpace.encode` identifies them).
        designs: designs to start with.
    """

    def __init__(self, space: DesignSpace, designs: Iterable[np.ndarray] = ()) -> None:
        self.space = space
        self.codes: set[str] = set()
        self.update(designs)

    def __contains__(self, design: object) -> bool:
        return self.space.encode(np.asarray(design)) in self.codes

    def __len__(self) -> int:
        return len(self.codes)

    def add(self, design: np.ndarray) -> bool:
        """Add ``design``; True when it was not in the set before."""
        code = self.space.encode(design)
        if code in self.codes:
            return False
        self.codes.add(code)
        return True

    def update(self, designs: Iterable[np.ndarray]) -> None:
        """Add every design of ``designs``."""
        self.codes.update(self.space.encode(design) for design in designs)

    def copy(self) -> DesignSet:
        """A set of the same designs that can grow on its own (e.g. the designs of one batch on top)."""
        copied = DesignSet(self.space)
        copied.codes = set(self.codes)
        return copied


_BATCH_FOUR_CONNECTED = np.stack([np.zeros((3, 3), bool), _FOUR_CONNECTED, np.zeros((3, 3), bool)])
"""4-connectivity within each design of a batch ``(n, rows, cols)``, none across designs."""


def valid_mask(batch: np.ndarray) -> np.ndarray:
    """For a batch ``(n, rows, cols)`` of designs with values in 0..4: which are valid.

    The same verdict as :meth:`DesignSpace.validate` on each, in one pass: non-empty, one
    4-connected component, at least one actuator. Labels are numbered in scan order and never
    span two designs, so a design's components are the labels from its smallest to its largest.
    """
    batch = np.asarray(batch)
    if len(batch) == 0:
        return np.zeros(0, dtype=bool)
    filled = batch != EMPTY
    labels, _ = ndimage.label(filled, structure=_BATCH_FOUR_CONNECTED)
    flat = labels.reshape(len(batch), -1)
    largest = flat.max(axis=1)
    smallest = np.where(flat > 0, flat, np.iinfo(flat.dtype).max).min(axis=1)
    has_actuator = np.isin(batch, ACTUATORS).reshape(len(batch), -1).any(axis=1)
    return (largest > 0) & (largest == smallest) & has_actuator


def actuator_count(design: np.ndarray) -> int:
    """Number of actuator voxels (materials 3 and 4) in a design."""
    return int(np.isin(np.asarray(design), ACTUATORS).sum())
