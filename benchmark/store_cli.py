"""The `bench store` command: maintenance of run stores.

    bench store upgrade PATH [PATH ...]
    bench store compact PATH [PATH ...]

``upgrade`` brings stores written by an older morphbench to the current schema in place, keeping
every record (like Optuna's ``optuna storage upgrade``); a store already current is left as it is.
``compact`` rewrites a store in less space, every record and every artifact's arrays kept
(:func:`morphbench.store.compact_store`): the kept actions of an optimizer such as AIEA, stored
uncompressed before morphbench 0.2, shrink a hundredfold.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from morphbench.store import SCHEMA_VERSION, StoreError, compact_store, upgrade_store

EXIT_OK, EXIT_ERROR = 0, 2


def _each_store(command: str, paths: list[Path], action: Callable[[Path], str]) -> int:
    """Do ``action`` on every store, printing what it returns or the one-line error; exit 2 if any failed."""
    status = EXIT_OK
    for path in paths:
        try:
            print(action(path))
        except StoreError as error:
            print(f"bench store {command}: {error}")
            status = EXIT_ERROR
    return status


def _upgraded(path: Path) -> str:
    before, after = upgrade_store(path)
    if before == after:
        return f"{path}: already at schema version {after}"
    return f"{path}: upgraded from schema version {before} to {after}"


def _compacted(path: Path) -> str:
    before, after = compact_store(path)
    return f"{path}: {before / 1e6:.1f} MB -> {after / 1e6:.1f} MB, every record kept"


def _upgrade(args: argparse.Namespace) -> int:
    return _each_store("upgrade", args.path, _upgraded)


def _compact(args: argparse.Namespace) -> int:
    return _each_store("compact", args.path, _compacted)


def register_commands(commands: Any) -> None:
    """Add ``store`` (with its ``upgrade`` subcommand) to the `bench` subparsers ``commands``."""
    store = commands.add_parser("store", help="maintain run stores (upgrade an older schema, compact)")
    actions = store.add_subparsers(dest="store_command", required=True)
    upgrade = actions.add_parser(
        "upgrade", help=f"bring stores to schema version {SCHEMA_VERSION} in place, keeping every record"
    )
    upgrade.add_argument("path", nargs="+", type=Path, metavar="PATH")
    upgrade.set_defaults(func=_upgrade)
    compact = actions.add_parser(
        "compact", help="rewrite stores in less space (artifacts compressed), keeping every record; stop commands using them first"
    )
    compact.add_argument("path", nargs="+", type=Path, metavar="PATH")
    compact.set_defaults(func=_compact)
