"""Determinism: the same world and commands give bit-identical states, in any process."""

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
from sim_worlds import BIPED, stairs_world

from morphbench.sim import Body, Simulation, World, flat_ground, package

SCRIPT = """
import hashlib, sys
import numpy as np
sys.path.insert(0, {here!r})
from test_determinism import run_scene
print(run_scene())
"""


def run_scene() -> str:
    """Hash of the states of a robot and a package driven by seeded random commands."""
    world = World(
        bodies=(Body("robot", BIPED, (1, 1)), package(origin=(8, 1))),
        terrain=(flat_ground(30),),
    )
    sim = Simulation(world)
    rng = np.random.default_rng(42)
    digest = hashlib.sha256()
    for _ in range(300):
        sim.step(rng.uniform(0.6, 1.6, sim.action_size))
        digest.update(sim.positions().tobytes())
        digest.update(sim.velocities().tobytes())
    return digest.hexdigest()


def test_two_processes_give_bit_identical_states() -> None:
    here = str(Path(__file__).parent)
    code = SCRIPT.format(here=here)
    outputs = [
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120).stdout.strip()
        for _ in range(2)
    ]
    assert outputs[0] == outputs[1] == run_scene()


def test_reset_replays_bit_identically() -> None:
    sim = Simulation(stairs_world(BIPED))
    commands = np.random.default_rng(1).uniform(0.6, 1.6, (200, sim.action_size))
    first = []
    for command in commands:
        sim.step(command)
        first.append(sim.positions())
    sim.reset()
    for step, command in enumerate(commands):
        sim.step(command)
        assert np.array_equal(sim.positions(), first[step]), f"diverged at step {step}"


def test_a_fresh_simulation_matches_a_reset_one() -> None:
    used = Simulation(stairs_world(BIPED))
    for _ in range(50):
        used.step(np.full(used.action_size, 1.5))
    used.reset()
    fresh = Simulation(stairs_world(BIPED))
    for _ in range(100):
        used.step(np.full(used.action_size, 0.7))
        fresh.step(np.full(fresh.action_size, 0.7))
    assert hashlib.sha256(used.positions().tobytes()).digest() == hashlib.sha256(fresh.positions().tobytes()).digest()


def _trajectory(sim: Simulation, steps: int = 80) -> bytes:
    digest = hashlib.sha256()
    for _ in range(steps):
        sim.step(np.full(sim.action_size, 1.4))
        digest.update(sim.state().tobytes())
    return digest.digest()


def test_a_reset_before_any_step_plays_as_a_fresh_simulation() -> None:
    reset_at_once = Simulation(stairs_world(BIPED))
    reset_at_once.reset()
    reset_at_once.reset()
    assert _trajectory(reset_at_once) == _trajectory(Simulation(stairs_world(BIPED)))


def test_a_reset_after_the_space_was_handed_out_undoes_what_was_done_to_it() -> None:
    moved = Simulation(stairs_world(BIPED))
    for body in moved.space.bodies:
        body.position = (body.position.x + 0.5, body.position.y + 0.5)
    moved.reset()
    assert np.array_equal(moved.state(), Simulation(stairs_world(BIPED)).state())
    assert _trajectory(moved) == _trajectory(Simulation(stairs_world(BIPED)))
