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
from pathlib import Path
from typing import Any

from morphbench.store import SCHEMA_VERSION, StoreError, compact_store, upgrade_store

EXIT_OK, EXIT_ERROR = 0, 2


def _upgrade(args: argparse.Namespace) -> int:
    status = EXIT_OK
    for path in args.path:
        try:
            before, after = upgrade_store(path)
        except StoreError as error:
            print(f"bench store upgrade: {error}")
            status = EXIT_ERROR
            continue
        if before == after:
            print(f"{path}: already at schema version {after}")
        else:
            print(f"{path}: upgraded from schema version {before} to {after}")
    return status


def _compact(args: argparse.Namespace) -> int:
    status = EXIT_OK
    for path in args.path:
        try:
            before, after = compact_store(path)
        except StoreError as error:
            print(f"bench store compact: {error}")
            status = EXIT_ERROR
            continue
        print(f"{path}: {before / 1e6:.1f} MB -> {after / 1e6:.1f} MB, every record kept")
    return status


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
