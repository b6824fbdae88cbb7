"""morphbench.leaderboard: metrics, statistics, tables, plots and a static site from run stores.

It reads run stores only (:mod:`morphbench.store`), never optimizers, tasks or the simulator,
and treats every store as untrusted input.

Example:
    >>> from morphbench.leaderboard import ReportOptions, build_site, load_stores  # doctest: +SKIP
    >>> dataset = load_stores(["lab.sqlite", "cluster.sqlite"])                    # doctest: +SKIP
    >>> build_site(dataset, "site/", ReportOptions(tsne_methods=("ga", "bo")))      # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from morphbench.leaderboard.loading import ComparisonKey, Dataset, MergeConflictError, Method, Run, load_stores
    from morphbench.leaderboard.metrics import KeyResult, MethodResult, TaskResult, analyse
    from morphbench.leaderboard.pilot import PilotError, PilotResult, pilot_analysis
    from morphbench.leaderboard.report import KeyReport, ReportOptions, build_report
    from morphbench.leaderboard.site import build_site
    from morphbench.leaderboard.statistics import CriticalDifference, KeyStatistics, PairwiseTests, key_statistics
    from morphbench.leaderboard.tables import Cell, Table

_EXPORTS: dict[str, str] = {
    **dict.fromkeys(["ComparisonKey", "Dataset", "MergeConflictError", "Method", "Run", "load_stores"], "loading"),
    **dict.fromkeys(["KeyResult", "MethodResult", "TaskResult", "analyse"], "metrics"),
    **dict.fromkeys(["PilotError", "PilotResult", "pilot_analysis"], "pilot"),
    **dict.fromkeys(["KeyReport", "ReportOptions", "build_report"], "report"),
    "build_site": "site",
    **dict.fromkeys(["CriticalDifference", "KeyStatistics", "PairwiseTests", "key_statistics"], "statistics"),
    **dict.fromkeys(["Cell", "Table"], "tables"),
}
"""The public names, by the submodule that defines them. They are imported on first use (PEP
562), so that importing a light submodule (``bench``'s command line imports
:mod:`morphbench.leaderboard.cli`) does not import scipy and matplotlib."""

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import a public name's submodule on first access."""
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)


def __dir__() -> list[str]:
    """The public names (and the module's own attributes)."""
    return sorted(set(globals()) | set(__all__))
