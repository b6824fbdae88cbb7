"""Synthetic run stores with hand-chosen fitness, written through RunStore as the harness would."""

from __future__ import annotations

import json
import sqlite3
import zlib
from dataclasses import replace
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from morphbench.store import EvaluationRecord, Provenance, RunSpec, RunStore

PROVENANCE = Provenance(optimizer_version="1.0", morphbench_version="0.1.0", git_revision="abc1234",
                        machine={"host": "test"})
SHAPE = (5, 5)


def distinct_design(number: int, cells: int = 25) -> str:
    """A different valid-looking digit string for every ``number`` (base-4 digits of it, plus 1)."""
    digits = []
    for _ in range(cells):
        digits.append(str(number % 4 + 1))
        number //= 4
    return "".join(digits)


def write_run(
    path: Path,
    optimizer: str,
    fitness: dict[str, Sequence[float]],
    seed: int = 0,
    budget: int | None = None,
    protocol: str = "sine",
    protocol_params: dict | None = None,
    optimizer_params: dict | None = None,
    designs: dict[str, Sequence[str]] | None = None,
    valid: dict[str, Sequence[bool]] | None = None,
    status: str = "finished",
    shape: tuple[int, int] = SHAPE,
    info: dict[str, Sequence[dict]] | None = None,
    seconds: float = 0.5,
) -> RunSpec:
    """Write one run with the given fitness per task (in charge order) and return its spec.

    Designs default to distinct strings that differ between tasks, seeds and optimizers; ``info``
    gives each evaluation's info (default empty).
    """
    spec = RunSpec(
        optimizer=optimizer,
        tasks=tuple(sorted(fitness)),
        seed=seed,
        protocol=protocol,
        protocol_params=protocol_params or {},
        optimizer_params=optimizer_params or {},
        budget=budget if budget is not None else max(len(f) for f in fitness.values()),
        design_shape=shape,
    )
    cells = shape[0] * shape[1]
    with RunStore(path) as store:
        store.ensure_run(spec, PROVENANCE)
        for task, values in fitness.items():
            base = zlib.crc32(f"{optimizer}/{seed}/{task}".encode()) % 100_000 * 1000
            for index, value in enumerate(values):
                design = designs[task][index] if designs else distinct_design(base + index, cells)
                ok = valid[task][index] if valid else True
                extra = info[task][index] if info else {}
                store.add_evaluation(EvaluationRecord(spec.run_id, task, index, index // 2, design, value, ok, seconds,
                                                      info=extra))
        if status != "running":
            store.finish(spec.run_id, "test", status, None, len(values), 0)
    return spec


def set_run_versions(path: Path, run_id: str, sim_version: str | None = None,
                     task_versions: dict[str, str] | None = None, surrogate_steps: int | None = None) -> None:
    """Overwrite a run's recorded simulator version, task versions or surrogate steps (those given)."""
    db = sqlite3.connect(path)
    with db:
        for column, value in (("sim_version", sim_version), ("surrogate_steps", surrogate_steps),
                              ("task_versions", None if task_versions is None else json.dumps(task_versions))):
            if value is not None:
                db.execute(f"UPDATE runs SET {column} = ? WHERE run_id = ?", (value, run_id))
    db.close()


@pytest.fixture
def store_path(tmp_path: Path) -> Path:
    """A fresh store file name."""
    return tmp_path / "runs.sqlite"


@pytest.fixture
def make_run(store_path: Path) -> Callable[..., RunSpec]:
    """``make_run(optimizer, {task: fitness}, **options)`` writes a run into :func:`store_path`."""
    def make(optimizer: str, fitness: dict[str, Sequence[float]], path: Path | None = None, **options) -> RunSpec:
        return write_run(path or store_path, optimizer, fitness, **options)
    return make


HOSTILE_OPTIMIZER = "<script>alert(1)</script>"
HOSTILE_TASK = "<img src=x onerror=alert(2)>"


def write_small_benchmark(path: Path) -> None:
    """Three methods (one with a hostile name) on two tasks plus a hostile task, two seeds, budget 12.

    The hostile method's runs report diagnostics (:func:`write_diagnostics`); the first one also
    holds a diagnostics row that is not JSON.
    """
    skills = {"ga": 0.0, "bo": 1.0, HOSTILE_OPTIMIZER: 2.0}
    for seed in range(2):
        for name, skill in skills.items():
            fitness = {task: [skill + 0.1 * i + 0.05 * seed + offset for i in range(12)]
                       for offset, task in enumerate(("Walker-v0", "Climber-v0", HOSTILE_TASK))}
            spec = write_run(path, name, fitness, seed=seed)
            if name == HOSTILE_OPTIMIZER:
                write_diagnostics(path, spec, seed)
                if seed == 0:
                    db = sqlite3.connect(path)
                    with db:
                        db.execute("INSERT INTO diagnostics VALUES (?, 99, '', '{not json')", (spec.run_id,))
                    db.close()
    write_run(path, "ga", {"Walker-v0": [0.0]}, seed=9, budget=12, status="running")


def write_diagnostics(path: Path, spec: RunSpec, seed: int, generations: int = 6) -> None:
    """Diagnostics as an optimizer reports them through ``Optimizer.record``: per task ``spread``
    (``generation + seed``, ``null`` in generation 0) and run-wide ``<loss>`` (``1 / (generation + 1)``)."""
    with RunStore(path) as store:
        for generation in range(generations):
            for task in spec.tasks:
                store.add_diagnostics(spec.run_id, generation, task, {"spread": generation + seed or None})
            store.add_diagnostics(spec.run_id, generation, None, {"<loss>": 1.0 / (generation + 1)})


@pytest.fixture(scope="session")
def small_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A leaderboard site built once from :func:`write_small_benchmark`; returns its folder."""
    from morphbench.leaderboard.loading import load_stores
    from morphbench.leaderboard.report import ReportOptions
    from morphbench.leaderboard.site import build_site

    folder = tmp_path_factory.mktemp("site")
    store = folder / "small.sqlite"
    write_small_benchmark(store)
    build_site(load_stores([store]), folder / "site", ReportOptions(tsne_methods=("ga", "bo")))
    return folder / "site"


@pytest.fixture
def versions() -> Callable[..., None]:
    """:func:`set_run_versions`: give a run schema 2's version and surrogate-step columns."""
    return set_run_versions


SUITE_SHIFTS = {"random": 0.0, "ga": 1.0, "bo": 2.0}
SUITE_OFFSETS = {"Walker-v0": 0.0, "Climber-v0": 10.0, "Carrier-v0": 100.0}
SUITE_BUDGET = 10


def write_shifted_suite(path: Path) -> None:
    """3 methods x 3 tasks x 5 seeds, budget 10: random search's run with seed s climbs linearly from
    ``offset + 0.1 s`` to ``offset + 0.1 s + 1``; ga and bo are the same shifted up by 1 and 2. Every
    evaluation records 100 environment steps and takes 0.5 s."""
    for name, shift in SUITE_SHIFTS.items():
        for task, offset in SUITE_OFFSETS.items():
            for seed in range(5):
                fitness = [offset + shift + 0.1 * seed + i / (SUITE_BUDGET - 1) for i in range(SUITE_BUDGET)]
                write_run(path, name, {task: fitness}, seed=seed,
                          info={task: [{"env_steps": 100}] * SUITE_BUDGET})


@pytest.fixture(scope="session")
def shifted_suite_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The store of :func:`write_shifted_suite`, written once."""
    path = tmp_path_factory.mktemp("suite") / "suite.sqlite"
    write_shifted_suite(path)
    return path


ROBOT_DESIGNS = {"random": "3333333333330333303333033", "ga": "4444444444440444404444044"}
"""Two walkers (horizontal, vertical actuators) for the gallery's tiny robot runs."""


def write_robot_runs(path: Path) -> None:
    """Two runs on Walker-v0, one evaluation each, recorded from the real ``sine`` protocol (one episode)."""
    from morphbench.design import DesignSpace
    from morphbench.evaluation import evaluation_seed
    from morphbench.registry import PROTOCOLS, TASKS
    from morphbench.sim import SIM_VERSION

    task, protocol = TASKS.get("Walker-v0"), PROTOCOLS.get("sine")()
    provenance = replace(PROVENANCE, sim_version=SIM_VERSION, task_versions={task.name: task.version})
    with RunStore(path) as store:
        for optimizer, digits in ROBOT_DESIGNS.items():
            spec = RunSpec(optimizer, ("Walker-v0",), 0, "sine", protocol.params, {}, 1, SHAPE)
            store.ensure_run(spec, provenance)
            evaluation = protocol.evaluate(task, DesignSpace(SHAPE).decode(digits), evaluation_seed(0, task.name, digits))
            store.add_evaluation(EvaluationRecord(spec.run_id, task.name, 0, 0, digits, evaluation.fitness, True, 1.0,
                                                  info=evaluation.info))
            store.finish(spec.run_id, "test", "finished", None, 1, 0)


@pytest.fixture(scope="session")
def robot_site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A site of :func:`write_robot_runs` with the best design animated; returns its folder."""
    from morphbench.leaderboard.loading import load_stores
    from morphbench.leaderboard.report import ReportOptions
    from morphbench.leaderboard.site import build_site

    folder = tmp_path_factory.mktemp("robot-site")
    write_robot_runs(folder / "robots.sqlite")
    build_site(load_stores([folder / "robots.sqlite"]), folder / "site", ReportOptions(figure_formats=("png",),
                                                                                        animations=1))
    return folder / "site"
