"""The ``bench show`` command: picture a design in a task's world, or replay an episode of it.

    bench show --task T --design DIGITS [--png FILE | --gif FILE] [--protocol NAME[:k=v,...]]
               [--steps N] [--seed S] [--shape ROWSxCOLS] [--cell-pixels P]
    bench show --store PATH (--run ID --rank K [--task T] | --task T --design DIGITS [--run ID])
               [--png FILE | --gif FILE] [--steps N] [--cell-pixels P]

Without ``--store`` the episode's controller comes from an evaluation protocol of the
``morphbench.protocols`` registry (default ``sine-es``, whose gait is tuned to the task's reward,
so the robot moves the way the task rewards; ``sine``'s fixed wave walks many designs
backwards): the protocol evaluates the design once with ``--seed`` (for ``sine`` one episode;
``sine-es`` and ``ppo`` train first, which takes their full budget) and its
``controller(design, evaluation)`` is replayed from ``reset(seed=...)`` with rendering on.

With ``--store`` it replays a recorded evaluation with the controller that earned it
(:mod:`morphbench.replay`): the stored artifact or the recorded info where the protocol keeps
one, else a re-run of the protocol with the record's evaluation seed. The whole episode is
played and the recorded and replayed fitness are printed side by side; ``--steps`` then only
chooses the frame of ``--png`` and the length of ``--gif``.

``--png`` writes the frame after ``--steps`` steps (default 0: the initial scene, a picture of
the design in the world); ``--gif`` writes the episode's first ``--steps`` steps (default the
whole episode) in real time. Without either, the episode's return is printed only.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from morphbench.core import Controller, Episode, parse_shape, run_episode
from morphbench.design import DesignSpace, InvalidDesignError
from morphbench.harness import DEFAULT_PROTOCOL
from morphbench.params import ParameterError, parse_spec
from morphbench.registry import PROTOCOLS, TASKS, RegistryError
from morphbench.replay import RecordNotFound, by_design, by_rank, recorded_controller
from morphbench.store import RunStore, StoreError
from morphbench.tasks.render import CELL_PIXELS, GIF_STRIDE, save_gif, save_png
from morphbench.tasks.spec import EnvTask

EXIT_OK, EXIT_USAGE = 0, 2


def register_commands(subparsers: Any) -> None:
    """Add ``show`` to the ``bench`` sub-command parsers; its ``func`` returns an exit code."""
    show = subparsers.add_parser(
        "show", help="render a design in a task's world, or replay an episode of it or of a recorded evaluation (PNG or GIF)"
    )
    show.add_argument("--task", metavar="NAME", help="a robot task, e.g. Walker-v0")
    show.add_argument("--design", metavar="DIGITS", help="row-major material digits, e.g. 3333333333330333303333033")
    show.add_argument("--store", type=Path, metavar="PATH", help="replay a recorded evaluation of this run store")
    show.add_argument("--run", metavar="ID", help="with --store: the run (its id, or a unique prefix of it)")
    show.add_argument("--rank", type=int, metavar="K", help="with --store --run: the run's K-th best valid record (1 = best)")
    output = show.add_mutually_exclusive_group()
    output.add_argument("--png", type=Path, metavar="FILE", help="write the frame after --steps steps (default: the initial scene)")
    output.add_argument("--gif", type=Path, metavar="FILE", help="write the episode (first --steps steps) as a GIF")
    show.add_argument(
        "--protocol", default=None, metavar="NAME[:key=value,...]",
        help=f"without --store: evaluation protocol whose controller plays the episode (default {DEFAULT_PROTOCOL})",
    )
    show.add_argument("--steps", type=int, default=None, metavar="N", help="steps to play or show (default: 0 for --png, the episode for --gif)")
    show.add_argument("--seed", type=int, default=None, metavar="S", help="without --store: evaluation and reset seed (default 0)")
    show.add_argument("--shape", default=None, metavar="ROWSxCOLS", help="design shape (default: square from the digit count)")
    show.add_argument("--cell-pixels", type=int, default=CELL_PIXELS, metavar="P", help=f"pixels per voxel (default {CELL_PIXELS})")
    show.set_defaults(func=show_command)


def parse_design(digits: str, shape: str | None) -> np.ndarray:
    """The design written as ``digits``; its shape is ``shape`` (``"5x5"``) or the square one.

    Raises:
        InvalidDesignError: the digits or the shape are malformed (not validity: see the task).
    """
    if shape is None:
        side = math.isqrt(len(digits))
        if side * side != len(digits) or side == 0:
            raise InvalidDesignError(f"design has {len(digits)} digits, not a square number: give --shape ROWSxCOLS")
        dims = (side, side)
    else:
        try:
            dims = parse_shape(shape)
        except ValueError as error:
            raise InvalidDesignError(f"--shape: {error}") from None
    return DesignSpace(dims).decode(digits)


def _controller(task: Any, design: np.ndarray, protocol_text: str, seed: int) -> tuple[Controller, int]:
    """The protocol's controller for ``design`` and the reset seed to replay it from."""
    name, params = parse_spec(protocol_text)
    protocol = PROTOCOLS.get(name)(**params)
    evaluation = protocol.evaluate(task, design, seed)
    return protocol.controller(design, evaluation), int(evaluation.info.get("reset_seed", seed))


def ending(episode: Episode) -> str:
    """How ``episode`` ended: ``unstable``, ``terminated``, ``truncated`` or ``stopped`` (by its step limit)."""
    if episode.unstable:
        return "unstable"
    return "terminated" if episode.terminated else "truncated" if episode.truncated else "stopped"


def play(
    task: Any, design: np.ndarray, controller: Controller | None, reset_seed: int, length: int, args: argparse.Namespace,
    shown: int,
) -> Episode:
    """Play ``length`` steps (or to the episode's end) from ``reset(seed=reset_seed)``.

    Writes ``args.png`` (the frame after ``shown`` steps, or the last one if the episode ends
    earlier) or ``args.gif`` (the first ``shown`` steps). The episode is
    :func:`morphbench.core.run_episode`'s, the protocols' own loop, so a recorded controller
    earns its recorded return.
    """
    env = task.make_env(design, render_mode="rgb_array" if (args.png or args.gif) else None, cell_pixels=args.cell_pixels)
    frames: list[np.ndarray] = []
    pictures: list[np.ndarray] = []

    def watch(taken: int) -> None:
        if args.gif and taken <= shown and taken % GIF_STRIDE == 0:
            frames.append(env.render())
        if args.png and taken == shown:
            pictures.append(env.render())

    try:
        episode = run_episode(env, controller, reset_seed, length, watch=watch)
        if args.png:
            save_png(pictures[0] if pictures else env.render(), args.png)
        if args.gif:
            save_gif(frames, args.gif)
    finally:
        env.close()
    return episode


def _written(args: argparse.Namespace) -> str:
    return f", wrote {args.png or args.gif}" if (args.png or args.gif) else ""


def _usage_problem(args: argparse.Namespace) -> str | None:
    """Which options do not go together, or ``None``."""
    if args.steps is not None and args.steps < 0:
        return f"--steps must be >= 0, got {args.steps}"
    if args.store is None:
        if args.run is not None or args.rank is not None:
            return "--run and --rank pick a record of a store: give --store PATH"
        if args.task is None or args.design is None:
            return "give --task NAME --design DIGITS, or --store PATH with --run ID --rank K"
        return None
    for option in ("protocol", "seed", "shape"):
        if getattr(args, option) is not None:
            return f"--{option} does not apply with --store: a record is replayed with its run's {option}"
    if args.rank is not None:
        if args.run is None:
            return "--rank needs --run ID"
        if args.design is not None:
            return "give either --rank K or --design DIGITS, not both"
        return None
    if args.task is None or args.design is None:
        return "with --store give --run ID --rank K, or --task NAME --design DIGITS"
    return None


def show_command(args: argparse.Namespace) -> int:
    """Run ``bench show`` (see the module docstring); returns the exit code."""
    problem = _usage_problem(args)
    if problem is not None:
        print(f"bench show: {problem}", file=sys.stderr)
        return EXIT_USAGE
    return _show_record(args) if args.store is not None else _show_design(args)


def _show_design(args: argparse.Namespace) -> int:
    seed = 0 if args.seed is None else args.seed
    try:
        task = TASKS.get(args.task)
        if not isinstance(task, EnvTask):
            raise RegistryError(f"task {args.task!r} has no environment to show (a direct task)")
        design = parse_design(args.design, args.shape)
        problem = task.check(design)
        if problem is not None:
            raise InvalidDesignError(problem)
        steps = args.steps if args.steps is not None else (0 if args.png else task.max_episode_steps)
        protocol = args.protocol or DEFAULT_PROTOCOL
        controller, reset_seed = _controller(task, design, protocol, seed) if steps > 0 else (None, seed)
    except (RegistryError, InvalidDesignError, ParameterError) as error:
        print(f"bench show: {error}", file=sys.stderr)
        return EXIT_USAGE
    episode = play(task, design, controller, reset_seed, steps, args, steps)
    print(f"{task.name} design {args.design}: return {episode.episode_return:.4f} over {episode.length} steps ({ending(episode)}){_written(args)}")
    return EXIT_OK


def _show_record(args: argparse.Namespace) -> int:
    try:
        with RunStore(args.store, readonly=True) as store:
            if args.rank is not None:
                recorded = by_rank(store, args.run, args.rank, args.task)
            else:
                recorded = by_design(store, args.task, args.design, args.run)
        record = recorded.record
        if not record.valid or record.error is not None:
            why = record.error.strip().splitlines()[-1] if record.error else record.info.get("reason", "invalid design")
            raise RecordNotFound(f"{recorded.describe()} was not simulated ({why}): nothing to replay")
        task = TASKS.get(record.task)
        replay = recorded_controller(recorded, task)
    except (StoreError, RecordNotFound, RegistryError, ParameterError) as error:
        print(f"bench show: {error}", file=sys.stderr)
        return EXIT_USAGE
    rank = f", rank {args.rank}" if args.rank is not None else ""
    head = f"{recorded.describe()}{rank}: recorded {record.fitness!r}"
    if replay.controller is None or not isinstance(task, EnvTask):
        if args.png or args.gif:
            print(f"bench show: {recorded.describe()} has no controller to play ({replay.source})", file=sys.stderr)
            return EXIT_USAGE
        print(f"{head}, replayed {replay.fitness!r} ({_agreement(record.fitness, replay.fitness)}); from {replay.source}")
        return EXIT_OK
    shown = args.steps if args.steps is not None else (0 if args.png else task.max_episode_steps)
    episode = play(task, recorded.design, replay.controller, replay.reset_seed, task.max_episode_steps, args, shown)
    print(
        f"{head}, replayed {episode.episode_return!r} ({_agreement(record.fitness, episode.episode_return)}) "
        f"over {episode.length} steps ({ending(episode)}); controller from {replay.source}{_written(args)}"
    )
    return EXIT_OK


def _agreement(recorded: float, replayed: float | None) -> str:
    if replayed is None:
        return "no fitness"
    if replayed == recorded:
        return "identical"
    return f"differs by {replayed - recorded:+.3g}"
