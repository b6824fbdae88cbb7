"""Maps the top-level source folders into the single ``morphbench`` import namespace.

Metadata lives in pyproject.toml; this file only computes ``packages`` and ``package_dir`` so
that ``benchmark/`` installs as ``morphbench``, ``sim/`` as ``morphbench.sim`` and so on, with
every sub-folder that holds an ``__init__.py`` picked up automatically. Nothing installs as a
top-level ``sim``, ``tasks``, ``optimizers``, ``benchmark`` or ``leaderboard``.

It also declares two compiled helpers (cffi) as *optional* extensions: the simulator's step
helper ``morphbench.sim._stepper`` (``sim/_stepper_build.py``) and PPO's observation step
``morphbench.protocols._observe`` (``benchmark/protocols/_observe_build.py``). Where they cannot
be built (no C compiler, no cffi at build time) the install still succeeds and the simulator and
PPO use their pure-Python paths, with identical results.
"""

import sys
from pathlib import Path

from setuptools import Extension, setup

ROOT = Path(__file__).parent
FOLDERS = {
    "morphbench": "benchmark",
    "morphbench.sim": "sim",
    "morphbench.tasks": "tasks",
    "morphbench.optimizers": "optimizers",
    "morphbench.leaderboard": "leaderboard",
}
HELPERS = {"sim": ("_stepper_build", "build/stepper"), "benchmark/protocols": ("_observe_build", "build/observe")}
"""Folder -> (the helper's cffi build module there, where cffi writes its C source, relative to
the project root as setup.py runs)."""


def _packages() -> tuple[list[str], dict[str, str]]:
    packages: list[str] = []
    package_dir: dict[str, str] = {}
    for package, folder in FOLDERS.items():
        package_dir[package] = folder
        for init in sorted((ROOT / folder).rglob("__init__.py")):
            relative = init.parent.relative_to(ROOT / folder)
            packages.append(".".join((package, *relative.parts)))
    return packages, package_dir


def _extensions() -> list[Extension]:
    """The optional helpers, leaving out any whose C source cffi cannot even generate."""
    extensions = []
    for folder, (module, generated) in HELPERS.items():
        sys.path.insert(0, str(ROOT / folder))
        try:
            ffibuilder = __import__(module).ffibuilder
        except ImportError as error:
            print(f"morphbench: not building {folder}/{module}'s helper ({error}); using the pure-Python path")
            continue
        finally:
            sys.path.pop(0)
        extension = ffibuilder.distutils_extension(tmpdir=generated)
        extension.optional = True
        extensions.append(extension)
    return extensions


PACKAGES, PACKAGE_DIR = _packages()
setup(packages=PACKAGES, package_dir=PACKAGE_DIR, ext_modules=_extensions())
