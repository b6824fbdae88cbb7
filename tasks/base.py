"""The machinery every task environment shares: world, simulator, spaces, stepping, rendering.

A task is a subclass of :class:`VoxelEnv` that names its world file, its episode length and the
components of its observation (:attr:`VoxelEnv.observation_layout`, from
:mod:`morphbench.tasks.observations`) and implements two methods: :meth:`VoxelEnv._track`
(remember what the next reward compares against, e.g. the centre of mass, at reset) and
:meth:`VoxelEnv._score` (the reward of the step just taken and whether the task ended it; it
updates what is tracked); a task with :class:`~morphbench.tasks.observations.Computed`
components also implements :meth:`VoxelEnv._write_computed`. The base class reads the
simulator's state once per step for them (:meth:`VoxelEnv._read`: every body's COM and COM
velocity in :attr:`VoxelEnv._coms`, the orientations the observation has in
:attr:`VoxelEnv._orientations`) and assembles the observation.

What the base class does for every task:

* refuses an invalid design at construction with the design space's validation message, and a
  design that does not fit the world (overlaps the terrain or an object) with the overlap;
* sizes the spaces from the design: actions ``Box(0.6, 1.6, (n_actuators,), float32)``, one per
  actuator voxel row-major top-down; observations ``Box(-inf, inf, (n,), float32)``;
* ``reset(seed=...)`` seeds :attr:`np_random`, draws the world's random offset from it (worlds
  with randomness: Catcher) and rebuilds the scene, so the seed fully determines the episode;
* ends the episode on a simulator instability with reward :data:`UNSTABLE_PENALTY`,
  ``terminated=True``, ``info["unstable"] = True`` and ``info["instability"]`` naming it (the
  observation returned is the last trusted one);
* never ends an episode because a body left the world: as in Evolution Gym, a robot or package
  that falls off an end of the ground keeps falling (and a package below a task's drop
  threshold keeps costing) until a goal or the time limit ends the episode. No guard is needed:
  a body in free fall for 15 s (two and a half times the longest episode) stays finite and
  stable (it is then 950 world units down, falling at 118 per second under the drag);
* renders ``rgb_array`` frames through a camera following the tracked bodies.

The time limit is the environment's own: ``truncated`` is True on step
:attr:`VoxelEnv.max_episode_steps` of an episode (unless the step terminated it). It costs less
than gymnasium's ``TimeLimit`` wrapper (about 2 us a step, a few per cent of a simulator step);
``gymnasium.make`` still adds that wrapper with the same limit (the registered
``max_episode_steps``), so both agree, and a shorter ``max_episode_steps`` given to
``gymnasium.make`` takes effect.
"""

from __future__ import annotations

from abc import abstractmethod
from pathlib import Path
from typing import Any, ClassVar, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces

from morphbench.core import ACTION_HIGH, ACTION_LOW
from morphbench.design import DesignSpace, InvalidDesignError
from morphbench.sim import CONTROL_DT, Simulation
from morphbench.tasks.observations import Component, ObservationAssembler
from morphbench.tasks.render import CELL_PIXELS, Renderer
from morphbench.tasks.worlds import ROBOT, WorldSpec, load_world, read_world
from morphbench.tasks.spec import DEFAULT_TASK_VERSION

BUILTIN_TASK_VERSION = "2"
"""Version of the six built-in tasks. Version 2 follows Evolution Gym where version 1 departed
(docs/fidelity.md, "Tasks"): no fall-off termination (every task), Pusher's horizontal distance,
Catcher's package start and ground width, UpStepper's sensor, staircase and goal-with-tip-over
step, Climber's cap row."""
UNSTABLE_PENALTY = -3.0
"""Reward of the step on which the simulator became unstable (Evolution Gym's penalty)."""


def design_problem(design: object) -> str | None:
    """The design space's validation message for ``design`` (a space of its own shape), or ``None``."""
    array = np.asarray(design)
    if array.ndim != 2 or 0 in array.shape:
        return f"design must be a non-empty 2-D array, got shape {array.shape}"
    return DesignSpace(array.shape).validate(array)


def _cells(grid: np.ndarray, origin: tuple[int, int]) -> set[tuple[int, int]]:
    """World cells of the non-empty cells of ``grid`` (top row first) placed at ``origin``."""
    rows, cols = np.nonzero(grid)
    height = grid.shape[0]
    return set(zip((origin[0] + cols).tolist(), (origin[1] + height - 1 - rows).tolist()))


def fit_problem(world: WorldSpec, design: np.ndarray, task: str) -> str | None:
    """Why ``design`` cannot be placed in ``world`` under some random offset, or ``None``.

    Only the robot's own cells are checked, against every terrain item and object under every
    possible offset (set intersections, a fraction of a millisecond even for Catcher's 66).
    """
    robot = _cells(np.asarray(design) != 0, world.robot_cell)
    for item in (*world.terrain, *world.objects):
        cells = _cells(np.asarray(item.cells) != 0, item.cell)
        for offset in world.offsets if item.offset else [(0, 0)]:
            hits = robot & {(x + offset[0], y + offset[1]) for x, y in cells} if item.offset else robot & cells
            if hits:
                where = f" with offset {offset}" if item.offset else ""
                return f"design does not fit the {task} world{where}: the robot overlaps {item.name} at world cell {min(hits)}"
    return None


class VoxelEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """Base class of the robot task environments (see the module docstring).

    Args:
        body: the robot's design, a 2-D integer array of materials (row 0 on top).
        render_mode: ``None`` or ``"rgb_array"``.
        cell_pixels: pixels per voxel edge of rendered frames.

    Raises:
        InvalidDesignError: the design is not valid, or does not fit the task's world.
        ValueError: an unknown render mode, or an :attr:`observation_layout` that does not fit
            the world (a component naming a body it does not have, a repeated name), or
            :class:`~morphbench.tasks.observations.Computed` components without a
            :meth:`_write_computed` to write them.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": round(1.0 / CONTROL_DT)}
    task_name: ClassVar[str]
    """Registry name, e.g. ``"Walker-v0"``."""
    world_name: ClassVar[str]
    """The built-in world file (without ``.json``) in :mod:`morphbench.tasks.worlds`."""
    world_file: ClassVar[str | Path | None] = None
    """A world file anywhere (third-party tasks); when set it is used instead of :attr:`world_name`."""
    max_episode_steps: ClassVar[int]
    """Episode length (time limit) in control steps."""
    version: ClassVar[str] = DEFAULT_TASK_VERSION
    """The task's version (:attr:`morphbench.tasks.spec.TaskSpec.version`): bumped by any change
    to its world, dynamics or reward."""
    observation_layout: ClassVar[tuple[Component, ...]]
    """The observation's components in order (:mod:`morphbench.tasks.observations`); see
    :attr:`observation_slices`."""
    _coms: list[list[float]]
    """Every body's COM as of the last reset or step, ``[x, y, vx, vy]`` (world units and world
    units per second) as Python floats, bodies in world order (the robot first); new lists at
    every step."""
    _orientations: list[float]
    """The orientation (radians) of each body with an
    :class:`~morphbench.tasks.observations.Orientation` component, in layout order."""

    def __init__(self, body: np.ndarray, render_mode: str | None = None, cell_pixels: int = CELL_PIXELS) -> None:
        problem = design_problem(body)
        if problem is not None:
            raise InvalidDesignError(problem)
        self.design = np.asarray(body).astype(np.int64)
        self.world = self.load_world()
        problem = fit_problem(self.world, self.design, self.task_name)
        if problem is not None:
            raise InvalidDesignError(problem)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self._simulations: dict[tuple[int, int], Simulation] = {}
        self.offset = (0, 0)
        self.sim = self._simulation(self.offset)
        self.n_points = self.sim.n_points(ROBOT)
        self.n_actuators = self.sim.n_actuators(ROBOT)
        self.action_space = spaces.Box(ACTION_LOW, ACTION_HIGH, (self.n_actuators,), np.float32)
        try:
            self._assembler = ObservationAssembler(self.observation_layout, self.sim)
        except ValueError as error:
            raise ValueError(f"{self.task_name}: {error}") from None
        if self._assembler.computed and type(self)._write_computed is VoxelEnv._write_computed:
            raise ValueError(f"{self.task_name}: computed observation components {list(self._assembler.computed)} need a _write_computed method to write them")
        self.observation_slices = self._assembler.slices
        """Where each component of :attr:`observation_layout` lies in the observation, by name."""
        self.observation_size = self._assembler.size
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.observation_size,), np.float32)
        self._computed = self._assembler.computed
        """Writable views of the :class:`~morphbench.tasks.observations.Computed` components,
        by name: :meth:`_write_computed` fills them."""
        self._renderer = Renderer(self.sim, self.world.camera, cell_pixels) if render_mode == "rgb_array" else None
        self._observation = np.zeros(self.observation_space.shape, np.float32)
        self._goal_reached = False
        self._steps = 0
        self._read()
        self._track()

    @classmethod
    def load_world(cls) -> WorldSpec:
        """The task's world: :attr:`world_file` if set, else the built-in :attr:`world_name`."""
        return read_world(cls.world_file) if cls.world_file is not None else load_world(cls.world_name)

    def _simulation(self, offset: tuple[int, int]) -> Simulation:
        """The simulation of the world under ``offset`` (built once per offset, then reused)."""
        sim = self._simulations.get(offset)
        if sim is None:
            sim = self._simulations[offset] = Simulation(self.world.build(self.design, offset))
        return sim

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` determines everything random in it (the world's offset)."""
        super().reset(seed=seed)
        self.offset = self.world.draw_offset(self.np_random)
        self.sim = self._simulation(self.offset)
        self.sim.reset()
        if self._renderer is not None:
            self._renderer.attach(self.sim)
        self._goal_reached = False
        self._steps = 0
        self._read()
        self._track()
        self._observation = self._observe()
        info: dict[str, Any] = {"offset": self.offset} if self.world.offset_range is not None else {}
        return self._observation, info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply one command per actuator (clipped to [0.6, 1.6]) for one control step.

        Returns:
            ``(observation, reward, terminated, truncated, info)``; ``truncated`` marks the
            time limit; ``info["unstable"]`` flags an instability.
        """
        instability = self.sim.step(action)
        self._steps += 1
        if instability is not None:
            info = {"unstable": True, "instability": f"{instability.body}: {instability.reason} at step {instability.step}"}
            return self._observation, UNSTABLE_PENALTY, True, False, info
        self._read()
        reward, terminated = self._score()
        self._observation = self._observe()
        truncated = not terminated and self._steps >= self.max_episode_steps
        info = {"unstable": False, "goal_reached": self._goal_reached}
        return self._observation, reward, terminated, truncated, info

    def _read(self) -> None:
        """Read the simulator's state once: every body's COM into :attr:`_coms`, the observed
        orientations into :attr:`_orientations`, and what the next observation is made of."""
        self._coms, self._orientations = self._assembler.measure(self.sim.state())

    def _observe(self) -> np.ndarray:
        """The observation of the state last read (a new float32 array), after the task has
        written its computed components."""
        self._write_computed()
        return self._assembler.observation()

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The current frame, ``(height, width, 3)`` uint8, in ``rgb_array`` mode; else None."""
        if self._renderer is None:
            return None
        return self._renderer.frame()

    # ------------------------------------------------------------------ task hooks
    def _goal(self, reached: bool, bonus: float) -> tuple[float, bool]:
        """The goal bonus and termination: ``bonus`` the first time ``reached`` holds, once."""
        if reached and not self._goal_reached:
            self._goal_reached = True
            return bonus, True
        return 0.0, self._goal_reached

    @abstractmethod
    def _track(self) -> None:
        """Remember what the first step's reward compares against (called at reset, after
        :meth:`_read`)."""

    def _write_computed(self) -> None:
        """Write every :class:`~morphbench.tasks.observations.Computed` component of the state
        last read into its view in :attr:`_computed` (tasks without any have nothing to do)."""

    @abstractmethod
    def _score(self) -> tuple[float, bool]:
        """``(reward, terminated)`` of the step just simulated (the state is already read); also
        updates what is tracked, as :meth:`_track` would, so that the next step compares against
        the current state."""
