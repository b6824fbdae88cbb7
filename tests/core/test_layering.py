"""The import direction (DESIGN.md: sim <- tasks <- protocols/harness; optimizers -> the API only)
and the shared basics of :mod:`morphbench.core`, each declared there and nowhere else.

What a module imports is checked both ways: in a fresh interpreter (``sys.modules`` after the
import, which catches imports made by the package ``__init__`` files) and statically (every
``import`` statement of the source, which catches an import that only a code path would make).
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import morphbench.core

ROOT = Path(__file__).resolve().parents[2]
FOLDERS = {"morphbench": "benchmark", "morphbench.sim": "sim", "morphbench.tasks": "tasks",
           "morphbench.optimizers": "optimizers", "morphbench.leaderboard": "leaderboard"}
OPTIMIZER_API = ("morphbench.api", "morphbench.core", "morphbench.design", "morphbench.params",
                 "morphbench.rollouts", "morphbench.threads", "morphbench.optimizers")
"""What an optimizer may import of morphbench: the optimizer API (with the design space, the
parameters, the shared basics, the surrogate-rollout service and the thread guard) and its own
package."""
THIRD_PARTY_MODELS = ("gymnasium", "torch")


def modules_after_import(module: str) -> list[str]:
    """The modules ``import module`` adds to ``sys.modules`` in a fresh interpreter (beyond what
    the interpreter loads at start-up, e.g. through ``.pth`` files)."""
    code = (f"import json, sys; before = set(sys.modules); import {module}; "
            "print(json.dumps(sorted(set(sys.modules) - before)))")
    completed = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(completed.stdout)


def source_files(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


def imported_modules(path: Path) -> set[str]:
    """The absolute module names ``path`` imports anywhere (top level or inside functions)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def within(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == prefix or name.startswith(prefix + ".") for prefix in prefixes)


def test_importing_the_core_loads_nothing_but_the_standard_library_and_numpy() -> None:
    loaded = modules_after_import("morphbench.core")
    assert [m for m in loaded if m.startswith("morphbench")] == ["morphbench", "morphbench.core"]
    third_party = {m.split(".")[0] for m in loaded} - set(sys.stdlib_module_names) - {"numpy", "morphbench"}
    assert not third_party


def test_the_core_module_imports_only_the_standard_library_and_numpy() -> None:
    tops = {name.split(".")[0] for name in imported_modules(ROOT / "benchmark" / "core.py")}
    assert tops - set(sys.stdlib_module_names) == {"numpy"}


def test_importing_the_simulator_loads_no_gymnasium_torch_tasks_or_harness() -> None:
    loaded = modules_after_import("morphbench.sim")
    assert not [m for m in loaded if within(m, THIRD_PARTY_MODELS)]
    ours = {m for m in loaded if m.startswith("morphbench")}
    assert ours - {"morphbench", "morphbench.core"} == {m for m in ours if m.startswith("morphbench.sim")}


@pytest.mark.parametrize("path", source_files("sim"), ids=lambda path: path.name)
def test_the_simulator_imports_only_itself_and_the_core(path: Path) -> None:
    ours = {name for name in imported_modules(path) if name.startswith("morphbench")}
    assert all(within(name, ("morphbench.sim", "morphbench.core")) for name in ours), sorted(ours)
    assert not [name for name in imported_modules(path) if within(name, THIRD_PARTY_MODELS)]


@pytest.mark.parametrize("path", source_files("tasks"), ids=lambda path: str(path.relative_to(ROOT / "tasks")))
def test_the_tasks_import_only_the_simulator_the_design_space_and_the_core(path: Path) -> None:
    ours = {name for name in imported_modules(path) if name.startswith("morphbench")}
    allowed = ("morphbench.tasks", "morphbench.sim", "morphbench.design", "morphbench.core")
    outside = sorted(name for name in ours if not within(name, allowed))
    assert not outside, f"{path.name} imports {outside}: the protocols and the harness import the tasks, not back"


def test_importing_the_tasks_loads_no_protocol_harness_or_optimizer_api() -> None:
    ours = {m for m in modules_after_import("morphbench.tasks") if m.startswith("morphbench")}
    allowed = ("morphbench.tasks", "morphbench.sim", "morphbench.design", "morphbench.core")
    assert all(within(m, allowed) or m == "morphbench" for m in ours), sorted(ours)


@pytest.mark.parametrize("path", source_files("optimizers"), ids=lambda path: path.name)
def test_an_optimizer_imports_only_the_optimizer_api(path: Path) -> None:
    ours = {name for name in imported_modules(path) if name.startswith("morphbench")}
    outside = sorted(name for name in ours if not within(name, OPTIMIZER_API))
    assert not outside, f"{path.name} imports {outside}: an optimizer never imports the harness, simulator or a task"


def test_importing_every_optimizer_loads_no_harness_simulator_task_or_protocol() -> None:
    modules = ", ".join(f"morphbench.optimizers.{path.stem}" for path in source_files("optimizers") if path.stem != "__init__")
    ours = [m for m in modules_after_import(modules) if m.startswith("morphbench") and not m.startswith("morphbench.optimizers")]
    assert all(within(m, OPTIMIZER_API) or m == "morphbench" for m in ours), ours


def declarations(path: Path) -> set[str]:
    """The names ``path`` binds at its top level by assignment, ``def`` or ``class`` (not by import)."""
    names: set[str] = set()
    for node in ast.parse(path.read_text(), filename=str(path)).body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names.add(node.name)
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        for target in targets:
            names.update(element.id for element in ast.walk(target) if isinstance(element, ast.Name))
    return names


SHARED_BASICS = sorted(name for name in declarations(ROOT / "benchmark" / "core.py") if not name.startswith("_"))
"""The names :mod:`morphbench.core` declares."""


def test_the_core_declares_the_shared_basics() -> None:
    expected = {"EMPTY", "RIGID", "SOFT", "H_ACT", "V_ACT", "MATERIALS", "ACTUATORS", "MAX_SHAPE", "DEFAULT_SHAPE",
                "ACTION_LOW", "ACTION_HIGH", "Controller", "SineGait", "Episode", "run_episode", "parse_shape",
                "shape_problem"}
    assert expected <= set(SHARED_BASICS)


@pytest.mark.parametrize("folder", sorted(set(FOLDERS.values())))
def test_no_other_module_declares_a_shared_basic_again(folder: str) -> None:
    again = {
        f"{path.relative_to(ROOT)}: {name}"
        for path in source_files(folder) if path != ROOT / "benchmark" / "core.py"
        for name in declarations(path) & set(SHARED_BASICS)
    }
    assert not again, f"declared in morphbench.core, declared again in {sorted(again)}: import it instead"


def test_the_old_homes_of_the_basics_still_offer_them() -> None:
    from morphbench import ACTUATORS, EMPTY, DesignSpace
    from morphbench.design import MAX_SHAPE, shape_problem
    from morphbench.protocols._gait import ACTION_CENTRE, ACTION_HIGH
    from morphbench.protocols._rollout import Episode, run_episode
    from morphbench.protocols.base import Controller
    from morphbench.sim.constants import ACTION_RANGE
    from morphbench.tasks.base import ACTION_LOW
    from morphbench.tasks.cli import register_commands
    from morphbench.tasks.examples import PeriodicGait

    core = morphbench.core
    assert (ACTUATORS, EMPTY, MAX_SHAPE, shape_problem) == (core.ACTUATORS, core.EMPTY, core.MAX_SHAPE, core.shape_problem)
    assert (Episode, run_episode, Controller, PeriodicGait) == (core.Episode, core.run_episode, core.Controller, core.SineGait)
    assert ACTION_RANGE == (ACTION_LOW, ACTION_HIGH) == (core.ACTION_LOW, core.ACTION_HIGH) and ACTION_CENTRE == 1.1
    assert DesignSpace().shape == core.DEFAULT_SHAPE
    assert register_commands.__module__ == "morphbench.show"
