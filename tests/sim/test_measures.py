"""Orientation: the least-squares rotation of a body's points since the start."""

import math

import numpy as np
import pytest

from morphbench.sim import build_lattice, centred_offsets, rotation_angle, rotation_from_products


def rotated(points: np.ndarray, angle: float, shift: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    centre = points.mean(axis=0)
    return (points - centre) @ np.array([[c, s], [-s, c]]) + centre + shift


@pytest.mark.parametrize("angle", [0.0, 0.3, math.pi / 2, 2.0, math.pi, 4.0, 3 * math.pi / 2, 6.0])
def test_a_rigid_rotation_is_measured_counter_clockwise_in_zero_to_two_pi(angle: float) -> None:
    points = build_lattice(np.array([[3, 3, 3], [3, 0, 3]])).rest * 0.1
    reference = centred_offsets(points)
    assert rotation_angle(reference, rotated(points, angle, shift=(2.0, -1.0))) == pytest.approx(angle)


def test_the_start_reads_exactly_zero_and_never_two_pi() -> None:
    points = build_lattice(np.full((5, 5), 2)).rest * 0.1 + [0.1, 0.1]
    reference = centred_offsets(points)
    assert rotation_angle(reference, points) == 0.0
    assert rotation_angle(reference, rotated(points, -1e-18)) < 2 * math.pi


def test_a_sheared_body_reads_its_average_rotation() -> None:
    points = build_lattice(np.full((4, 4), 2)).rest * 0.1
    reference = centred_offsets(points)
    noise = np.random.default_rng(0).normal(0.0, 0.002, points.shape)
    assert rotation_angle(reference, rotated(points, 0.5) + noise) == pytest.approx(0.5, abs=0.02)


def test_rotation_from_products_agrees_with_rotation_angle() -> None:
    points = build_lattice(np.array([[3, 3, 3], [3, 0, 3]])).rest * 0.1
    reference = centred_offsets(points)
    moved = rotated(points, 2.5, shift=(1.0, 0.3))
    (xx, xy), (yx, yy) = reference @ moved
    assert rotation_from_products(xx, xy, yx, yy) == rotation_angle(reference, moved)
