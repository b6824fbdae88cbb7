"""Fixtures shared by every test folder."""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from morphbench.registry import REGISTRIES

# Ray clusters of the tests listen on 127.0.0.1 only and need no token (the variables are read
# when ray is imported, so they are set before any test imports it).
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
os.environ.setdefault("RAY_AUTH_MODE", "disabled")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")


def _refresh_registries() -> None:
    importlib.invalidate_caches()
    for registry in REGISTRIES.values():
        registry.refresh()


@pytest.fixture
def install_plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[..., Path]]:
    """Install a throw-away plugin distribution for this test only.

    Call it with a distribution name, ``{group: {name: "module:attr"}}`` and
    ``{module_name: source}``. It writes the modules and a ``.dist-info`` folder into a temporary
    directory on ``sys.path`` (and ``PYTHONPATH``, so subprocesses and spawned workers see it
    too) and refreshes the registries. Returns that directory.
    """
    root = tmp_path / "plugins"
    root.mkdir()
    monkeypatch.syspath_prepend(str(root))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(root), os.environ.get("PYTHONPATH")])))
    written: list[str] = []

    def install(distribution: str, entry_points: dict[str, dict[str, str]], modules: dict[str, str], version: str = "1.0") -> Path:
        for module, source in modules.items():
            (root / f"{module}.py").write_text(source)
            written.append(module)
        info = root / f"{distribution.replace('-', '_')}-{version}.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {distribution}\nVersion: {version}\n")
        lines = []
        for group, names in entry_points.items():
            lines.append(f"[{group}]")
            lines += [f"{name} = {target}" for name, target in names.items()]
        (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
        _refresh_registries()
        return root

    yield install
    for module in written:
        sys.modules.pop(module, None)
    _refresh_registries()


PACED_RANDOM = '''
import os
import time

import numpy as np
from morphbench import Candidate, Optimizer, Param


class PacedRandom(Optimizer):
    """Random designs, ``batch`` per generation; each ask sleeps MORPHBENCH_TEST_ASK_SECONDS and
    each tell MORPHBENCH_TEST_TELL_SECONDS (default 0), read when the call is made."""

    name = "paced-random"
    parameters = {"batch": Param(2, "designs per generation", low=1)}

    def __init__(self, space, tasks, seed, **params):
        super().__init__(space, tasks, seed, **params)
        self.rng = np.random.default_rng(seed)

    def ask(self):
        time.sleep(float(os.environ.get("MORPHBENCH_TEST_ASK_SECONDS", "0")))
        return [Candidate(self.tasks[0], design) for design in self.space.sample(self.rng, self.params["batch"])]

    def tell(self, results):
        time.sleep(float(os.environ.get("MORPHBENCH_TEST_TELL_SECONDS", "0")))
'''
"""A random search whose calls take as long as a test needs (a BO's fit, a VAE's training)."""


@pytest.fixture
def paced_random(install_plugin: Callable[..., Path]) -> None:
    """Register ``paced-random`` (:data:`PACED_RANDOM`) for this test."""
    install_plugin("paced-random", {"morphbench.optimizers": {"paced-random": "paced_random:PacedRandom"}},
                   {"paced_random": PACED_RANDOM})
