"""Ship the reference as it stands: the checkpoint of a table being computed, in one command.

    python scripts/ship_reference.py --from STORE [--partial] [--skip-site]

What a maintainer does at each stop of the reference's computation (docs/reference.md,
"Results"), in order, each step through morphbench's own commands:

1. a consistent copy of STORE (``morphbench.reference.compact_copy``, SQLite's online backup, so
   the commands computing it may still be running), compacted (``bench store compact``), written
   over studies/reference-sine.sqlite,
   the store that is committed and resumes;
2. the copy packed as the shipped reference (``bench reference pack``, ``--partial`` while the
   table is incomplete);
3. the README's headline and docs/reference.md's claims replaced, between their markers, by
   ``bench reference headline`` and ``bench reference claims`` (the tests check both);
4. the site rebuilt into docs/site/ (``bench leaderboard --reference``), unless ``--skip-site``.

The "Shipped now" paragraph of docs/reference.md (which runs, sizes, dates) is written by hand.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import shutil
import sys
import tempfile
from pathlib import Path

from morphbench.cli import main as bench
from morphbench.reference import compact_copy

ROOT = Path(__file__).resolve().parents[1]
COMMITTED_STORE = ROOT / "studies" / "reference-sine.sqlite"
SITE = ROOT / "docs" / "site"
PASTES = (
    (ROOT / "README.md", "<!-- reference headline: the output of `bench reference headline` -->",
     "<!-- end of the reference headline -->", ["reference", "headline"]),
    (ROOT / "docs" / "reference.md", "<!-- claims: the output of `bench reference claims` -->",
     "<!-- end of the claims -->", ["reference", "claims"]),
)
"""(file, start marker, end marker, the bench command whose output goes between them)."""


def _bench(*argv: str) -> str:
    """Run ``bench argv`` in this process; its standard output, or exit with its status."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        status = bench(list(argv))
    if status != 0:
        sys.exit(f"ship_reference: bench {' '.join(argv)} exited {status}")
    return out.getvalue()


def snapshot(source: Path, target: Path) -> None:
    """A consistent copy of the store ``source`` (only read) at ``target``, its artifacts compressed."""
    compact_copy(source, target)
    print(_bench("store", "compact", str(target)).strip())


def paste(path: Path, start: str, end: str, text: str) -> None:
    """Replace what lies between the markers ``start`` and ``end`` in ``path`` by ``text``."""
    content = path.read_text(encoding="utf-8")
    if content.count(start) != 1 or content.count(end) != 1:
        sys.exit(f"ship_reference: {path} must hold each marker once: {start} ... {end}")
    head, rest = content.split(start)
    _, tail = rest.split(end)
    path.write_text(f"{head}{start}\n{text.strip()}\n{end}{tail}", encoding="utf-8")


def main() -> None:
    """Parse the command line and ship the reference (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--from", dest="source", type=Path, required=True, metavar="STORE",
                        help="the store the reference is computed into")
    parser.add_argument("--partial", action="store_true", help="the table is incomplete: ship it labelled partial")
    parser.add_argument("--skip-site", action="store_true", help="leave docs/site/ as it is")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        copy = Path(scratch) / "reference.sqlite"
        snapshot(args.source, copy)
        shutil.copyfile(copy, COMMITTED_STORE)
    print(_bench("reference", "pack", str(COMMITTED_STORE), *(["--partial"] if args.partial else [])).strip())
    for path, start, end, command in PASTES:
        paste(path, start, end, _bench(*command))
        print(f"{path.relative_to(ROOT)}: {' '.join(command)} pasted")
    if not args.skip_site:
        with tempfile.TemporaryDirectory() as scratch:
            built = Path(scratch) / "site"
            _bench("leaderboard", "--reference", "--out", str(built), "--animations", "0", "--formats", "png")
            shutil.rmtree(SITE)
            shutil.copytree(built, SITE)
        print(f"{SITE.relative_to(ROOT)} rebuilt")


if __name__ == "__main__":
    main()
