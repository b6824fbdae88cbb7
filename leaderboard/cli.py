"""The ``bench report`` and ``bench leaderboard`` commands, registered into the main ``bench`` parser.

The main CLI (``morphbench.cli``) calls :func:`register_commands` with its subparsers; each
command's ``func`` takes the parsed arguments and returns the exit code: 0 on success, 2 when a
store is refused (missing, malformed or hostile, or two stores conflict) or an option is bad.
The analysis and plotting modules (scipy, matplotlib) are imported when a command runs, not
when the parser is built, so that every other ``bench`` command starts without them.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from morphbench.leaderboard.defaults import (
    ALPHA,
    ANIMATED_DESIGNS,
    CONFIDENCE,
    DIVERSITY_POOLINGS,
    DIVERSITY_TOP_PERCENTS,
    FIGURE_FORMATS,
    REACH_FRACTIONS,
    SUPPORTED_FIGURE_FORMATS,
)
from morphbench.states import VerificationStatus
from morphbench.store import StoreError

if TYPE_CHECKING:
    from morphbench.leaderboard.loading import Dataset
    from morphbench.leaderboard.report import ReportOptions

EXIT_OK = 0
EXIT_REFUSED = 2


def register_commands(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``report`` and ``leaderboard`` subcommands to ``subparsers``."""
    report = subparsers.add_parser(
        "report", help="tables and paper figures from run stores",
        description="Compute the metrics, statistics, tables (Markdown, CSV, LaTeX, HTML, JSON) and figures "
                    "(PNG, SVG) of one or more run stores into a folder.")
    _add_options(report)
    report.set_defaults(func=run_report)
    leaderboard = subparsers.add_parser(
        "leaderboard", help="a static leaderboard site from run stores",
        description="Merge run stores (e.g. from several machines) and write a static site: an index with the "
                    "overall ranking, a page per task, and every table as CSV and JSON. Opens from disk.")
    _add_options(leaderboard)
    leaderboard.add_argument("--animations", type=int, default=ANIMATED_DESIGNS, metavar="N",
                             help="best designs per task whose recorded controller the gallery animates "
                                  f"(default {ANIMATED_DESIGNS}; 0: pictures only)")
    leaderboard.add_argument("--no-gallery", action="store_true",
                             help="skip the gallery (pictures and animations of the best designs)")
    leaderboard.set_defaults(func=run_leaderboard)


def _add_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--store", nargs="+", default=[], type=Path, metavar="PATH",
                        help="run store files (required unless --reference)")
    parser.add_argument("--reference", action="store_true",
                        help="place the stores' runs into the reference shipped with morphbench, beside its runs of "
                             "the same comparison key; without --store, the reference alone (docs/reference.md)")
    parser.add_argument("--out", required=True, type=Path, metavar="DIR", help="output folder (created)")
    parser.add_argument("--formats", nargs="+", default=list(FIGURE_FORMATS), choices=SUPPORTED_FIGURE_FORMATS,
                        metavar="FORMAT", help=f"paper figure formats, of {', '.join(SUPPORTED_FIGURE_FORMATS)} "
                                               f"(default: {' '.join(FIGURE_FORMATS)})")
    parser.add_argument("--fractions", nargs="+", type=float, default=list(REACH_FRACTIONS), metavar="Q",
                        help="fractions of the best known fitness for evaluations-to-reach "
                             f"(default: {' '.join(map(str, REACH_FRACTIONS))})")
    parser.add_argument("--top-percent", nargs="+", type=float, default=list(DIVERSITY_TOP_PERCENTS), metavar="K",
                        help="top k %% pools of the diversity metric "
                             f"(default: {' '.join(f'{k:g}' for k in DIVERSITY_TOP_PERCENTS)})")
    parser.add_argument("--alpha", type=float, default=ALPHA, help=f"significance level (default {ALPHA})")
    parser.add_argument("--confidence", type=float, default=CONFIDENCE,
                        help=f"level of every bootstrap interval and band (default {CONFIDENCE})")
    parser.add_argument("--diversity-pooling", default=DIVERSITY_POOLINGS[0], choices=DIVERSITY_POOLINGS,
                        help="top-k %% pools of the diversity metric: each run its own ('runs', the default) or "
                             "every run of every method pooled ('pooled')")
    parser.add_argument("--tsne", nargs="+", default=[], metavar="METHOD",
                        help="pilot analysis: embed the top 10 %% designs of these methods per task with t-SNE")
    parser.add_argument("--fidelity", type=Path, default=None, metavar="FILE",
                        help="protocol-fidelity study whose agreement with the paper preset the tables state per "
                             "task (bench study report's protocol-fidelity.json; default: the one shipped)")
    parser.add_argument("--verify", type=int, default=None, metavar="N",
                        help="first re-simulate N records of every run (bench verify) and mark each run verified, "
                             "unverified or failed")


def _options(args: argparse.Namespace) -> ReportOptions:
    from morphbench.leaderboard.report import ReportOptions

    site = {"gallery": not args.no_gallery, "animations": args.animations} if hasattr(args, "animations") else {}
    return ReportOptions(fractions=tuple(args.fractions), top_percents=tuple(args.top_percent), alpha=args.alpha,
                         confidence=args.confidence, figure_formats=tuple(args.formats),
                         tsne_methods=tuple(args.tsne), diversity_pooling=args.diversity_pooling,
                         fidelity=args.fidelity, **site)


def _command(name: str, action: Callable[[argparse.Namespace], str]) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        try:
            message = action(args)
        except (StoreError, ValueError) as error:
            print(f"bench {name}: {error}", file=sys.stderr)
            return EXIT_REFUSED
        print(message)
        return EXIT_OK

    run.__name__ = f"run_{name}"
    run.__doc__ = f"Run ``bench {name}`` with parsed arguments; returns the exit code."
    return run


def _dataset(args: argparse.Namespace) -> Dataset:
    """The stores' runs, placed into the shipped reference with ``--reference``."""
    if args.reference:
        from morphbench.leaderboard.reference_table import load_with_reference

        return load_with_reference(args.store)
    if not args.store:
        raise ValueError("give the run stores to read with --store PATH [PATH ...] (or --reference for the "
                         "reference shipped with morphbench)")
    from morphbench.leaderboard.loading import load_stores

    return load_stores(args.store)


def _verification(args: argparse.Namespace, dataset: Dataset) -> dict[str, VerificationStatus] | None:
    """run id -> verified | unverified | failed when ``--verify N`` is given, else ``None``.

    The stores given are verified; with ``--reference`` alone, the reference (placed beside a
    user's stores, it is verified on its own: ``bench verify --reference``).
    """
    if args.verify is None:
        return None
    from morphbench.verify import verification_statuses

    return verification_statuses(args.store or dataset.stores, args.verify)


def _verification_line(verification: dict[str, VerificationStatus] | None) -> str:
    if verification is None:
        return ""
    from morphbench.verify import describe_statuses

    return "\n" + describe_statuses(verification)


def _report(args: argparse.Namespace) -> str:
    from morphbench.leaderboard.report import build_report

    options = _options(args)
    dataset = _dataset(args)
    verification = _verification(args, dataset)
    reports = build_report(dataset, args.out, options, verification)
    return (f"report of {len(dataset.runs)} runs in {len(reports)} comparison group(s) "
            f"written to {args.out / 'report.md'}{_verification_line(verification)}")


def _leaderboard(args: argparse.Namespace) -> str:
    from morphbench.leaderboard.site import build_site

    options = _options(args)
    dataset = _dataset(args)
    verification = _verification(args, dataset)
    index = build_site(dataset, args.out, options, verification)
    return f"leaderboard of {len(dataset.runs)} runs written to {index}{_verification_line(verification)}"


run_report = _command("report", _report)
run_leaderboard = _command("leaderboard", _leaderboard)
