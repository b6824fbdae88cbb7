"""The public surface of morphbench.sim: building worlds, stepping, reading state, bad input."""

import numpy as np
import pytest

from morphbench.sim import Body, Simulation, Terrain, World, flat_ground, package, rotation_angle
from morphbench.sim.constants import TERRAIN_CLEARANCE

BIPED = np.array([[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]])


def make_walker_world(design: np.ndarray = BIPED) -> World:
    return World(bodies=(Body("robot", design, origin=(1, 1)),), terrain=(flat_ground(100),))


def test_points_and_actuators_are_counted_per_body() -> None:
    world = World(bodies=(Body("robot", BIPED, (1, 1)), package(origin=(8, 1))), terrain=(flat_ground(20),))
    sim = Simulation(world)
    assert sim.body_names == ("robot", "package")
    assert sim.n_points("robot") == 36
    assert sim.n_actuators("robot") == 22
    assert sim.n_points("package") == 12
    assert sim.n_actuators("package") == 0
    assert sim.action_size == 22
    assert sim.positions("robot").shape == (36, 2)
    assert sim.velocities("package").shape == (12, 2)
    assert sim.positions().shape == (48, 2)


def test_state_is_one_read_only_array_that_later_steps_leave_alone() -> None:
    world = World(bodies=(Body("robot", BIPED, (1, 1)), package(origin=(8, 1))), terrain=(flat_ground(20),))
    sim = Simulation(world)
    sim.step(np.full(22, 1.6))
    state = sim.state()
    assert state.shape == (48, 4)
    np.testing.assert_array_equal(state[:, :2], sim.positions())
    np.testing.assert_array_equal(state[:, 2:], sim.velocities())
    with pytest.raises(ValueError, match="read-only"):
        state[0, 0] = 1.0
    kept = state.copy()
    sim.step(np.full(22, 0.6))
    np.testing.assert_array_equal(state, kept)
    assert not np.array_equal(sim.state(), kept)


def test_orientation_is_computed_from_the_orientation_reference() -> None:
    sim = Simulation(make_walker_world())
    for _ in range(30):
        sim.step(np.linspace(0.6, 1.6, 22))
    reference = sim.orientation_reference("robot")
    assert reference.shape == (2, 36)
    np.testing.assert_allclose(reference.sum(axis=1), 0.0, atol=1e-12)
    assert sim.orientation("robot") == rotation_angle(reference, sim.positions("robot"))


def test_initial_positions_follow_the_world_grid() -> None:
    sim = Simulation(make_walker_world())
    points = sim.positions("robot")
    # the robot's bottom-left cell is world cell (1, 1): its lowest-left corner is at (0.1, 0.1),
    # lifted by the terrain clearance so that it starts resting on the ground
    lift = TERRAIN_CLEARANCE
    assert points[:, 0].min() == pytest.approx(0.1)
    assert points[:, 1].min() == pytest.approx(0.1 + lift)
    assert points[:, 0].max() == pytest.approx(0.6)
    assert points[:, 1].max() == pytest.approx(0.6 + lift)
    # row-major top-down: the first point is the top-left corner
    assert points[0] == pytest.approx([0.1, 0.6 + lift])
    assert sim.com("robot") == pytest.approx(points.mean(axis=0))
    assert sim.orientation("robot") == pytest.approx(0.0)
    assert sim.time == 0.0


def test_step_advances_time_and_reset_restores_the_start() -> None:
    sim = Simulation(make_walker_world())
    start = sim.positions()
    for _ in range(20):
        assert sim.step(np.full(sim.action_size, 1.4)) is None
    assert sim.time == pytest.approx(0.2)
    assert not np.array_equal(sim.positions(), start)
    sim.reset()
    assert sim.time == 0.0
    assert np.array_equal(sim.positions(), start)


@pytest.mark.parametrize("bad", [np.ones(3), np.ones((22, 1)), [1.0] * 23])
def test_wrong_number_of_actions_is_an_error(bad: np.ndarray) -> None:
    sim = Simulation(make_walker_world())
    with pytest.raises(ValueError, match="expected 22 actions"):
        sim.step(bad)


def test_nan_action_is_an_error_naming_its_index() -> None:
    sim = Simulation(make_walker_world())
    actions = np.ones(22)
    actions[5] = np.nan
    with pytest.raises(ValueError, match="NaN at index 5"):
        sim.step(actions)


def test_non_numeric_actions_are_an_error() -> None:
    sim = Simulation(make_walker_world())
    with pytest.raises(ValueError, match="numbers"):
        sim.step(["a"] * 22)


def test_world_rejects_overlapping_and_duplicate_bodies() -> None:
    with pytest.raises(ValueError, match="overlaps terrain"):
        World(bodies=(Body("robot", BIPED, (0, 0)),), terrain=(flat_ground(10),))
    with pytest.raises(ValueError, match="unique"):
        World(bodies=(Body("a", BIPED, (0, 1)), Body("a", BIPED, (10, 1))))
    with pytest.raises(ValueError, match="disconnected"):
        Body("robot", np.array([[3, 0, 3]]))
    with pytest.raises(ValueError, match="material"):
        Body("robot", np.array([[7]]))


def test_unknown_body_name_lists_the_known_ones() -> None:
    sim = Simulation(make_walker_world())
    with pytest.raises(KeyError, match="robot"):
        sim.com("robt")


def test_voxel_polygons_for_drawing() -> None:
    sim = Simulation(make_walker_world())
    polygons = sim.voxel_polygons("robot")
    assert polygons.shape == (22, 4, 2)
    lattice = sim.lattice("robot")
    assert lattice.voxel_materials.shape == (22,)
    # counter-clockwise from the bottom-left: the first voxel is the top-left cell (0.1..0.2, 0.5..0.6)
    # lifted by the terrain clearance
    expected = np.array([[0.1, 0.5], [0.2, 0.5], [0.2, 0.6], [0.1, 0.6]]) + [0.0, TERRAIN_CLEARANCE]
    np.testing.assert_allclose(polygons[0], expected)
    assert sim.terrain_cells().shape == (100, 2)


def test_terrain_accepts_zero_one_maps() -> None:
    terrain = Terrain(np.array([[1, 0], [1, 1]]), origin=(3, 0))
    assert sorted(map(tuple, terrain.world_cells().tolist())) == [(3, 0), (3, 1), (4, 0)]


def test_a_world_of_passive_bodies_steps_without_commands() -> None:
    sim = Simulation(World(bodies=(package(origin=(2, 3)),), terrain=(flat_ground(10),)))
    assert sim.action_size == 0
    for _ in range(50):
        assert sim.step() is None
    assert sim.step([]) is None
    # landed on the ground: point centres rest the terrain clearance above its surface
    assert sim.positions("package")[:, 1].min() == pytest.approx(0.1 + TERRAIN_CLEARANCE, abs=0.005)


def test_a_body_without_terrain_falls_freely() -> None:
    sim = Simulation(World(bodies=(package(origin=(0, 50)),)))
    for _ in range(100):
        sim.step()
    # one second of free fall under gravity 9.81 (a little less: drag and discrete steps)
    assert sim.com("package")[1] == pytest.approx(5.1 + TERRAIN_CLEARANCE - 9.81 / 2, abs=0.1)
    assert sim.com_velocity("package")[1] == pytest.approx(-9.81, abs=0.3)
