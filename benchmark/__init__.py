"""morphbench: a benchmark suite for soft-robot morphology optimizers.

The public API: the design space (:class:`DesignSpace` and the material ids), the optimizer
API (:class:`Optimizer`, :class:`Candidate`, :class:`Result`, :class:`Param`) and the
registries of optimizers, tasks and protocols.

The names below are loaded on first use (PEP 562), so that importing a subpackage such as
:mod:`morphbench.sim` or the shared basics :mod:`morphbench.core` loads only what it needs, not
the optimizer API; ``from morphbench import Optimizer`` and ``morphbench.DesignSpace`` work as
usual.
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("morphbench")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

_PUBLIC: dict[str, str] = {
    "ACTUATORS": "morphbench.core",
    "EMPTY": "morphbench.core",
    "H_ACT": "morphbench.core",
    "MATERIALS": "morphbench.core",
    "RIGID": "morphbench.core",
    "SOFT": "morphbench.core",
    "V_ACT": "morphbench.core",
    "Candidate": "morphbench.api",
    "DesignSpace": "morphbench.design",
    "InvalidDesignError": "morphbench.design",
    "Optimizer": "morphbench.api",
    "Param": "morphbench.params",
    "ParameterError": "morphbench.params",
    "Result": "morphbench.api",
}
"""Each public name and the module that declares it."""

__all__ = [*_PUBLIC, "__version__"]


def __getattr__(name: str) -> Any:
    """Load a public name from the module that declares it (once; it is then a plain attribute)."""
    if name not in _PUBLIC:
        raise AttributeError(f"module 'morphbench' has no attribute {name!r}")
    value = getattr(import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_PUBLIC})
