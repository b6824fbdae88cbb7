"""Geometric measures of a body's points that tasks observe (Evolution Gym's definitions)."""

from __future__ import annotations

import math

import numpy as np

FULL_TURN = 2.0 * math.pi


def centred_offsets(points: np.ndarray) -> np.ndarray:
    """Offsets of ``points`` ``(n, 2)`` from their mean, transposed to ``(2, n)``: the reference
    that :func:`rotation_angle` compares later states with."""
    points = np.asarray(points, dtype=np.float64)
    return np.ascontiguousarray((points - points.mean(axis=0)).T)


def rotation_angle(reference: np.ndarray, points: np.ndarray) -> float:
    """Orientation of a body: the rotation that best maps its reference offsets onto ``points``.

    Evolution Gym measures a body's orientation as the angle its points have turned about their
    centre of mass since the start; this is the least-squares version of that angle,
    ``atan2(sum a x b, sum a . b)`` over the points, with ``a`` the reference offsets and ``b``
    the current offsets from the current centre of mass.

    Args:
        reference: ``(2, n)`` initial offsets from the centre of mass (:func:`centred_offsets`).
        points: ``(n, 2)`` current positions.

    Returns:
        Radians in ``[0, 2 pi)``, counter-clockwise: upright 0, lying on its left side (turned
        counter-clockwise) about ``pi / 2``, upside down ``pi``, on its right side ``3 pi / 2``.
    """
    # the reference offsets sum to zero, so the current centre of mass drops out of the sums
    (xx, xy), (yx, yy) = (reference @ points).tolist()
    return rotation_from_products(xx, xy, yx, yy)


def rotation_from_products(xx: float, xy: float, yx: float, yy: float) -> float:
    """:func:`rotation_angle` from its four sums: ``xy`` is the sum over points of reference
    offset x times current position y, and likewise for the others (see :func:`rotation_angle`;
    a task that computes them with other linear measurements in one product calls this).

    Returns:
        Radians in ``[0, 2 pi)``, counter-clockwise.
    """
    angle = math.atan2(xy - yx, xx + yy) % FULL_TURN
    return angle if angle < FULL_TURN else 0.0  # a tiny negative angle rounds up to 2 pi
