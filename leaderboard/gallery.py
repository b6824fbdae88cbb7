"""The gallery of a task's page: its best designs drawn in their world, the top few animated.

For each task of a comparison key the best distinct designs any method found
(:data:`GALLERY_DESIGNS`, best first) are drawn in the task's world at the start of an episode
(:class:`morphbench.tasks.render.Renderer` through the task's environment). For the best
``animations`` of them the recorded controller is replayed: the key's protocol rebuilds it from
the evaluation's record (``Protocol.controller(design, evaluation)`` with the recorded ``info`` and
artifacts, read and checked by :func:`morphbench.leaderboard.loading.read_evaluation_detail`),
the episode is played from ``reset(seed=info["reset_seed"])`` and written as a GIF that plays
in real time (every :data:`morphbench.tasks.render.GIF_STRIDE`-th control step), with the replayed
return beside the recorded fitness in the caption.

Unlike the rest of the leaderboard, the gallery needs the tasks (and, for animations, the
protocol) installed: it imports them only when it runs, and a task it cannot draw gets a note
saying why instead of pictures (not installed, a direct task without a world, recorded with a
task version other than the installed one, or a record without a replayable controller). The
build stays bounded: at most :data:`GALLERY_DESIGNS` pictures and ``animations`` episodes of at
most the task's episode length per task.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morphbench.core import run_episode
from morphbench.leaderboard.loading import UNKNOWN_VERSION, read_evaluation_detail
from morphbench.leaderboard.metrics import KeyResult
from morphbench.leaderboard.naming import file_stem
from morphbench.store import StoreError

GALLERY_DESIGNS = 6
"""Best distinct designs drawn per task."""
GALLERY_CELL_PIXELS = 10
"""Pixels per voxel edge of the gallery's pictures and animations (a 5 x 5 robot is 50 pixels wide)."""
GALLERY_FOLDER = "gallery"


@dataclass(frozen=True)
class GalleryItem:
    """One picture or animation.

    Attributes:
        path: file path relative to the key folder.
        caption: what it shows (method, fitness, design, replay).
        size: ``(width, height)`` in pixels.
    """

    path: str
    caption: str
    size: tuple[int, int]


@dataclass
class Gallery:
    """A task's gallery: its items, best first, and a note on what could not be drawn."""

    items: list[GalleryItem] = field(default_factory=list)
    note: str = ""


def best_overall(result: KeyResult, task: str, count: int = GALLERY_DESIGNS) -> list[tuple[np.ndarray, float, str, str]]:
    """The best distinct designs of any method on ``task``: ``(design, fitness, run id, method)``, best first."""
    candidates = [(design, fitness, run_id, label)
                  for label, method in result.tasks[task].methods.items()
                  for design, fitness, run_id in method.best_designs]
    candidates.sort(key=lambda item: -item[1])
    chosen, seen = [], set()
    for item in candidates:
        code = item[0].tobytes()
        if code not in seen:
            seen.add(code)
            chosen.append(item)
        if len(chosen) == count:
            break
    return chosen


def render_gallery(result: KeyResult, task: str, folder: Path, animations: int) -> Gallery:
    """Draw ``task``'s best designs into ``folder/gallery`` and animate the best ``animations``.

    Returns:
        The gallery; its note says what was not drawn and why (never an exception for a task
        or record it cannot draw).
    """
    task_result = result.tasks[task]
    spec = _installed_task(task_result.name)
    if isinstance(spec, str):
        return Gallery(note=spec)
    installed = str(getattr(spec, "version", UNKNOWN_VERSION))
    if task_result.version not in (UNKNOWN_VERSION, installed):
        return Gallery(note=f"Not drawn: the runs recorded {task_result.name} version {task_result.version}, this "
                            f"installation has version {installed}, so its world may differ.")
    from morphbench.design import DesignSpace
    from morphbench.tasks.render import save_gif, save_png

    space = DesignSpace(result.key.design_shape)
    out = folder / GALLERY_FOLDER
    out.mkdir(parents=True, exist_ok=True)
    stores = {run.run_id: run.store for run in result.runs}
    gallery = Gallery()
    problems: dict[str, list[int]] = {}
    for rank, (codes, fitness, run_id, label) in enumerate(best_overall(result, task), start=1):
        design = np.asarray(codes, dtype=np.int64).reshape(result.key.design_shape)
        digits = space.encode(design)
        stem = f"{file_stem(task)}-{rank}"
        caption = f"#{rank} {label}: fitness {fitness:.4g}, design {digits}"
        if rank <= animations:
            try:
                frames, replayed = _replay(result, spec, task_result.name, stores[run_id], run_id, digits, design)
            except Exception as error:  # noqa: BLE001 - an untrusted record may fail anywhere in a replay
                problems.setdefault(f"not animated: {type(error).__name__}: {str(error)[:120]}", []).append(rank)
            else:
                save_gif(frames, out / f"{stem}.gif")
                gallery.items.append(GalleryItem(f"{GALLERY_FOLDER}/{stem}.gif",
                                                 f"{caption}; replayed return {replayed:.4g}",
                                                 (frames[0].shape[1], frames[0].shape[0])))
                continue
        try:
            frame = _still(spec, design)
        except Exception as error:  # noqa: BLE001 - a design the store calls valid may not build here
            problems.setdefault(f"not drawn: {type(error).__name__}: {str(error)[:120]}", []).append(rank)
            continue
        save_png(frame, out / f"{stem}.png")
        gallery.items.append(GalleryItem(f"{GALLERY_FOLDER}/{stem}.png", caption, (frame.shape[1], frame.shape[0])))
    if problems:
        gallery.note = "; ".join(f"{', '.join(f'#{r}' for r in ranks)} {why}" for why, ranks in problems.items()) + "."
    if task_result.version == UNKNOWN_VERSION:
        gallery.note = (gallery.note + " " if gallery.note else "") + (
            f"The runs did not record their task version; drawn with the installed {task_result.name} "
            f"version {installed}.")
    return gallery


def _installed_task(name: str) -> object:
    """The installed environment task ``name``, or a note saying why there is none."""
    try:
        from morphbench.registry import TASKS, RegistryError
        from morphbench.tasks.spec import EnvTask
    except ImportError as error:
        return f"Not drawn: the tasks cannot be imported here ({error})."
    try:
        spec = TASKS.get(name)
    except RegistryError:
        return f"Not drawn: task {name} is not installed here."
    if not isinstance(spec, EnvTask):
        return f"Not drawn: {name} is a direct task without a world; see the design grids below."
    return spec


def _still(spec: object, design: np.ndarray) -> np.ndarray:
    """The design in its world at the start of an episode."""
    env = spec.make_env(design, render_mode="rgb_array", cell_pixels=GALLERY_CELL_PIXELS)
    try:
        env.reset(seed=0)
        return env.render()
    finally:
        env.close()


def _replay(result: KeyResult, spec: object, task: str, store: Path, run_id: str, digits: str,
            design: np.ndarray) -> tuple[list[np.ndarray], float]:
    """Frames and return of the recorded controller's episode of one evaluation."""
    from morphbench.evaluation import Evaluation
    from morphbench.registry import PROTOCOLS
    from morphbench.tasks.render import GIF_STRIDE

    detail = read_evaluation_detail(store, run_id, task, digits)
    reset_seed = detail.info.get("reset_seed")
    if not isinstance(reset_seed, int) or isinstance(reset_seed, bool) or reset_seed < 0:
        raise StoreError("the record has no reset seed to replay from")
    protocol = PROTOCOLS.get(result.key.protocol)(**json.loads(result.key.protocol_params))
    controller = protocol.controller(design, Evaluation(detail.fitness, detail.info, detail.artifacts))
    env = spec.make_env(design, render_mode="rgb_array", cell_pixels=GALLERY_CELL_PIXELS)
    frames: list[np.ndarray] = []

    def watch(taken: int) -> None:
        if taken % GIF_STRIDE == 0:
            frames.append(env.render())

    try:
        episode = run_episode(env, controller, reset_seed, spec.max_episode_steps, watch=watch)
    finally:
        env.close()
    return frames, episode.episode_return
