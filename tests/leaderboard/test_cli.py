"""The report and leaderboard subcommands, on a parser built as the main CLI builds it."""

from __future__ import annotations

import argparse
import sqlite3

import pytest

from morphbench.leaderboard.cli import EXIT_OK, EXIT_REFUSED, register_commands


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="bench")
    register_commands(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


@pytest.fixture
def tiny_store(make_run, store_path):
    make_run("ga", {"Walker-v0": [1.0, 2.0, 3.0]})
    make_run("bo", {"Walker-v0": [3.0, 1.0, 0.0]})
    return store_path


def test_options_and_defaults(capsys):
    args = parse("report", "--store", "a.sqlite", "b.sqlite", "--out", "out", "--tsne", "ga", "bo", "cppn-neat")
    assert [str(p) for p in args.store] == ["a.sqlite", "b.sqlite"] and str(args.out) == "out"
    assert args.tsne == ["ga", "bo", "cppn-neat"] and args.formats == ["png", "svg"]
    assert args.fractions == [0.5, 0.75, 0.9] and args.top_percent == [10.0, 5.0] and args.alpha == 0.05
    assert callable(args.func)
    assert callable(parse("leaderboard", "--store", "a", "--out", "o").func)
    without_stores = parse("report", "--out", "o")  # --store may be left out only for --reference
    assert without_stores.func(without_stores) == EXIT_REFUSED
    assert "give the run stores to read with --store PATH" in capsys.readouterr().err


def test_report_writes_tables_and_figures(tiny_store, tmp_path, capsys):
    out = tmp_path / "report"
    args = parse("report", "--store", str(tiny_store), "--out", str(out), "--formats", "svg")
    assert args.func(args) == EXIT_OK
    assert "report of 2 runs in 1 comparison group(s)" in capsys.readouterr().out
    (key,) = [d for d in out.iterdir() if d.is_dir()]
    assert (key / "figures" / "curves.svg").is_file() and not (key / "figures" / "curves.png").exists()
    assert (key / "figures" / "designs-Walker-v0.png").is_file()
    assert (key / "tables" / "final-best-fitness.tex").is_file()
    assert "Final best fitness" in (out / "report.md").read_text()


def test_leaderboard_writes_the_site(tiny_store, tmp_path, capsys):
    out = tmp_path / "site"
    args = parse("leaderboard", "--store", str(tiny_store), "--out", str(out), "--formats", "png")
    assert args.func(args) == EXIT_OK
    assert (out / "index.html").is_file()
    assert f"written to {out / 'index.html'}" in capsys.readouterr().out


def test_a_hostile_store_is_refused_with_exit_code_2(tiny_store, tmp_path, capsys):
    db = sqlite3.connect(tiny_store)
    with db:
        db.execute("UPDATE evaluations SET fitness = 1e999 WHERE idx = 0")
    db.close()
    args = parse("leaderboard", "--store", str(tiny_store), "--out", str(tmp_path / "site"))
    assert args.func(args) == EXIT_REFUSED
    error = capsys.readouterr().err
    assert error.startswith("bench leaderboard: ") and "not a finite number" in error
    assert not (tmp_path / "site").exists()


def test_conflicting_stores_are_refused_naming_both(make_run, tmp_path, capsys):
    first, second = tmp_path / "a.sqlite", tmp_path / "b.sqlite"
    make_run("ga", {"Walker-v0": [1.0]}, path=first)
    make_run("ga", {"Walker-v0": [2.0]}, path=second)
    args = parse("report", "--store", str(first), str(second), "--out", str(tmp_path / "out"))
    assert args.func(args) == EXIT_REFUSED
    error = capsys.readouterr().err
    assert str(first) in error and str(second) in error


@pytest.mark.parametrize(("option", "value", "message"), [("--alpha", "1.5", "significance level must be in (0, 1)"),
                                                          ("--fractions", "2", "reach fractions must be in [0, 1]"),
                                                          ("--top-percent", "0", "top percents must be in (0, 100]")])
def test_bad_options_are_refused(tiny_store, tmp_path, capsys, option, value, message):
    args = parse("report", "--store", str(tiny_store), "--out", str(tmp_path / "out"), option, value)
    assert args.func(args) == EXIT_REFUSED
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
