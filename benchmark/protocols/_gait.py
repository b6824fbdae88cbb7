"""Where a design's actuators are, and the travelling wave the ``sine``, ``sine-es`` and ``ars`` protocols start from.

The gait itself, one sinusoid per actuator voxel ``i`` of the control step ``t``::

    action_i(t) = clip(centre + amplitude * sin(2 pi t / period + phase_i), 0.6, 1.6)

is :class:`morphbench.core.SineGait`. Actuators are ordered as the environments order their
actions: row-major, top row first.
"""

from __future__ import annotations

import math

import numpy as np

from morphbench.core import ACTION_CENTRE, ACTION_HALF_RANGE, ACTION_HIGH, ACTION_LOW, ACTUATORS

__all__ = [  # the action bounds are re-exported from morphbench.core, where they are declared
    "ACTION_CENTRE", "ACTION_HALF_RANGE", "ACTION_HIGH", "ACTION_LOW", "actuator_cells", "travelling_wave_phases",
]


def actuator_cells(design: np.ndarray) -> np.ndarray:
    """The ``(row, col)`` of every actuator voxel in action order, shape ``(n_actuators, 2)``."""
    rows, cols = np.nonzero(np.isin(np.asarray(design), ACTUATORS))
    return np.stack([rows, cols], axis=1)


def travelling_wave_phases(design: np.ndarray, wavelength: float) -> np.ndarray:
    """Phases (radians, shape ``(n_actuators,)``) of a wave travelling towards +x.

    An actuator in column ``c`` gets phase ``-2 pi c / wavelength`` (``wavelength`` in voxels):
    each column reaches its peak later than the column to its left, so the contraction sweeps
    along the body from left to right, the direction the locomotion tasks reward.
    """
    cols = actuator_cells(design)[:, 1].astype(np.float64)
    return -2.0 * math.pi * cols / float(wavelength)
