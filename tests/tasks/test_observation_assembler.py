"""The observation assembler on a hand-made two-body state, with every value computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from morphbench.sim import centred_offsets
from morphbench.tasks import WALKER
from morphbench.tasks.locomotion import UpStepperEnv, WalkerEnv
from morphbench.tasks.observations import COMOffset, COMVelocity, Computed, ObservationAssembler, Orientation, RelativePositions

ROBOT_POINTS = np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.1], [0.0, 0.1]])
"""A robot of four points, COM (0.1, 0.05)."""
BOX_POINTS = np.array([[1.0, 1.0], [1.2, 1.0], [1.2, 1.2]])
"""A second body of three points."""


class TwoBodies:
    """The geometry the assembler reads: a robot and a box, points as above."""

    body_names = ["robot", "box"]

    def n_points(self, body: str) -> int:
        return len(ROBOT_POINTS if body == "robot" else BOX_POINTS)

    def orientation_reference(self, body: str) -> np.ndarray:
        return centred_offsets(ROBOT_POINTS if body == "robot" else BOX_POINTS)


def _state(angle: float = 0.0, shift: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Both bodies, the box turned by ``angle`` about its COM and moved by ``shift``; the robot's
    points move at (1, 2) and the box's at (-3, 0.5)."""
    cos, sin = math.cos(angle), math.sin(angle)
    com = BOX_POINTS.mean(axis=0)
    box = com + (BOX_POINTS - com) @ np.array([[cos, sin], [-sin, cos]]) + shift
    velocities = np.array([[1.0, 2.0]] * 4 + [[-3.0, 0.5]] * 3)
    return np.hstack([np.vstack([ROBOT_POINTS, box]), velocities])


def test_every_linear_component_and_the_measured_coms() -> None:
    layout = (COMOffset("offset", "box"), COMVelocity(), COMVelocity("box_velocity", "box"), RelativePositions())
    assembler = ObservationAssembler(layout, TwoBodies())
    coms, orientations = assembler.measure(_state(shift=(0.3, -0.1)))
    np.testing.assert_allclose(coms, [[0.1, 0.05, 1.0, 2.0], [3.4 / 3 + 0.3, 3.2 / 3 - 0.1, -3.0, 0.5]], atol=1e-12)
    assert type(coms[0][0]) is float
    assert orientations == []
    observation = assembler.observation()
    assert observation.dtype == np.float32 and observation.shape == (assembler.size,) == (14,)
    relpos = [-0.1, 0.1, 0.1, -0.1, -0.05, -0.05, 0.05, 0.05]  # all x, then all y
    box_com = BOX_POINTS.mean(axis=0) + (0.3, -0.1)
    np.testing.assert_allclose(observation, [*(box_com - (0.1, 0.05)), 1.0, 2.0, -3.0, 0.5, *relpos], atol=1e-6)
    assert assembler.slices == {"offset": slice(0, 2), "velocity": slice(2, 4), "box_velocity": slice(4, 6), "relpos": slice(6, 14)}


def test_relative_positions_of_one_body_about_anothers_com() -> None:
    assembler = ObservationAssembler((RelativePositions("box_from_robot", "box", "robot"),), TwoBodies())
    assembler.measure(_state())
    expected = BOX_POINTS - ROBOT_POINTS.mean(axis=0)
    np.testing.assert_allclose(assembler.observation(), np.concatenate([expected[:, 0], expected[:, 1]]), atol=1e-6)


def test_orientations_are_measured_and_observed() -> None:
    assembler = ObservationAssembler((Orientation("box_turn", "box"), COMVelocity()), TwoBodies())
    assert assembler.oriented_bodies == ("box",)
    _, orientations = assembler.measure(_state(angle=0.4))
    assert orientations == pytest.approx([0.4])
    np.testing.assert_allclose(assembler.observation(), [0.4, 1.0, 2.0], atol=1e-6)
    _, orientations = assembler.measure(_state(angle=-0.4))
    assert orientations == pytest.approx([2 * math.pi - 0.4])


def test_computed_components_are_written_by_the_task_and_observed_in_place() -> None:
    layout = (COMVelocity(), Computed("sensor", 3), Orientation("turn"))
    assembler = ObservationAssembler(layout, TwoBodies())
    assembler.measure(_state())
    assembler.computed["sensor"][...] = [7.0, 8.0, 9.0]
    first = assembler.observation()
    np.testing.assert_allclose(first, [1.0, 2.0, 7.0, 8.0, 9.0, 0.0], atol=1e-6)
    assembler.computed["sensor"][0] = -1.0
    assert assembler.observation()[2] == -1.0
    assert first[2] == 7.0  # each observation is a new array


@pytest.mark.parametrize(
    ("layout", "message"),
    [
        ((), "at least one component"),
        ((COMVelocity(), COMVelocity()), "distinct names, ['velocity'] repeat"),
        ((COMVelocity("v", "package"),), "names body 'package', not a body of this world ['robot', 'box']"),
        ((COMOffset("o", "box", "ghost"),), "names origin 'ghost'"),
        ((Computed("sensor", 0),), "needs a positive size, got 0"),
    ],
)
def test_a_bad_layout_is_refused_with_what_is_wrong(layout, message: str) -> None:
    with pytest.raises(ValueError) as error:
        ObservationAssembler(layout, TwoBodies())
    assert message in str(error.value)


def test_a_task_whose_layout_names_a_missing_body_is_refused_with_the_tasks_name(biped) -> None:
    class Broken(WalkerEnv):
        observation_layout = (COMVelocity("package_velocity", "package"),)

    with pytest.raises(ValueError, match=r"Walker-v0: observation component 'package_velocity' names body 'package'"):
        Broken(biped)
    assert WALKER.make_env(biped).observation_space.shape == (74,)


def test_a_task_with_computed_components_must_write_them(biped) -> None:
    class Unwritten(WalkerEnv):
        observation_layout = (COMVelocity(), Computed("sensor", 2))

    with pytest.raises(ValueError, match=r"Walker-v0: computed observation components \['sensor'\] need a _write_computed"):
        Unwritten(biped)
    assert UpStepperEnv(biped).observation_slices["terrain"] == slice(75, 86)
