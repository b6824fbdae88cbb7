"""Frames: robot coloured by material, terrain, a camera that follows; the bench show command."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
from PIL import Image

from morphbench.design import H_ACT, RIGID, SOFT, V_ACT
from morphbench.tasks import ROBOT_TASKS, WALKER
from morphbench.show import register_commands
from morphbench.tasks.render import MATERIAL_COLOURS, TERRAIN


def _pixels_of(frame: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    return np.argwhere((frame == np.array(colour, np.uint8)).all(axis=2))


@pytest.mark.parametrize("name", list(ROBOT_TASKS))
def test_every_task_renders_robot_terrain_and_objects(name: str) -> None:
    design = np.array([[1, 2, 3], [4, 4, 4], [3, 0, 3]])
    env = ROBOT_TASKS[name].make_env(design, render_mode="rgb_array", cell_pixels=8)
    env.reset(seed=0)
    frame = env.render()
    camera = env.unwrapped.world.camera
    assert frame.shape == (camera.size[1] * 8, camera.size[0] * 8, 3) and frame.dtype == np.uint8
    for material in (RIGID, H_ACT, V_ACT, SOFT):
        assert len(_pixels_of(frame, MATERIAL_COLOURS[material])) > 10, material
    assert len(_pixels_of(frame, TERRAIN)) > 50


def test_no_render_mode_renders_nothing(biped) -> None:
    env = WALKER.make_env(biped)
    env.reset(seed=0)
    assert env.render() is None


class _Shifted:
    """A simulation seen moved right by ``dx`` (drawing reads only these methods)."""

    def __init__(self, sim, dx: float) -> None:  # type: ignore[no-untyped-def]
        self._sim, self._shift = sim, np.array([dx, 0.0])

    def __getattr__(self, name: str):  # type: ignore[no-untyped-def]
        return getattr(self._sim, name)

    def com(self, body: str) -> np.ndarray:
        return self._sim.com(body) + self._shift

    def voxel_polygons(self, body: str) -> np.ndarray:
        return self._sim.voxel_polygons(body) + self._shift


def test_the_camera_follows_the_walker(biped) -> None:
    env = WALKER.make_env(biped, render_mode="rgb_array", cell_pixels=4)
    env.reset(seed=0)
    renderer = env.unwrapped._renderer
    assert renderer.view() == (0.0, 0.0)  # at the start the view is held at the world's left end
    start = env.unwrapped.sim.com("robot")[0]
    for dx in (3.0, 7.5):
        renderer.attach(_Shifted(env.unwrapped.sim, dx))
        left, _ = renderer.view()
        assert left + 0.5 * 40 * 0.1 == pytest.approx(start + dx)
        orange = _pixels_of(renderer.frame(), MATERIAL_COLOURS[H_ACT])
        assert abs(orange[:, 1].mean() - 80) < 12  # the robot stays in the middle of the 160-pixel frame
    renderer.attach(_Shifted(env.unwrapped.sim, 9.8))  # at the right end the view stops at the terrain
    assert renderer.view()[0] == pytest.approx(10.0 - 4.0)


def _show(*argv: str) -> int:
    parser = argparse.ArgumentParser(prog="bench")
    register_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["show", *argv])
    return args.func(args)


def test_show_writes_a_png_of_the_design_in_its_world(tmp_path, capsys) -> None:
    path = tmp_path / "walker.png"
    assert _show("--task", "Walker-v0", "--design", "3333333333330333303333033", "--png", str(path), "--cell-pixels", "6") == 0
    image = Image.open(path)
    assert image.size == (40 * 6, 18 * 6)
    assert "return 0.0000 over 0 steps" in capsys.readouterr().out


def test_show_writes_a_gif_of_an_episode_under_a_protocol(tmp_path, capsys) -> None:
    path = tmp_path / "carrier.gif"
    code = _show("--task", "Carrier-v0", "--design", "3333333333330333303333033", "--gif", str(path),
                 "--steps", "40", "--protocol", "sine:period=10", "--cell-pixels", "4")
    assert code == 0
    image = Image.open(path)
    assert image.n_frames == 21  # the initial frame and every second step
    assert "over 40 steps" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--task", "Moon-v0", "--design", "3" * 25], "unknown task 'Moon-v0'"),
        (["--task", "Walker-v0", "--design", "3" * 24], "not a square number"),
        (["--task", "Walker-v0", "--design", "1" * 25], "no actuator"),
        (["--task", "Walker-v0", "--design", "3" * 25, "--protocol", "sine:period=0"], "period"),
        (["--task", "Climber-v0", "--design", "3" * 18, "--shape", "3x6"], "does not fit"),
    ],
)
def test_show_reports_bad_input(argv: list[str], message: str, capsys) -> None:
    assert _show(*argv) == 2
    assert message in capsys.readouterr().err
